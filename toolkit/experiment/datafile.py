"""Participant data that survive a crash: one CSV row per finished trial, and a JSON sidecar.

A session's files share one stem, named as PsychoPy Builder names a data file
(``<participant>_<expName>_<date>``; ``experiment.data_file`` in the config sets another):

- ``<stem>.csv`` gets its header when the session starts and one row each time a trial ends;
  every row is flushed and ``fsync``-ed before the next trial begins, so a crash, a kill or a
  power cut loses at most the trial that was on screen. The file is plain UTF-8 without a
  byte-order mark, ``\\n`` line ends and no trailing commas; booleans are 1 and 0 and a
  missing value is an empty cell, so ``pandas.read_csv`` and R's ``read.csv`` read it as it
  is, with ``correct`` numeric. Like PsychoPy's, every row also carries ``date``,
  ``expName``, ``psychopyVersion`` and ``frameRate``.
- ``<stem>_keys.csv`` holds every key press of the session with its time: the responses,
  and the stray ones (during fixation or feedback, a key that is no response, a second
  press), each with what was on screen and whether it was used; written as the presses are
  taken, trial by trial, and as durable as the rows.
- ``<stem>.json`` (the sidecar) is written atomically when the session starts, with
  ``completed: false``, after each block, and at the end; it names the other files.
- ``<stem>.log`` is a line-by-line account of the session (screens, onsets, responses) for
  the experimenter, flushed as it goes.

A session is found by its sidecar (:func:`find`), whatever its files are called. An existing
data file for the same participant and session is never overwritten: a new session refuses
it, and :func:`read_rows` (for ``--resume``) reads it back, dropping a last line that a kill
cut short.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from toolkit.errors import InputError
from toolkit.io.jsonfile import read_json

FORMAT = "embryo-session/1"
"""The sidecar format."""

COLUMNS: tuple[str, ...] = (
    "participant",     # participant id
    "session",         # session number
    "part",            # 1, then 2 after the first --resume, ...
    "block",           # 1-based block number in the session
    "phase",           # training, test or fragment
    "trial",           # 1-based trial number in the block
    "session_trial",   # 1-based trial number in the session's schedule
    "stimulus",        # stimulus id (fragments: "fragment:<name>")
    "category",        # true category ("" for a fragment of no known category)
    "morph_level",     # along a morph continuum: 0 (first category) to 1 ("" off any)
    "image",           # image file, relative to the set's (or fragment) folder
    "image_sha256",    # sha256 of the image bytes that were shown
    "key",             # key pressed ("" when no response in time)
    "response",        # category of that key ("" when no response)
    "correct",         # 1 / 0 ("" when the true category is unknown)
    "rt",              # response time from image onset, seconds ("" when no response)
    "onset",           # image onset (flip time), seconds since the Unix epoch
    "duration",        # time the image was on screen, onset to offset flip, seconds
    "frames",          # frames the image was drawn on
    "dropped_frames",  # of those, frame intervals longer than 1.5 refresh periods
    "date",            # the session's start (PsychoPy's data.getDateStr())
    "expName",         # the experiment's name (experiment.name)
    "psychopyVersion",  # PsychoPy's version
    "frameRate",       # refresh rate the frames were timed by, Hz
)
"""The data file's columns: the trial, its outcome, then PsychoPy's per-row session facts."""

BROWSER_COLUMNS: tuple[str, ...] = (
    "browser",         # browser name and version
    "os",              # operating system the browser reports
    "screen",          # screen size, CSS pixels (WIDTHxHEIGHT)
    "window",          # the page's viewport, CSS pixels (WIDTHxHEIGHT)
    "pixel_ratio",     # device pixels per CSS pixel
    "fullscreen",      # 1 / 0
    "frame_sd_ms",     # spread of the frame intervals while the image was up, ms
)
"""What a session in a browser (``embryo web``) adds after :data:`COLUMNS`; there
``psychopyVersion`` holds jsPsych's version, and the timing columns are measured by
``requestAnimationFrame``."""

WEB_COLUMNS: tuple[str, ...] = COLUMNS + BROWSER_COLUMNS
"""The columns of a browser session's data file."""

