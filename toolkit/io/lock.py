"""Operating-system locks: held by a process, dropped by the kernel when it ends.

A folder is locked with ``flock`` on the folder itself, so no lock file is left behind and
a killed process can never strand a lock: whoever comes next simply gets it.
"""

from __future__ import annotations

import fcntl
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from toolkit.errors import InputError


@contextmanager
def locked(folder: str | os.PathLike[str], what: str, timeout: float = 10.0,
           error: type[InputError] = InputError) -> Iterator[None]:
    """Hold an exclusive lock on the existing ``folder`` for the block.

    Parameters
    ----------
    folder : path-like
        The folder to lock (it must exist).
    what : str
        What the lock guards, for the message when another process holds it too long
        (e.g. "a build of this stimulus set").
    timeout : float
        Seconds to wait for another holder; 0 tries once.
    error : type
        The :class:`InputError` raised when the lock is not had in time.
    """
    path = Path(folder)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise error(f"{path} is locked by another process running {what}; "
                                "expected it to finish first (wait for it, or stop it)"
                                ) from None
                time.sleep(0.05)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock
