"""Provenance sidecars: ``thing.json`` beside ``thing.obj`` says where the file came from.

A sidecar holds the toolkit's name and version, the file's name and sha256, and whatever the
producer records (genotype, seed, parameters, checks). It holds no time stamp, so the same
inputs give byte-identical sidecars.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from toolkit.io.atomic import write_text


def sha256_of(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """Where the sidecar of ``path`` lives: the same name with ``.json``."""
    return Path(path).with_suffix(".json")


def write_sidecar(path: str | os.PathLike[str], record: dict[str, Any]) -> Path:
    """Write the provenance sidecar of the (already written) file ``path``.

    Parameters
    ----------
    path : path-like
        The output file the sidecar describes.
    record : dict
        JSON-ready provenance fields; ``toolkit``, ``version``, ``file`` and ``sha256`` are
        added.
    """
    from toolkit import __version__

    out = {"toolkit": "embryo-toolkit", "version": __version__, "file": Path(path).name,
           "sha256": sha256_of(path), **record}
    return write_text(sidecar_path(path), json.dumps(out, indent=2, sort_keys=True) + "\n")