KEY_COLUMNS: tuple[str, ...] = (
    "participant",     # participant id
    "session",         # session number
    "part",            # session part
    "session_trial",   # the trial the press fell in ("" at a screen between trials)
    "during",          # what was on screen: fixation, image, blank, feedback, or
                       # screen:<name> (instructions, block_break, test, fragments, end)
    "key",             # PsychoPy's key name
    "t",               # key-down time, seconds since the Unix epoch
    "since_onset",     # key-down minus the trial's image onset, seconds ("" at a screen)
    "used",            # 1: taken as the response, the advance or the quit; 0: stray
)
"""The key file's columns: one row per key press."""


class DataError(InputError):
    """A data file that would be overwritten, or cannot be read back to resume."""


def stem(template: str, participant: str, session: int, exp_name: str, date: str) -> str:
    """File name stem of a session: ``template`` (``experiment.data_file``) filled in."""
    return template.format(participant=participant, session=session, expName=exp_name,
                           date=date)


def paths(folder: str | Path, stem: str) -> tuple[Path, Path, Path]:
    """The CSV, sidecar and log paths of the session whose files are named ``stem``."""
    base = Path(folder) / stem
    return (base.parent / f"{stem}.csv", base.parent / f"{stem}.json",
            base.parent / f"{stem}.log")


def keys_path(csv_path: str | Path) -> Path:
    """The key file beside a data file."""
    path = Path(csv_path)
    return path.with_name(f"{path.stem}_keys.csv")


def sidecars(folder: str | Path) -> list[tuple[Path, dict[str, Any]]]:
    """Every session record in ``folder`` (sorted by file name), read.

    Any ``.json`` file there must be one: a data folder holds sessions only, and a record
    that cannot be read would hide a session from :func:`find` (which could then start it
    again). Raises :class:`DataError` naming such a file.
    """
    out = []
    for path in sorted(Path(folder).glob("*.json")):
        out.append((path, read_json(path, "session record", FORMAT, DataError)))
    return out


def find(folder: str | Path, participant: str, session: int) -> Path | None:
    """The sidecar of a participant's session in ``folder``, or ``None`` if it has none."""
    if not Path(folder).is_dir():
        return None
    for path, record in sidecars(folder):
        if record.get("participant") == participant and record.get("session") == session:
            return path
    return None


def format_row(values: Mapping[str, Any], columns: Sequence[str] = COLUMNS
               ) -> dict[str, str]:
    """The row as the file holds it: every column as text (booleans 1 / 0, floats to the
    microsecond, ``None`` empty)."""
    missing = [c for c in columns if c not in values]
    if missing:
        raise ValueError(f"row lacks columns {missing}")
    out = {}
    for column in columns:
        value = values[column]
        if value is None:
            out[column] = ""
        elif isinstance(value, bool):
            out[column] = "1" if value else "0"
        elif isinstance(value, float):
            out[column] = f"{value:.6f}"
        else:
            out[column] = str(value)
    return out


def _line(row: Mapping[str, str] | Sequence[str], columns: Sequence[str] = COLUMNS) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([row[c] for c in columns] if isinstance(row, Mapping) else row)
    return buffer.getvalue()


