"""Atomic, durable writes: a file appears under its final name complete, or not at all.

A file is written under a temporary name beside its final one (``.NAME.PID.part``), flushed
to the disk (``fsync``), renamed to its final name, and the rename made durable by an
``fsync`` of the folder, so neither a crash nor a power cut leaves a short or empty file
under a final name. A process killed mid-write leaves only its ``.part`` file, which
:func:`remove_parts` clears and :func:`is_part` tells readers to ignore.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from toolkit.errors import InputError

PART = ".part"
"""The suffix of a file still being written."""


def is_part(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is the temporary name of an unfinished write (``.NAME.PID.part``)."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(PART)


def remove_parts(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove the unfinished writes left anywhere under ``folder`` by killed processes.

    Only call it on a folder no other process is writing (e.g. under a lock).
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    stale = sorted(p for p in root.rglob(f".*{PART}") if p.is_file())
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def fsync_folder(folder: str | os.PathLike[str]) -> None:
    """Make the renames and new names in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_file(path: str | os.PathLike[str]) -> None:
    """Flush the bytes of the file ``path`` to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; make it ``path`` if the block succeeds.

    The temporary file is fsynced, renamed, and its folder fsynced. On any error the
    temporary file is removed and ``path`` is left as it was; an error of the operating
    system (a full disk, say) names ``path``.
    """
    final = Path(path)
    if not final.parent.is_dir():
        raise InputError(f"cannot write {final}: folder {final.parent} does not exist")
    tmp = final.with_name(f".{final.name}.{os.getpid()}{PART}")
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, final)
        fsync_folder(final.parent)
    except OSError as exc:
        if exc.filename not in (None, str(tmp), tmp):
            raise
        code = exc.errno or errno.EIO
        raise OSError(code, f"cannot write ({exc.strerror or os.strerror(code)})",
                      str(final)) from None
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and durably."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (``\\n`` line endings)."""
    return write_bytes(path, text.encode("utf-8"))
