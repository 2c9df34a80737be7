"""Hooks a lab adds to a session: triggers, an eye tracker's messages, a photodiode.

A :class:`Hooks` holds up to three callables, each called in the frame loop right after the
flip (or the key-down) it reports, with Unix times as the data file has them:

- ``onset(trial, t)``: the image of ``trial`` has just appeared (the onset flip);
- ``offset(trial, t)``: it has just gone (the first flip without it);
- ``response(trial, key, t)``: the response key was taken (``t`` its key-down).

``trial`` is the schedule's trial dict (``block``, ``trial``, ``phase``, ``stimulus``,
``category``, ``image``, ...) with ``session_trial`` added. A hook should return at once:
its time is the frame's. A hook that raises ends the session as a crash does, every
finished trial saved. For example, a parallel-port trigger and an iohub eye tracker::

    from psychopy import parallel
    port = parallel.ParallelPort(0x0378)
    hooks = Hooks(onset=lambda trial, t: port.setData(trial["session_trial"] % 255 + 1),
                  offset=lambda trial, t: port.setData(0),
                  response=lambda trial, key, t: tracker.sendMessage(f"response {key}"))
    run_session("P01", "stimuli/sets/pilot", hooks=hooks)

A study's ``run.py`` passes them through :func:`toolkit.cli.run.main` (``hooks=``). For a
photodiode, the config's ``[photodiode]`` draws a patch that is white exactly on the image's
frames (see :class:`~toolkit.experiment.config.Photodiode`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

Trial = dict[str, Any]


@dataclass(frozen=True)
class Hooks:
    """The callables of a session's events (each optional; see the module docstring)."""

    onset: Callable[[Trial, float], None] | None = None
    offset: Callable[[Trial, float], None] | None = None
    response: Callable[[Trial, str, float], None] | None = None
