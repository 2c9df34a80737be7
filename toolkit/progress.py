"""How much a command says: a progress bar on a terminal, informational lines, detail lines.

The level is ``embryo -q`` (quiet), the default, or ``embryo -v`` (verbose), set with
:func:`set_verbosity` and kept in the environment variable ``EMBRYO_VERBOSITY`` so that the
worker processes and sessions a command starts say as much as it does. Quiet silences the
progress bars and the informational lines (:func:`say`); verbose adds detail lines
(:func:`detail`: timings, settings) on stderr. Errors are not this module's business: they
always go to stderr (:func:`toolkit.cli.main.guarded`).
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO

QUIET, NORMAL, VERBOSE = -1, 0, 1
"""The verbosity levels: ``-q``, the default, ``-v``."""

ENV = "EMBRYO_VERBOSITY"
"""The environment variable that holds the level (inherited by child processes)."""


def verbosity() -> int:
    """The current level: :data:`QUIET`, :data:`NORMAL` or :data:`VERBOSE`.

    Returns
    -------
    int
        The level in ``EMBRYO_VERBOSITY``, clipped to -1..1; :data:`NORMAL` when it is unset
        or not a whole number.
    """
    try:
        level = int(os.environ.get(ENV, NORMAL))
    except ValueError:
        return NORMAL
    return max(QUIET, min(VERBOSE, level))


def set_verbosity(level: int | None) -> None:
    """Set the level for this process and the processes it starts (``None``: unset it).

    Parameters
    ----------
    level : int or None
        :data:`QUIET`, :data:`NORMAL`, :data:`VERBOSE`, or ``None`` to remove the setting.
    """
    if level is None:
        os.environ.pop(ENV, None)
    else:
        os.environ[ENV] = str(max(QUIET, min(VERBOSE, int(level))))


def say(message: str, stream: TextIO | None = None) -> None:
    """Print an informational line (on stdout unless ``stream`` says otherwise), unless quiet.

    Parameters
    ----------
    message : str
        The line (or lines) to print.
    stream : file, optional
        Where to print it (default: ``sys.stdout``).
    """
    if verbosity() > QUIET:
        print(message, file=stream or sys.stdout, flush=True)


def detail(message: str) -> None:
    """Print a detail line on stderr, only when verbose.

    Parameters
    ----------
    message : str
        The line to print.
    """
    if verbosity() >= VERBOSE:
        print(message, file=sys.stderr, flush=True)


class Progress:
    """Counts finished items and redraws one line on ``stream`` (stderr) if it is a TTY.

    Use as a context manager; call :meth:`advance` after each item. Quiet draws nothing;
    verbose adds one line when done (count and time), on a terminal or not.
    """

    def __init__(self, total: int, label: str, stream: TextIO | None = None) -> None:
        self.total, self.label, self.done = total, label, 0
        self.stream = stream or sys.stderr
        self.enabled = (verbosity() > QUIET
                        and bool(getattr(self.stream, "isatty", lambda: False)()))
        self.start = time.monotonic()

    def __enter__(self) -> Progress:
        self._draw()
        return self

    def advance(self, n: int = 1) -> None:
        self.done += n
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        elapsed = time.monotonic() - self.start
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
                          f"{self.done}/{self.total} {elapsed:5.1f}s")
        self.stream.flush()

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
        if verbosity() >= VERBOSE:
            self.stream.write(f"{self.label}: {self.done} of {self.total} in "
                              f"{time.monotonic() - self.start:.1f} s\n")
            self.stream.flush()
