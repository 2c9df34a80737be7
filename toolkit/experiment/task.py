"""The PsychoPy part of a session: window, preloaded images, the frame loop, feedback, Escape.

Everything is timed in frames. With ``window.pacing = "vsync"`` a frame is a refresh of the
display (its rate measured when the window opens, or the configured one); a display that
cannot wait for the vertical blank (Xvfb: its GL context has no swap control) is paced by a
software clock instead (``"clock"``, at ``refresh_hz`` or 60 Hz): each flip returns at the
next boundary of that clock, as a synchronised flip would, so durations, frame counts and
dropped frames keep their meaning. ``"auto"`` picks by the GL context.

Every image is decoded and made into an ``ImageStim`` (its texture uploaded, and drawn once
off screen) before the first trial, and every feedback text is made in advance, so nothing
is decoded or laid out at an onset. Responses come from PsychoPy's
``Keyboard`` with the ptb backend; response times are key-down times (ptb's hardware
time stamps) minus the onset flip time, on the same clock. A quit key (Escape) in any
frame loop raises :class:`Escaped`.

A trial: fixation for its frames; the image from the onset flip for at most its frames, or
until a response key; blank frames until the response window ends if there was no response;
then feedback (training) from the offset flip. The row records the onset, the offset - onset
duration, the frames drawn and the dropped frames (intervals longer than 1.5 refresh
periods) of the image.

PsychoPy is imported only here, and only when a :class:`Task` opens its window: import it
once a display exists (``Keyboard()`` with ptb and no display kills the interpreter).
"""

from __future__ import annotations

import io
import math
import os
import platform
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.experiment.config import Config, frames
from toolkit.experiment.datafile import Log
from toolkit.experiment.design import Trial
from toolkit.experiment.responders import Responder

DROP_FACTOR = 1.5
"""A frame interval longer than this many refresh periods counts as a dropped frame."""


class Escaped(Exception):
    """A quit key was pressed: the session ends here, with what was finished saved."""


@dataclass
class Outcome:
    """What happened on one trial (times on PsychoPy's clock, seconds)."""

    key: str | None
    response: str | None
    rt: float | None
    onset: float
    duration: float
    frames: int
    dropped: int


@dataclass
class Frames:
    """The durations of a trial's parts, in frames."""

    fixation: int
    stimulus: int
    response: int
    feedback: int

    @classmethod
    def of(cls, config: Config, refresh_hz: float) -> Frames:
        s = config.stimulus
        return cls(frames(s.fixation_s, refresh_hz), frames(s.duration_s, refresh_hz),
                   frames(s.response_s, refresh_hz),
                   frames(config.feedback.duration_s, refresh_hz))


