"""The PsychoPy part of a session: window, preloaded images, the frame loop, feedback, Escape.

Everything is timed in frames. With ``window.pacing = "vsync"`` a frame is a refresh of the
display (its rate measured when the window opens, or the configured one); a display that
cannot wait for the vertical blank (Xvfb: its GL context has no swap control) is paced by a
software clock instead (``"clock"``, at ``refresh_hz`` or 60 Hz): each flip returns at the
next boundary of that clock, as a synchronised flip would, so durations, frame counts and
dropped frames keep their meaning. ``"auto"`` picks by the GL context.

Every image is decoded, linearised if the monitor says so (:func:`linearization`), and made
into an ``ImageStim`` (its texture uploaded, and drawn once off screen) before the first
trial, and every feedback text is made in advance, so nothing
is decoded or laid out at an onset. Responses come from PsychoPy's
``Keyboard`` with the ptb backend; response times are key-down times (ptb's hardware
time stamps) minus the onset flip time, on the same clock. Every key press is taken, used
or not, and recorded with what was on screen at its key-down (:class:`Press`). A quit key
(Escape) in any frame loop raises :class:`Escaped`.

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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.experiment.config import Config, frames
from toolkit.experiment.datafile import Log
from toolkit.experiment.design import Trial
from toolkit.experiment.hooks import Hooks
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
class Press:
    """One key press, whatever the key and whenever it came (times on PsychoPy's clock)."""

    key: str
    t: float
    during: str
    """What was on screen at the key-down: fixation, image, blank, feedback, screen:<name>."""
    session_trial: int | None
    """The trial it fell in (``None`` at a screen)."""
    used: bool = False
    """Taken as the response, the advance or the quit (else a stray press)."""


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


def keys_text(keys: Mapping[str, str]) -> str:
    """'F for K or J for L': the ``{keys}`` placeholder of the texts."""
    def name(key: str) -> str:
        return key.upper() if len(key) == 1 else key

    return " or ".join(f"{name(k)} for {c}" for c, k in keys.items())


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


def monitor_for(config: Config, screen_px: tuple[int, int]) -> Any:
    """The session's PsychoPy ``Monitor``: the Monitor Center monitor ``monitor.name``, with
    the config's width, distance and resolution only where its calibration has none; or,
    without a name, a throwaway one made from the config."""
    from psychopy import monitors

    m = config.monitor
    if not m.name:
        monitor = monitors.Monitor("embryo-session", width=m.width_cm, distance=m.distance_cm,
                                   autoLog=False)
        monitor.setSizePix(list(screen_px))
        return monitor
    known = sorted(monitors.getAllMonitors())
    if m.name not in known:
        raise InputError(f"setting 'monitor.name' = {m.name!r}: PsychoPy's Monitor Center has "
                         f"no such monitor (it has {known or 'none'}); expected the name of "
                         "one saved there")
    monitor = monitors.Monitor(m.name, autoLog=False)
    if not monitor.getWidth():
        monitor.setWidth(m.width_cm)
    if not monitor.getDistance():
        monitor.setDistance(m.distance_cm)
    if not monitor.getSizePix():
        monitor.setSizePix(list(screen_px))
    return monitor


def calibration(config: Config, monitor: Any) -> dict[str, Any]:
    """What the sidecar records of the monitor: its name, calibration, gamma, linearisation
    (``monitor`` ``None``: only the config's settings were needed)."""
    m = config.monitor
    if monitor is None:
        return {"name": None, "calibration": None, "calibration_date": None,
                "width_cm": m.width_cm, "distance_cm": m.distance_cm, "size_px": None,
                "gamma": m.gamma or None, "linearize_method": None, "linearized": False}
    gamma = monitor.getGamma()
    date = monitor.getCalibDate() if m.name else None
    return {"name": m.name or None,
            "calibration": monitor.currentCalibName if m.name else None,
            "calibration_date": _calibration_date(date),
            "width_cm": monitor.getWidth(), "distance_cm": monitor.getDistance(),
            "size_px": [int(v) for v in monitor.getSizePix()],
            "gamma": m.gamma or (None if gamma is None else np.asarray(gamma).tolist()),
            "linearize_method": monitor.getLinearizeMethod() if m.name else None,
            "linearized": m.linearize}


def _calibration_date(date: Any) -> str | None:
    """Monitor Center's calibration date (a time stamp once saved, a struct_time before)."""
    if isinstance(date, (int, float)):
        date = time.localtime(date)
    if isinstance(date, time.struct_time):
        return time.strftime("%Y-%m-%dT%H:%M:%S", date)
    return None if date is None else str(date)


def linearization(config: Config, monitor: Any) -> np.ndarray | None:
    """The 256 x 3 lookup table (uint8) that takes each sRGB value to the value this monitor
    shows at the value's intended luminance (``None`` when ``monitor.linearize`` is off).

    The intended luminance of value v is Lmin + (Lmax - Lmin) * sRGB-decoded v; the value
    that gives it comes from ``monitor.gamma`` (y = x ** gamma), or else from the Monitor
    Center calibration through PsychoPy's ``Monitor.linearizeLums`` (its fitted gamma
    functions, or its measured luminances).
    """
    m = config.monitor
    if not m.linearize:
        return None
    from psychopy import monitors

    from toolkit.rendering.textures import srgb_to_linear

    wanted = np.repeat(srgb_to_linear(np.arange(256) / 255.0)[:, None], 3, axis=1)
    if m.gamma > 0:
        values = monitors.gammaInvFun(wanted.ravel(), 0.0, 1.0, m.gamma, eq=1).reshape(256, 3)
    elif m.name and monitor.getLinearizeMethod() in (1, 2, 3, 4) and (
            monitor.getGamma() is not None or monitor.getLinearizeMethod() == 3):
        values = monitor.linearizeLums(wanted)
    else:
        raise InputError("setting 'monitor.linearize' = true needs the display's gamma: set "
                         "'monitor.gamma', or name a calibrated Monitor Center monitor in "
                         "'monitor.name'")
    values = np.asarray(values, dtype=float)
    if values.shape != (256, 3) or not np.all(np.isfinite(values)):
        raise InputError(f"monitor {m.name!r}: its calibration gives no usable luminance "
                         "function; expected a gamma fit or measured luminances from "
                         "Monitor Center")
    return np.clip(np.rint(values * 255.0), 0, 255).astype(np.uint8)


def display_size(config: Config, key: tuple[str, str], size: tuple[int, int],
                 reference_px: int) -> tuple[str, tuple[float, float]]:
    """The units and size an image of ``size`` pixels is shown at (``key`` is its source and
    file; fragments are scaled as :class:`Fragments` says, ``reference_px`` being the
    largest side of the set's trial images)."""
    s, f = config.stimulus, config.fragments
    w, h = size
    if key[0] == "fragments" and f.size > 0:
        return s.units, (w * f.size / max(w, h), h * f.size / max(w, h))
    if key[0] == "fragments" and s.size > 0:
        return s.units, (w * s.size / reference_px, h * s.size / reference_px)
    if s.size > 0:
        return s.units, (w * s.size / max(w, h), h * s.size / max(w, h))
    return "pix", (float(w), float(h))


def screen_scale(units: str, size: tuple[float, float], pixels: tuple[int, int],
                 monitor: Any, window_px: tuple[int, int]) -> tuple[float, float]:
    """Screen pixels per image pixel, across and down, of an image of ``pixels`` shown at
    ``size`` in ``units`` (``monitor``: PsychoPy's, needed for degrees and cm only)."""
    if units in ("deg", "cm"):
        from psychopy.tools import monitorunittools as mut

        convert = mut.deg2pix if units == "deg" else mut.cm2pix
        shown = (float(convert(size[0], monitor)), float(convert(size[1], monitor)))
    elif units == "pix":
        shown = size
    elif units == "height":
        shown = (size[0] * window_px[1], size[1] * window_px[1])
    else:  # norm
        shown = (size[0] * window_px[0] / 2.0, size[1] * window_px[1] / 2.0)
    return shown[0] / pixels[0], shown[1] / pixels[1]


def check_scaling(config: Config, sizes: Mapping[tuple[str, str], tuple[int, int]],
                  reference_px: int, monitor: Any, window_px: tuple[int, int]
                  ) -> dict[str, Any]:
    """Refuse images that nearest-neighbour sampling would show at a non-integer scale (some
    rows and columns doubled, others not); with ``stimulus.interpolate`` such a scale is
    allowed and returned as a warning. Returns the scales found (for the sidecar)."""
    scales = {}
    for key, pixels in sizes.items():
        units, size = display_size(config, key, pixels, reference_px)
        sx, sy = screen_scale(units, size, pixels, monitor, window_px)
        scales[key] = (round(sx, 6), round(sy, 6))
    odd = {k: v for k, v in scales.items()
           if any(abs(c - round(c)) > 1e-3 or round(c) < 1 for c in v)}
    s = config.stimulus
    found = sorted(set(scales.values()))
    record = {"scales": [list(v) for v in found], "pixel_for_pixel": found == [(1.0, 1.0)],
              "warning": None}
    if odd:
        key, (sx, sy) = sorted(odd.items())[0]
        w, h = sizes[key]
        what = (f"stimulus.size = {s.size:g} {s.units} shows the {w} x {h}-pixel image {key[1]} "
                f"at {sx:.3f} x {sy:.3f} screen pixels per image pixel")
        if not s.interpolate:
            raise InputError(f"{what}; nearest-neighbour sampling doubles some of its rows "
                             "and columns and not others. Expected a whole-number scale: "
                             "build the images at the size shown, set stimulus.size = 0 "
                             "(pixel for pixel) or a whole multiple of their size, or set "
                             "stimulus.interpolate = true to filter them")
        record["warning"] = f"{what}, filtered (linear interpolation)"
    return record


def screen_pixels(config: Config) -> tuple[int, int]:
    """The resolution of the session's screen (``monitor.width_px`` overrides the width
    the system reports, keeping its aspect ratio)."""
    screen_px = _screen_size(config.window.screen)
    if config.monitor.width_px:
        w = config.monitor.width_px
        screen_px = (w, round(w * screen_px[1] / screen_px[0]))
    return screen_px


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
    hooks : Hooks, optional
        Called at each image onset, offset and response (:mod:`toolkit.experiment.hooks`).
    """

    def __init__(self, config: Config, keys: Mapping[str, str], responder: Responder,
                 log: Log, capture: str | os.PathLike[str] | None = None,
                 hooks: Hooks | None = None) -> None:
        self.config, self.keys, self.responder, self.log = config, dict(keys), responder, log
        self.hooks = hooks or Hooks()
        self.diode: Any = None
        self.prompt: Any = None
        self.tones: dict[str, Any] = {}
        self.sound = "off"
        self.examples: list[Any] = []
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
        self.monitor: Any = None
        self.lut: np.ndarray | None = None
        self.presses: list[Press] = []
        self._seen: set[tuple[str, float]] = set()
        self.onsets: dict[int, float] = {}
        self._marks: list[tuple[float, str, int | None]] = []

    # -- opening -------------------------------------------------------------------------

    def open(self) -> None:
        """Open the window and the keyboard, and measure the refresh rate."""
        cfg = self.config
        try:
            from psychopy import logging as plog

            plog.console.setLevel(plog.ERROR)
            from psychopy import core, visual
            from psychopy.hardware import keyboard
        except Exception as exc:  # pyglet raises its own types when there is no display
            raise InputError(f"cannot start PsychoPy: {type(exc).__name__}: {exc}") from None
        self._core, self._visual = core, visual
        self.screen_px = screen_pixels(cfg)
        self.monitor = monitor_for(cfg, self.screen_px)
        self.lut = linearization(cfg, self.monitor)
        # The window gets a Monitor Center monitor's geometry only: given a gamma, PsychoPy
        # would load it into the display's gamma table, on top of (or instead of) the
        # linearisation here. The config's own monitor has geometry only already.
        geometry = self.monitor
        if cfg.monitor.name:
            from psychopy import monitors

            geometry = monitors.Monitor("embryo-session", width=self.monitor.getWidth(),
                                        distance=self.monitor.getDistance(), autoLog=False)
            geometry.setSizePix(list(self.monitor.getSizePix()))
        try:
            self.win = visual.Window(
                size=list(cfg.window.size), fullscr=cfg.window.fullscr,
                screen=cfg.window.screen, units="pix", color=self._rgb(cfg.window.color),
                colorSpace="rgb255", winType="pyglet", monitor=geometry,
                allowGUI=False, checkTiming=False, gammaErrorPolicy="warn", waitBlanking=True)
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
                                        color=self._rgb(cfg.text.color), colorSpace="rgb255")
        if cfg.photodiode.enabled:
            d, (w, h) = cfg.photodiode, self.win.size
            x = (-1 if d.corner.endswith("left") else 1) * (w - d.size_px) / 2
            y = (-1 if d.corner.startswith("bottom") else 1) * (h - d.size_px) / 2
            self.diode = visual.Rect(self.win, width=d.size_px, height=d.size_px, pos=(x, y),
                                     units="pix", fillColor=[0, 0, 0], lineWidth=0,
                                     colorSpace="rgb255")
        self.feedback = {}
        for category in self.keys:
            for kind in ("correct", "incorrect", "timeout"):
                text = getattr(cfg.feedback, kind).format(category=category)
                self.feedback[(kind, category)] = self._text(
                    text, getattr(cfg.feedback, f"{kind}_color"))
        self.tones, self.sound = self._tones()
        if cfg.text.prompt:
            self.prompt = self._text(cfg.text.prompt.format(keys=keys_text(self.keys)))
            self.prompt.pos = (0, -self.win.size[1] / 2 + 1.5 * cfg.text.height)
        self.responder.attach(self.kb, self.keys, cfg.keys.advance)

    def _tones(self) -> tuple[dict[str, Any], str]:
        """The feedback tones, and what became of them: "off", "on (<audio library>)", or
        "unavailable (<why>)" where PsychoPy's sound module finds no working device."""
        f = self.config.feedback
        if not f.sound:
            return {}, "off"
        try:
            from psychopy import sound

            high = sound.Sound(f.correct_hz, secs=f.sound_s)
            low = sound.Sound(f.incorrect_hz, secs=f.sound_s)
        except Exception as exc:  # no device: PsychPortAudio and the others raise their own
            why = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc) else ''}"
            status = f"unavailable ({why})"
            self.log.write("sound", status=status.replace(" ", "_"))
            return {}, status
        return ({"correct": high, "incorrect": low, "timeout": low},
                f"on ({getattr(sound, 'audioLib', '?')})")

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

    def _text(self, text: str, color: tuple[int, int, int] | None = None) -> Any:
        t = self.config.text
        return self._visual.TextStim(self.win, text=text, height=t.height, units="pix",
                                     color=self._rgb(color or t.color), colorSpace="rgb255",
                                     wrapWidth=t.wrap)

    def _rgb(self, color: tuple[int, ...]) -> list[int]:
        """A 0..255 colour as the window is given it: through the linearisation, if any."""
        if self.lut is None:
            return list(color)
        return [int(self.lut[c, i]) for i, c in enumerate(color)]

    def _linearized(self, image: Any) -> Any:
        """A PIL image with the linearisation applied to its colour channels."""
        if self.lut is None:
            return image
        table = [int(v) for v in self.lut.T.ravel()]
        if image.mode == "RGBA":
            table += list(range(256))
        return image.point(table)

    def preload(self, images: Mapping[tuple[str, str], Any], reference_px: int,
                examples: Sequence[tuple[tuple[str, str], str]] = ()) -> None:
        """Make an ``ImageStim`` of each decoded image (PIL), and draw each once unseen.

        ``reference_px`` is the largest side of the set's trial images: a fragment shown
        with ``fragments.size = 0`` is scaled as they are. ``examples`` are the images (and
        their captions) the instructions show, in a row under the text.
        """
        for key, image in images.items():
            units, size = display_size(self.config, key, image.size, reference_px)
            stim = self._visual.ImageStim(self.win, image=self._linearized(image), units=units,
                                          size=size,
                                          interpolate=self.config.stimulus.interpolate)
            stim.draw()
            self.images[key] = stim
        w, h = self.win.size
        side = min(256.0, 0.8 * w / max(len(examples), 1), 0.35 * h)
        self.examples = []
        for i, (key, caption) in enumerate(examples):
            image = images[key]
            x, y = (i - (len(examples) - 1) / 2) * 1.25 * side, -0.2 * h
            scale = side / max(image.size)
            picture = self._visual.ImageStim(
                self.win, image=self._linearized(image), units="pix", pos=(x, y),
                size=(image.size[0] * scale, image.size[1] * scale), interpolate=True)
            label = self._text(caption)
            label.pos = (x, y - side / 2 - self.config.text.height)
            self.examples += [picture, label]
        texts = [self.fixation, *self.feedback.values(), *self.examples]
        if self.prompt is not None:
            texts.append(self.prompt)
        for text in texts:  # glyphs and shaders, too
            text.draw()
        self.win.clearBuffer()
        self.win.flip()  # the first draws of each texture are done before any frame counts
        self.clocks.rest()

    # -- frames and keys -----------------------------------------------------------------

    def _photodiode(self, image: bool) -> None:
        """Draw the photodiode patch (if any): white on an image frame, black otherwise."""
        if self.diode is not None:
            self.diode.fillColor = [255, 255, 255] if image else [0, 0, 0]
            self.diode.draw()

    def _flip(self, image: bool = False) -> float:
        """Flip (``image``: the frame shows the trial image); returns the frame's time (its
        swap, or its clock boundary when paced)."""
        c = self.clocks
        self._photodiode(image)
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

    def _mark(self, t: float, during: str, session_trial: int | None = None) -> None:
        """From time ``t`` on, ``during`` is on screen (for labelling key presses)."""
        self._marks = [*self._marks[-15:], (t, during, session_trial)]

    def _context(self, t: float) -> tuple[str, int | None]:
        earlier = [m for m in self._marks if m[0] <= t] or self._marks[:1]
        return (earlier[-1][1], earlier[-1][2]) if earlier else ("start", None)

    def _presses(self, names: list[str]) -> list[Press]:
        """Take every key press since the last call (held or released), record each in
        :attr:`presses`, and return those among ``names``, by time."""
        got = (self.kb.getKeys(waitRelease=False) + self.kb.getKeys(waitRelease=True))
        # A key still held when polled comes back once more when it is released.
        fresh = {(str(k.name), float(k.tDown)): k for k in got}.keys() - self._seen
        taken = []
        for name, t in sorted(fresh, key=lambda p: p[1]):
            self._seen = {p for p in self._seen if p[1] > t - 600.0} | {(name, t)}
            press = Press(name, t, *self._context(t))
            self.presses.append(press)
            if press.key in names:
                taken.append(press)
        return taken

    def take_presses(self) -> list[dict[str, Any]]:
        """The presses recorded since the last call, as the key file's values (times since
        the Unix epoch; ``since_onset`` from the image onset of the press's trial)."""
        out = []
        for p in self.presses:
            onset = self.onsets.get(p.session_trial) if p.session_trial is not None else None
            out.append({"session_trial": p.session_trial, "during": p.during, "key": p.key,
                        "t": p.t + self.epoch_offset,
                        "since_onset": p.t - onset if onset is not None else None,
                        "used": p.used})
        self.presses = []
        return out

    def _check_quit(self) -> None:
        quit_presses = self._presses(list(self.config.keys.quit))
        if quit_presses:
            quit_presses[0].used = True
            raise Escaped

    def _frames_of(self, stim: Any, n: int, during: str | None = None,
                   session_trial: int | None = None, capture: str | None = None) -> None:
        for i in range(n):
            if stim is not None:
                stim.draw()
            if i == 0 and capture is not None:
                self._capture(capture)
            t = self._flip()
            if i == 0 and during is not None:
                self._mark(t, during, session_trial)
            self._check_quit()
            self.responder.tick(self.now())

    # -- screens and trials --------------------------------------------------------------

    def wait(self, name: str, text: str, max_s: float | None = None,
             examples: bool = False) -> None:
        """Show ``text`` (with ``examples``: above the example images of :meth:`preload`)
        until the advance key (or ``max_s`` seconds)."""
        parts = [self._text(text)]
        if examples and self.examples:
            parts[0].pos = (0, 0.22 * self.win.size[1])
            parts += self.examples
        self.clocks.rest()  # making the text is not a frame
        self._check_quit()  # and keys pressed before the screen are recorded as stray
        for part in parts:
            part.draw()
        self._capture(f"screen-{name}")
        shown = self._flip()
        self._mark(shown, f"screen:{name}")
        self.log.write("screen", name=name, waiting_for=self.config.keys.advance,
                       **({} if max_s is None else {"or_closes_after_s": f"{max_s:g}"}))
        self.responder.on_screen(name, shown)
        listen = [*self.config.keys.quit, self.config.keys.advance]
        while True:
            for press in self._presses(listen):
                if press.key in self.config.keys.quit:
                    press.used = True
                    raise Escaped
                if press.t >= shown:
                    press.used = True
                    self.log.write("advance", name=name)
                    return
            now = self.now()
            if max_s is not None and now - shown >= max_s:
                return
            self.responder.tick(now)
            for part in parts:
                part.draw()
            self._flip()

    def trial(self, trial: Trial, session_trial: int) -> Outcome:
        """Present one trial (number ``session_trial`` of the session) and return what
        happened (see the module docstring); its key presses are in :attr:`presses`."""
        stim = self.images[(trial["source"], trial["image"])]
        n = self.frames
        self._mark(self.now(), "fixation", session_trial)
        self._frames_of(self.fixation, n.fixation)
        self._check_quit()
        stim.draw()
        self._draw_prompt()
        before = self.clocks.returned
        if self.capture is not None:
            self._photodiode(True)
            self._save_back_buffer(f"onset-b{trial['block']:02d}-t{trial['trial']:03d}")
            self.clocks.rest()
            before = None
        onset = self._flip(image=True)
        self._mark(onset, "image", session_trial)
        self.onsets[session_trial] = onset
        event = {**trial, "session_trial": session_trial}
        if self.hooks.onset is not None:
            self.hooks.onset(event, onset + self.epoch_offset)
        if before is not None:
            self.clocks.onset_work.append(self.clocks.work[-1])
        self.log.write("onset", block=trial["block"], phase=trial["phase"],
                       trial=trial["trial"], stimulus=trial["stimulus"])
        self.responder.on_onset(trial, onset)
        listen = [*self.config.keys.quit, *self.category_of]
        flips, press = [onset], None
        while True:
            for p in self._presses(listen):
                if p.key in self.config.keys.quit:
                    p.used = True
                    raise Escaped
                if press is None and p.t >= onset:
                    press = p
                    p.used = True
                    if self.hooks.response is not None:
                        self.hooks.response(event, p.key, p.t + self.epoch_offset)
            if press is not None or len(flips) >= n.response:
                break
            self.responder.tick(self.now())
            showing = len(flips) < n.stimulus
            if showing:
                stim.draw()
            self._draw_prompt()  # every frame of this loop is in the response window
            flips.append(self._flip(image=showing))
            if len(flips) == n.stimulus + 1:
                self._mark(flips[-1], "blank", session_trial)
                self._offset(event, flips[-1])
        shown = min(len(flips), n.stimulus)
        key = press.key if press is not None else None
        response = self.category_of.get(key) if key is not None else None
        after = None
        if trial["feedback"] and n.feedback > 0:
            kind = "timeout" if response is None else (
                "correct" if response == trial["category"] else "incorrect")
            after = self.feedback[(kind, trial["category"])]
        # (captured after the offset flip, so that saving it cannot delay the offset)
        shot = f"feedback-{kind}" if after is not None else None
        if after is not None and kind in self.tones:  # sounds with the feedback's first flip
            self.win.callOnFlip(self.tones[kind].play)
        if shown == len(flips):  # the image is still on: the next flip takes it off
            if after is not None:
                after.draw()
            flips.append(self._flip())
            self._mark(flips[-1], "blank" if after is None else "feedback", session_trial)
            self._offset(event, flips[-1])
            self._check_quit()
            remaining = n.feedback - 1 if after is not None else 0
        else:
            remaining = n.feedback if after is not None else 0
        self._frames_of(after, remaining, "feedback", session_trial, shot)
        intervals = np.diff(flips[: shown + 1])
        dropped = int(np.sum(intervals > DROP_FACTOR / self.refresh_hz))
        self.clocks.stimulus_frames += shown
        self.clocks.stimulus_dropped += dropped
        rt = press.t - onset if press is not None else None
        self.log.write("response", block=trial["block"], trial=trial["trial"],
                       key=key or "-", rt=f"{rt:.4f}" if rt is not None else "-")
        return Outcome(key, response, rt, onset, flips[shown] - onset, shown, dropped)

    def _draw_prompt(self) -> None:
        """The key reminder, on the frames during which a response is taken."""
        if self.prompt is not None:
            self.prompt.draw()

    def _offset(self, event: Trial, t: float) -> None:
        if self.hooks.offset is not None:
            self.hooks.offset(event, t + self.epoch_offset)

    def _capture(self, name: str) -> None:
        """With ``capture``, save the back buffer (the frame about to be shown) as
        ``name``.png; the time it takes is not a frame's."""
        if self.capture is not None and not (self.capture / f"{name}.png").exists():
            self._save_back_buffer(name)
            self.clocks.rest()

    def _save_back_buffer(self, name: str) -> None:
        assert self.capture is not None
        self.capture.mkdir(parents=True, exist_ok=True)
        image = self.win.getMovieFrame(buffer="back")
        self.win.movieFrames.clear()
        from toolkit.io import write_bytes

        buffer = io.BytesIO()  # written whole under its name, or not at all
        image.save(buffer, format="PNG", compress_level=1)
        write_bytes(self.capture / f"{name}.png", buffer.getvalue())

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
                "keyboard_backend": str(self.kb.getBackend()), "sound": self.sound}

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
