"""Reading the toolkit's own JSON records, with errors that name the file and what it should be."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from toolkit.errors import InputError


def read_json(path: str | os.PathLike[str], what: str, format: str | None = None,
              error: type[InputError] = InputError) -> dict[str, Any]:
    """The JSON object in ``path``, a ``what`` (e.g. "session record") of ``format``.

    Raises ``error`` naming the file when it is missing, not JSON, not an object, or of
    another format.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} not found: {path}")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid JSON ({exc}); expected a {what}") from None
    if not isinstance(record, dict) or (format is not None and record.get("format") != format):
        raise error(f"{path}: not a {what}; expected \"format\": \"{format}\"")
    return record
