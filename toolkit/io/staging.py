"""Validate everything, then write: an output folder staged whole, then moved into place.

Every command that writes files writes them into a fresh staging folder beside its
output (:func:`staged`); only when the command has finished are they moved to their final
names. A command refused or failing part-way leaves the file system as it found it, and
no output ever lands on an input: the final names are checked against the inputs (and
their provenance sidecars) before anything is moved, and a clash is refused naming both.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from toolkit.errors import InputError
from toolkit.io.atomic import fsync_folder


def folder_out(out: str | os.PathLike[str], option: str = "--out") -> Path:
    """``out`` as an output folder: refused when it is a file (or under one)."""
    out = Path(out)
    for part in (out, *out.parents):
        if part.exists():
            if not part.is_dir():
                raise InputError(f"{option} {out}: {part} is a file; expected a folder")
            break
    return out


def _existing_ancestor(path: Path) -> Path:
    for part in (path, *path.parents):
        if part.is_dir():
            return part
    return Path(".")


def protected(inputs: Iterable[str | os.PathLike[str]]) -> dict[Path, Path]:
    """The files no output may replace: each input and its sidecar (``NAME.json``), by
    resolved path, with the name to show."""
    from toolkit.io.sidecar import sidecar_path

    guard: dict[Path, Path] = {}
    for given in inputs:
        given = Path(given)
        for path in (given, sidecar_path(given)):
            if path.is_file():
                guard.setdefault(path.resolve(), path)
    return guard


def refuse_overwriting(outputs: Iterable[str | os.PathLike[str]],
                       inputs: Iterable[str | os.PathLike[str]]) -> None:
    """Raise :class:`InputError` when an output path is an input (or an input's sidecar)."""
    guard = protected(inputs)
    for out in outputs:
        clash = guard.get(Path(out).resolve())
        if clash is not None:
            raise InputError(f"output {out} would overwrite the input {clash}; expected an "
                             "output folder apart from the inputs")


@contextmanager
def staged(out: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str]] = (),
           option: str = "--out") -> Iterator[Path]:
    """Yield an empty staging folder; when the block succeeds, move its files into ``out``.

    Parameters
    ----------
    out : path-like
        The output folder (made, with its parents, only when there is something to put in
        it; files already there that are not rewritten are kept).
    inputs : iterable of path-like
        The command's input files: an output that would replace one of them (or its
        sidecar) is refused before anything is moved.
    option : str
        How the command line names ``out``, for messages.

    The staging folder is removed whatever happens; if the block raises, nothing under
    ``out`` changes.
    """
    out = folder_out(out, option)
    inputs = list(inputs)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name or 'out'}.", suffix=".staging",
                                  dir=_existing_ancestor(out.parent)))
    try:
        yield stage
        files = sorted(p for p in stage.rglob("*") if p.is_file() or p.is_symlink())
        finals = [out / p.relative_to(stage) for p in files]
        refuse_overwriting(finals, inputs)
        for final in finals:
            if final.is_dir():
                raise InputError(f"output {final} is a folder; expected a file there")
        folders = set()
        for source, final in zip(files, finals, strict=True):
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(source, final)
            folders.add(final.parent)
        for folder in sorted(folders):
            fsync_folder(folder)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