def _lock(handle: io.TextIOWrapper, path: Path) -> None:
    """Hold an exclusive lock on the open file (the kernel drops it when the process dies),
    so that two processes never write one session; not available on Windows."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        return
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise DataError(f"{path} is being written by a session that is still running; "
                        "expected it to end (or be ended) first") from None


class DataFile:
    """A CSV of one session (its rows, or with ``columns`` = :data:`KEY_COLUMNS` its key
    presses), open for appending, locked while open.

    ``DataFile.create(path)`` refuses an existing file; ``DataFile.append_to(path)``
    continues one (then :func:`read_rows` with ``repair``).
    """

    def __init__(self, path: Path, handle: io.TextIOWrapper,
                 columns: Sequence[str] = COLUMNS) -> None:
        self.path, self._fh, self.columns = path, handle, tuple(columns)
        _lock(handle, path)

    @classmethod
    def create(cls, path: str | Path, columns: Sequence[str] = COLUMNS) -> DataFile:
        path = Path(path)
        try:
            handle = open(path, "x", encoding="utf-8", newline="")  # noqa: SIM115
        except FileExistsError:
            raise DataError(f"data file {path} already exists; expected a new participant "
                            "id or session (or --resume to continue it)") from None
        file = cls(path, handle, columns)
        file._write(_line(file.columns, file.columns))
        return file

    @classmethod
    def append_to(cls, path: str | Path, columns: Sequence[str] = COLUMNS) -> DataFile:
        path = Path(path)
        if not path.is_file():
            raise DataError(f"data file not found: {path}; nothing to resume")
        return cls(path, open(path, "a", encoding="utf-8", newline=""), columns)

    def _write(self, text: str) -> None:
        self._fh.write(text)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: Mapping[str, str]) -> None:
        """Write one finished trial and make it durable before returning."""
        self._write(_line(row, self.columns))

    def extend(self, rows: Sequence[Mapping[str, str]]) -> None:
        """Write several rows at once (one flush), durable before returning."""
        if rows:
            self._write("".join(_line(r, self.columns) for r in rows))

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> DataFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_keys(csv_path: str | Path) -> DataFile:
    """The session's key file, for appending: made with its header if it is not there yet
    (a new session, or one from before a kill that came before its first key), its last
    line cut if a kill interrupted it."""
    path = keys_path(csv_path)
    if not path.exists():
        return DataFile.create(path, KEY_COLUMNS)
    if not _complete_lines(path, path.read_bytes(), repair=True):
        path.unlink()
        return DataFile.create(path, KEY_COLUMNS)
    return DataFile.append_to(path, KEY_COLUMNS)


def _complete_lines(path: Path, data: bytes, repair: bool) -> bytes:
    """``data`` (the bytes of ``path``) up to its last line end; with ``repair`` the file is
    cut there too, so the line a kill interrupted is not appended to."""
    complete = data[: data.rfind(b"\n") + 1]
    if len(complete) != len(data) and repair:
        with open(path, "r+b") as fh:
            fh.truncate(len(complete))
            fh.flush()
            os.fsync(fh.fileno())
    return complete


def read_rows(path: str | Path, participant: str, session: int,
              repair: bool = False) -> list[dict[str, str]]:
    """The rows of a data file, checked: its header (:data:`COLUMNS`, or :data:`WEB_COLUMNS`
    from a browser), and each row's participant and session.

    A last line without its line end is a trial a kill interrupted while it was written;
    with ``repair`` it is cut off the file, otherwise it is ignored.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"data file not found: {path}; nothing to resume")
    data = path.read_bytes()
    if data.startswith(b"\xef\xbb\xbf"):
        raise DataError(f"{path} starts with a byte-order mark; expected a file written by "
                        "this toolkit")
    complete = _complete_lines(path, data, repair)
    try:
        text = complete.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path} is not UTF-8 text ({exc})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:  # killed before the header was durable
        if repair:
            with open(path, "w", encoding="utf-8", newline="") as fh:
                fh.write(_line(COLUMNS, COLUMNS))
                fh.flush()
                os.fsync(fh.fileno())
        return []
    if tuple(header) not in (COLUMNS, WEB_COLUMNS):
        raise DataError(f"{path} has columns {header}; expected {list(COLUMNS)} (and, from a "
                        f"browser, {list(BROWSER_COLUMNS)})")
    rows = []
    for n, values in enumerate(reader, start=2):
        if len(values) != len(header):
            raise DataError(f"{path} line {n} has {len(values)} fields; expected "
                            f"{len(header)}")
        row = dict(zip(header, values, strict=True))
        if row["participant"] != participant or row["session"] != str(session):
            raise DataError(f"{path} line {n} belongs to participant {row['participant']!r} "
                            f"session {row['session']}; expected {participant!r} session "
                            f"{session}")
        rows.append(row)
    return rows


def write_sidecar(path: str | Path, record: Mapping[str, Any]) -> Path:
    """Write the sidecar atomically (complete under its name, or not at all)."""
    from toolkit.io import write_text

    return write_text(path, json.dumps(record, indent=1, sort_keys=False, default=str) + "\n")


def read_sidecar(path: str | Path) -> dict[str, Any]:
    """A session's sidecar; a missing or malformed one raises :class:`DataError`."""
    if not Path(path).is_file():
        raise DataError(f"session record not found: {path}; nothing to resume")
    return read_json(path, "session record", FORMAT, DataError)


class Log:
    """The session's human-readable log: one line per event, flushed at once."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh = open(self.path, "a", encoding="utf-8", newline="")  # noqa: SIM115

    def write(self, event: str, **details: Any) -> None:
        import time

        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime())
        extra = "".join(f" {k}={v}" for k, v in details.items())
        self._fh.write(f"{stamp} {event}{extra}\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()
