"""The category-learning experiment: schedules, crash-safe data, the PsychoPy task, observers.

config
    :class:`~toolkit.experiment.config.Config`, the frozen ``config.toml`` of a session.
design
    Trial schedules from a participant's assignment (lists of trial dicts; no PsychoPy),
    fragment folders, and where an interrupted session resumes.
datafile
    The CSV (one row per finished trial, fsync-ed), the key presses, the JSON sidecar and
    the session log, named as PsychoPy names data files.
task
    The PsychoPy part: monitor and linearisation, window, preloaded images, frame loop,
    feedback, every key press, Escape.
hooks
    A lab's callables at each image onset, offset and response (triggers, eye trackers).
bids
    The sessions as a BIDS behavioural dataset (``embryo export bids``).
responders
    The participant's keyboard, or simulated observers (random, Bayesian) that press real
    keys; the Bayesian observer's image features.
session
    :func:`run_session`: the checks, the slot, the data files and the trials, in that order.
display
    Whether a window can open, and re-running headless under ``xvfb-run``.

PsychoPy is imported only when a session opens its window, so importing this package is
cheap and works without a display.
"""

from toolkit.experiment.session import DEFAULT_DATA, run_session

__all__ = ["DEFAULT_DATA", "run_session"]
