"""Input files the subcommands share, read with one-line errors before anything is written."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def lineage_file(path: Path) -> Path:
    """The ``lineage.json`` that ``path`` (the file or its folder) names."""
    return path / "lineage.json" if path.is_dir() else path


def load_lineage(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """:func:`toolkit.phylogenesis.lineage.load`, refusing a file that is not UTF-8 JSON
    with one line (the loader itself would raise a UnicodeDecodeError)."""
    from toolkit.io import read_json
    from toolkit.phylogenesis.lineage import load

    file = lineage_file(path)
    if file.is_file():
        read_json(file, "lineage file")
    return load(path)


def lineage_inputs(path: Path, data: dict[str, Any]) -> list[Path]:
    """The files a loaded lineage was read from (no output may replace them)."""
    file = lineage_file(path)
    return [file, *(file.parent / r["mesh"] for r in data["specimens"])]