def software() -> dict[str, str]:
    """Versions of everything that decides what appears on screen and when."""
    from importlib import metadata

    from toolkit import __version__

    out = {"toolkit": __version__, "python": sys.version.split()[0],
           "platform": platform.platform()}
    for dist in ("psychopy", "pyglet", "numpy", "psychtoolbox", "pillow"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _stats(values_s: list[float]) -> dict[str, float | None]:
    if not values_s:
        return {"median": None, "p99": None, "max": None, "mean": None}
    ms = np.asarray(values_s) * 1000.0
    return {"median": round(float(np.median(ms)), 4),
            "p99": round(float(np.percentile(ms, 99)), 4),
            "max": round(float(ms.max()), 4), "mean": round(float(ms.mean()), 4)}


@dataclass
class _Clocks:
    intervals: list[float] = field(default_factory=list)
    """Between consecutive frames (flip times)."""
    work: list[float] = field(default_factory=list)
    """From one flip's return to the next swap's completion: drawing, polling, writing and
    the swap (under vsync the swap includes the wait for the blank)."""
    onset_work: list[float] = field(default_factory=list)
    """The work of each onset frame: from the last fixation frame to the image's swap."""
    stimulus_frames: int = 0
    stimulus_dropped: int = 0
    last: float | None = None
    returned: float | None = None
    base: float | None = None

    def rest(self) -> None:
        """What comes next is not a frame (making a text, loading): break the chain."""
        self.last = self.returned = self.base = None


def _screen_size(index: int) -> tuple[int, int]:
    """Pixels of screen ``index`` (for sizes in degrees or cm)."""
    try:
        import pyglet

        screens = pyglet.canvas.get_display().get_screens()
    except Exception as exc:  # pyglet's NoSuchDisplayException and the like
        raise InputError(f"cannot use the display {os.environ.get('DISPLAY', '')!r}: "
                         f"{type(exc).__name__}: {exc}") from None
    if index >= len(screens):
        raise InputError(f"setting 'window.screen' = {index}; this computer has "
                         f"{len(screens)} screen(s), numbered from 0")
    return int(screens[index].width), int(screens[index].height)


def probe(config: Config) -> None:
    """Refuse, before anything is written, a display or keyboard that cannot work here: a
    display pyglet cannot open, a screen index it does not have, or a psychtoolbox that does
    not import (PsychoPy's keyboard would then silently fall back to another backend)."""
    _screen_size(config.window.screen)
    try:
        import psychtoolbox  # noqa: F401
    except Exception as exc:
        raise InputError(f"psychtoolbox does not import ({type(exc).__name__}: {exc}); "
                         "PsychoPy's ptb keyboard needs it (on Linux also libjack: "
                         "apt-get install libjack-jackd2-0)") from None


def can_vsync(win: Any) -> bool:
    """Whether the window's GL context can wait for the vertical blank.

    A GLX context (Linux) must offer one of the swap-control extensions (Xvfb's offers none);
    other platforms' contexts always can.
    """
    context = getattr(getattr(win, "winHandle", None), "context", None)
    flags = [getattr(context, f"_have_{ext}_swap_control", None)
             for ext in ("SGI", "EXT", "MESA")]
    if all(f is None for f in flags):
        return True
    return any(bool(f) for f in flags)


class Task:
    """A PsychoPy window running trials for one session part.

    Parameters
    ----------
    config : Config
    keys : dict
        Response key of each category (the participant's assignment).
    responder : Responder
        Called at screens, onsets and every frame (a simulated observer presses keys then).
    log : Log
        The session log; ``screen`` and ``onset`` lines are written right after the flip
        that shows them.
    capture : path, optional
        Save the back buffer of each onset frame as ``onset-bBB-tTTT.png`` here (for
        checking what is shown; it delays those onsets).
    """

    def __init__(self, config: Config, keys: Mapping[str, str], responder: Responder,
                 log: Log, capture: str | os.PathLike[str] | None = None) -> None:
        self.config, self.keys, self.responder, self.log = config, dict(keys), responder, log
        self.category_of = {k: c for c, k in self.keys.items()}
        self.capture = Path(capture) if capture is not None else None
        self.clocks = _Clocks()
        self.images: dict[tuple[str, str], Any] = {}
        self.win: Any = None
        self.kb: Any = None
        self.refresh_hz = 0.0
        self.refresh_measured = 0.0
        self.pacing = "vsync"
        self.screen_px = (0, 0)
        self.frames = Frames(0, 0, 0, 0)
        self.epoch_offset = 0.0

    # -- opening -------------------------------------------------------------------------

    def open(self) -> None:
        """Open the window and the keyboard, and measure the refresh rate."""
        cfg = self.config
        try:
            from psychopy import logging as plog

            plog.console.setLevel(plog.ERROR)
            from psychopy import core, monitors, visual
            from psychopy.hardware import keyboard
        except Exception as exc:  # pyglet raises its own types when there is no display
            raise InputError(f"cannot start PsychoPy: {type(exc).__name__}: {exc}") from None
        self._core, self._visual = core, visual
        self.screen_px = _screen_size(cfg.window.screen)
        if cfg.monitor.width_px:
            w = cfg.monitor.width_px
            self.screen_px = (w, round(w * self.screen_px[1] / self.screen_px[0]))
        monitor = monitors.Monitor("embryo-session", width=cfg.monitor.width_cm,
                                   distance=cfg.monitor.distance_cm)
        monitor.setSizePix(list(self.screen_px))
        try:
            self.win = visual.Window(
                size=list(cfg.window.size), fullscr=cfg.window.fullscr,
                screen=cfg.window.screen, units="pix", color=list(cfg.window.color),
                colorSpace="rgb255", winType="pyglet", monitor=monitor, allowGUI=False,
                checkTiming=False, gammaErrorPolicy="warn", waitBlanking=True)
        except Exception as exc:
            raise InputError(f"cannot open the PsychoPy window: {type(exc).__name__}: "
                             f"{exc}") from None
        self.win.mouseVisible = False
        self.kb = keyboard.Keyboard(backend="ptb")
        if self.kb.getBackend() != "ptb":
            raise InputError(f"PsychoPy's keyboard uses the '{self.kb.getBackend()}' backend; "
                             "expected 'ptb' (psychtoolbox, which needs libjack on Linux)")
        self.epoch_offset = time.time() - core.getTime()
        self.pacing = cfg.window.pacing
        if self.pacing == "auto":
            self.pacing = "vsync" if can_vsync(self.win) else "clock"
        self.refresh_measured = self._measure_refresh()
        default = self.refresh_measured if self.pacing == "vsync" else 60.0
        self.refresh_hz = cfg.window.refresh_hz or default
        self.frames = Frames.of(cfg, self.refresh_hz)
        self.fixation = visual.TextStim(self.win, text=cfg.stimulus.fixation,
                                        height=cfg.text.height, units="pix",
                                        color=list(cfg.text.color), colorSpace="rgb255")
        self.feedback = {}
        for category in self.keys:
            for kind in ("correct", "incorrect", "timeout"):
                text = getattr(cfg.feedback, kind).format(category=category)
                self.feedback[(kind, category)] = self._text(text)
        self.responder.attach(self.kb, self.keys, cfg.keys.advance)

    def _measure_refresh(self, warmup: int = 10, count: int = 60) -> float:
        """Flips per second of the bare window (the refresh rate when flips sync)."""
        for _ in range(warmup):
            self.win.flip()
        times = [float(self.win.flip()) for _ in range(count)]
        median = float(np.median(np.diff(times)))
        if not median > 0:
            raise InputError("could not measure the refresh rate (flips took no time); set "
                             "window.refresh_hz in the config")
        return 1.0 / median

    def _text(self, text: str) -> Any:
        t = self.config.text
        return self._visual.TextStim(self.win, text=text, height=t.height, units="pix",
                                     color=list(t.color), colorSpace="rgb255",
                                     wrapWidth=t.wrap)

    def preload(self, images: Mapping[tuple[str, str], Any], reference_px: int) -> None:
        """Make an ``ImageStim`` of each decoded image (PIL), and draw each once unseen.

        ``reference_px`` is the largest side of the set's trial images: a fragment shown
        with ``fragments.size = 0`` is scaled as they are.
        """
        s, f = self.config.stimulus, self.config.fragments
        for key, image in images.items():
            w, h = image.size
            if key[0] == "fragments" and f.size > 0:
                units, size = s.units, (w * f.size / max(w, h), h * f.size / max(w, h))
            elif key[0] == "fragments" and s.size > 0:
                units, size = s.units, (w * s.size / reference_px, h * s.size / reference_px)
            elif s.size > 0:
                units, size = s.units, (w * s.size / max(w, h), h * s.size / max(w, h))
            else:
                units, size = "pix", (float(w), float(h))
            stim = self._visual.ImageStim(self.win, image=image, units=units, size=size,
                                          interpolate=s.interpolate)
            stim.draw()
            self.images[key] = stim
        for text in (self.fixation, *self.feedback.values()):  # glyphs and shaders, too
            text.draw()
        self.win.clearBuffer()
        self.win.flip()  # the first draws of each texture are done before any frame counts
        self.clocks.rest()

    # -- frames and keys -----------------------------------------------------------------

    def _flip(self) -> float:
        """Flip; returns the frame's time (its swap, or its clock boundary when paced)."""
        c = self.clocks
        t = float(self.win.flip())
        if c.returned is not None:
            c.work.append(t - c.returned)
        if self.pacing == "clock":
            t = self._next_boundary(t)
        if c.last is not None:
            c.intervals.append(t - c.last)
        c.last = t
        c.returned = self.now()
        return t

    def _next_boundary(self, t: float) -> float:
        """Wait for the software clock's next frame boundary after ``t`` and return it."""
        c, period = self.clocks, 1.0 / self.refresh_hz
        if c.base is None or c.last is None:
            c.base = t
            return t
        target = c.base + math.ceil((t - c.base) / period - 1e-6) * period
        if target < c.last + 0.5 * period:
            target += period
        while (left := target - self.now()) > 0.0002:  # sleep, not spin: leave the CPU
            time.sleep(max(left - 0.0005, 0.0001))  # to the GL driver's threads
        while self.now() < target:
            pass
        return target

    def now(self) -> float:
        return float(self._core.getTime())

    def _presses(self, names: list[str]) -> list[Any]:
        """Key presses among ``names`` since the last call, held or released, by time."""
        got = (self.kb.getKeys(keyList=names, waitRelease=False)
               + self.kb.getKeys(keyList=names, waitRelease=True))
        unique = list({id(k): k for k in got}.values())
        return sorted(unique, key=lambda k: float(k.tDown))

    def _check_quit(self) -> None:
        if self._presses(list(self.config.keys.quit)):
            raise Escaped

    def _frames_of(self, stim: Any, n: int) -> None:
        for _ in range(n):
            if stim is not None:
                stim.draw()
            self._flip()
            self._check_quit()
            self.responder.tick(self.now())

    # -- screens and trials --------------------------------------------------------------

    def wait(self, name: str, text: str, max_s: float | None = None) -> None:
        """Show ``text`` until the advance key (or ``max_s`` seconds)."""
        stim = self._text(text)
        self.clocks.rest()  # making the text is not a frame
        self.kb.clearEvents()
        stim.draw()
        shown = self._flip()
        self.log.write("screen", name=name, waiting_for=self.config.keys.advance)
        self.responder.on_screen(name, shown)
        listen = [*self.config.keys.quit, self.config.keys.advance]
        while True:
            for press in self._presses(listen):
                if press.name in self.config.keys.quit:
                    raise Escaped
                if float(press.tDown) >= shown:
                    self.log.write("advance", name=name)
                    return
            now = self.now()
            if max_s is not None and now - shown >= max_s:
                return
            self.responder.tick(now)
            stim.draw()
            self._flip()

    def trial(self, trial: Trial) -> Outcome:
        """Present one trial and return what happened (see the module docstring)."""
        stim = self.images[(trial["source"], trial["image"])]
        n = self.frames
        self._frames_of(self.fixation, n.fixation)
        self._check_quit()
        self.kb.clearEvents()
        stim.draw()
        before = self.clocks.returned
        if self.capture is not None:
            self._save_back_buffer(trial)
            self.clocks.rest()
            before = None
        onset = self._flip()
        if before is not None:
            self.clocks.onset_work.append(self.clocks.work[-1])
        self.log.write("onset", block=trial["block"], phase=trial["phase"],
                       trial=trial["trial"], stimulus=trial["stimulus"])
        self.responder.on_onset(trial, onset)
        listen = [*self.config.keys.quit, *self.category_of]
        flips, press = [onset], None
        while True:
            for p in self._presses(listen):
                if p.name in self.config.keys.quit:
                    raise Escaped
                if press is None and float(p.tDown) >= onset:
                    press = p
            if press is not None or len(flips) >= n.response:
                break
            self.responder.tick(self.now())
            if len(flips) < n.stimulus:
                stim.draw()
            flips.append(self._flip())
        shown = min(len(flips), n.stimulus)
        key = press.name if press is not None else None
        response = self.category_of.get(key) if key is not None else None
        after = None
        if trial["feedback"] and n.feedback > 0:
            kind = "timeout" if response is None else (
                "correct" if response == trial["category"] else "incorrect")
            after = self.feedback[(kind, trial["category"])]
        if shown == len(flips):  # the image is still on: the next flip takes it off
            if after is not None:
                after.draw()
            flips.append(self._flip())
            self._check_quit()
            remaining = n.feedback - 1 if after is not None else 0
        else:
            remaining = n.feedback if after is not None else 0
        self._frames_of(after, remaining)
        intervals = np.diff(flips[: shown + 1])
        dropped = int(np.sum(intervals > DROP_FACTOR / self.refresh_hz))
        self.clocks.stimulus_frames += shown
        self.clocks.stimulus_dropped += dropped
        rt = float(press.tDown) - onset if press is not None else None
        self.log.write("response", block=trial["block"], trial=trial["trial"],
                       key=key or "-", rt=f"{rt:.4f}" if rt is not None else "-")
        return Outcome(key, response, rt, onset, flips[shown] - onset, shown, dropped)

    def _save_back_buffer(self, trial: Trial) -> None:
        assert self.capture is not None
        self.capture.mkdir(parents=True, exist_ok=True)
        image = self.win.getMovieFrame(buffer="back")
        self.win.movieFrames.clear()
        from toolkit.io import write_bytes

        buffer = io.BytesIO()  # written whole under its name, or not at all
        image.save(buffer, format="PNG", compress_level=1)
        write_bytes(self.capture / f"onset-b{trial['block']:02d}-t{trial['trial']:03d}.png",
                    buffer.getvalue())

    # -- facts for the sidecar -----------------------------------------------------------

    def screen(self) -> dict[str, Any]:
        """The display this part ran on."""
        from pyglet import gl

        cfg = self.config
        return {"gl_vendor": str(gl.gl_info.get_vendor()),
                "gl_renderer": str(gl.gl_info.get_renderer()),
                "gl_version": str(gl.gl_info.get_version()),
                "window_size": [int(v) for v in self.win.size],
                "fullscr": cfg.window.fullscr, "screen": cfg.window.screen,
                "screen_px": list(self.screen_px),
                "win_type": "pyglet", "stimulus_units": cfg.stimulus.units,
                "monitor": cfg.monitor.to_dict(),
                "keyboard_backend": str(self.kb.getBackend())}

    def timing(self) -> dict[str, Any]:
        """Refresh rate, frames per trial part, frame-interval statistics, dropped frames."""
        c, period = self.clocks, 1.0 / self.refresh_hz if self.refresh_hz else 0.0
        source = ("config" if self.config.window.refresh_hz else
                  "measured" if self.pacing == "vsync" else "default")
        return {
            "pacing": self.pacing,
            "refresh_hz": round(self.refresh_hz, 4),
            "refresh_source": source,
            "bare_flips_per_s": round(self.refresh_measured, 4),
            "frame_period_ms": round(period * 1000.0, 4),
            "frames_per_part": {"fixation": self.frames.fixation,
                                "stimulus": self.frames.stimulus,
                                "response": self.frames.response,
                                "feedback": self.frames.feedback},
            "intervals": len(c.intervals),
            "interval_ms": _stats(c.intervals),
            "work_ms": _stats(c.work),
            "onset_work_ms": _stats(c.onset_work),
            "dropped_frames": int(sum(i > DROP_FACTOR * period for i in c.intervals)),
            "stimulus_frames": c.stimulus_frames,
            "stimulus_dropped_frames": c.stimulus_dropped,
        }

    def close(self) -> None:
        if self.win is not None:
            self.win.close()
            self.win = None
