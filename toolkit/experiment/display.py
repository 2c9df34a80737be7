"""Is there a screen to open a window on; and running headless under ``xvfb-run``."""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Sequence

from toolkit.errors import InputError

XVFB_SERVER_ARGS = "-screen 0 1280x1024x24 -nolisten tcp"
"""The virtual screen a headless simulated session runs on."""

_MARK = "EMBRYO_UNDER_XVFB"


def has_display() -> bool:
    """Whether windows can open: on Linux an X (or Wayland) display must be named."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def ensure_display(simulate: bool, argv: Sequence[str]) -> None:
    """Return if there is a display; otherwise re-run ``argv`` under ``xvfb-run`` (simulated
    sessions only) or raise :class:`~toolkit.errors.InputError` with the reason.

    ``argv`` is the full command to re-run (interpreter first). This replaces the process,
    so call it before anything has been written.
    """
    if has_display():
        return
    if not simulate:
        raise InputError("no display (DISPLAY is not set): a session with the real keyboard "
                         "needs a screen; run it on the lab computer's desktop, or use "
                         "--simulate to run headless")
    if os.environ.get(_MARK):
        raise InputError("no display even under xvfb-run; expected xvfb-run to set DISPLAY")
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        raise InputError("no display (DISPLAY is not set) and xvfb-run is not installed; "
                         "install xvfb (Debian: apt-get install xvfb) or run on a desktop")
    sys.stdout.flush()
    sys.stderr.flush()
    env = {**os.environ, _MARK: "1"}
    os.execve(xvfb, [xvfb, "-a", "-s", XVFB_SERVER_ARGS, *argv], env)
