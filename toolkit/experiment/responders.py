"""Who answers: the participant at the keyboard, or a simulated observer pressing real keys.

The task always reads its responses from PsychoPy's ``Keyboard`` (ptb backend). A
:class:`Responder` only decides what happens *besides*: the :class:`KeyboardResponder`
does nothing (a person presses the keys), while a :class:`SimulatedObserver` decides an
answer and a response time at each image onset and, when that time comes, sends the key as a
real key event (``xdotool key`` through the X server when a display and xdotool exist, else
injected into PsychoPy's keyboard device), so a simulated session runs exactly the code a
participant's session runs.

Observers (``--simulate NAME``):

``random`` (:class:`RandomObserver`)
    Each category with equal probability.
``bayes`` (:class:`BayesianObserver`)
    Naive-Bayes over binary image features (the paper's Section 6): it learns
    ``p(F_j = 1 | C)`` from the feedback of each training trial (Beta prior, ``prior``
    pseudo-counts), takes the posterior ``p(C | F) ∝ p(C) Π_j p(F_j | C)`` with a flat prior,
    and answers by a softmax of the log posterior (inverse temperature ``beta``) mixed with
    lapses (probability ``lapse`` of a uniformly random answer).

Each decision draws from its own stream ``SeedSequence(seed, spawn_key=(1, block, trial))``,
so a decision never depends on timing, and a data file can be replayed through a fresh
observer (:meth:`SimulatedObserver.decide`). A resumed observer first learns from every
trial already on disk; with ``session.resume_at = "block"`` the unfinished block is then
shown, and learnt from, again, as a person would see it twice.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.experiment.config import Simulate
from toolkit.experiment.design import STREAMS, Trial
from toolkit.stimset.manifest import StimulusSet

OBSERVERS = ("random", "bayes")
"""Names ``--simulate`` accepts."""

ADVANCE_DELAY_S = 0.1
"""How long a simulated observer looks at an instruction screen before pressing on."""

_XKEYSYMS = {
    "escape": "Escape", "space": "space", "return": "Return", "tab": "Tab",
    "backspace": "BackSpace", "left": "Left", "right": "Right", "up": "Up", "down": "Down",
    "lshift": "Shift_L", "rshift": "Shift_R", "lctrl": "Control_L", "rctrl": "Control_R",
    "comma": "comma", "period": "period", "slash": "slash", "semicolon": "semicolon",
    "apostrophe": "apostrophe", "minus": "minus", "equal": "equal",
}


def xkeysym(name: str) -> str:
    """The X keysym xdotool needs for a PsychoPy key name ('escape' -> 'Escape')."""
    if name.startswith("num_") and name[4:].isdigit():
        return f"KP_{name[4:]}"
    return _XKEYSYMS.get(name, name)


# ---------------------------------------------------------------------------------------
# features of the Bayesian observer


def image_features(rgb: np.ndarray, coverage: np.ndarray, grid: int = 4) -> np.ndarray:
    """Raw per-cell features of one image: object coverage, then mean luminance.

    Parameters
    ----------
    rgb : (h, w, 3) uint8
    coverage : (h, w) uint8
        The object mask (255: covered).
    grid : int
        Cells per side.

    Returns
    -------
    (2 * grid * grid,) float64
        Coverage fraction of each cell (row by row), then its mean luma in [0, 1].
    """
    luma = (rgb[..., :3].astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])) / 255.0
    cover = coverage.astype(np.float64) / 255.0
    h, w = cover.shape
    rows = np.linspace(0, h, grid + 1).astype(int)
    cols = np.linspace(0, w, grid + 1).astype(int)
    cells = [(slice(rows[i], rows[i + 1]), slice(cols[j], cols[j + 1]))
             for i in range(grid) for j in range(grid)]
    return np.array([cover[c].mean() for c in cells] + [luma[c].mean() for c in cells])


def observer_features(stimset: StimulusSet, grid: int = 4) -> dict[str, np.ndarray]:
    """Binary features of every stimulus of the set, for the :class:`BayesianObserver`.

    Each image is cut into ``grid`` × ``grid`` cells; a feature is whether a cell's object
    coverage (from the mask), or its mean luminance, is above the median of that value over
    the set's training images. These are honest but simple image features; informative
    fragments (:mod:`toolkit.inference`) can replace them without changing the observer.

    Returns
    -------
    dict
        Stimulus id -> ``(2 * grid * grid,)`` bool.
    """
    from PIL import Image

    raw = {}
    for s in stimset.stimuli:
        with Image.open(stimset.path(s.image)) as img:
            rgb = np.asarray(img.convert("RGB"))
        with Image.open(stimset.path(s.mask)) as mask:
            coverage = np.asarray(mask.convert("L"))
        if coverage.shape != rgb.shape[:2]:
            raise InputError(f"mask {s.mask} is {coverage.shape[1]}x{coverage.shape[0]} but "
                             f"image {s.image} is {rgb.shape[1]}x{rgb.shape[0]}; expected "
                             "the same size")
        raw[s.id] = image_features(rgb, coverage, grid)
    train = [raw[s.id] for s in stimset.select(role="train")]
    if not train:
        raise InputError(f"stimulus set {stimset.root} has no training images")
    threshold = np.median(np.stack(train), axis=0)
    return {sid: values > threshold for sid, values in raw.items()}


def fragment_features(stimset: StimulusSet, selection: str) -> dict[str, np.ndarray]:
    """Binary informative-fragment features of every stimulus (:mod:`toolkit.inference`).

    ``selection`` is a fragment selection's ``selection.json`` or folder, relative to the
    stimulus set; F = 1 where the image's maximum absolute normalised cross-correlation with
    the fragment reaches the fragment's threshold (measured on the clean render of each view
    when the fragments were selected on clean renders).
    """
    from pathlib import Path

    from toolkit.inference.fragments import binary, load_luminance, ncc_max
    from toolkit.inference.informativeness import load_selection
    from toolkit.inference.study import measured_images, measured_path

    path = Path(selection)
    chosen = load_selection(path if path.is_absolute() else stimset.root / path)
    measured = measured_images(stimset, chosen.meta.get("images", "shown"))
    images = [load_luminance(measured_path(stimset, s, measured)) for s in stimset.stimuli]
    window = chosen.meta.get("window")
    values = binary(ncc_max(images, chosen.fragments, window=window), chosen.thresholds)
    return {s.id: row for s, row in zip(stimset.stimuli, values, strict=True)}


# ---------------------------------------------------------------------------------------
# sending real key events


class KeySender:
    """Sends one key press (down and up) as a real event."""

    kind = "none"

    def send(self, key: str) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Wait for anything still being sent."""


class XdotoolSender(KeySender):
    """``xdotool key`` (XTEST) on this process's X display: reaches the ptb keyboard exactly
    as a physical key does. Sent in the background, so the frame loop does not wait."""

    kind = "xdotool"

    def __init__(self, executable: str) -> None:
        self.executable = executable
        self._running: list[subprocess.Popen[bytes]] = []

    def send(self, key: str) -> None:
        self._running = [p for p in self._running if p.poll() is None]
        self._running.append(subprocess.Popen([self.executable, "key", xkeysym(key)],
                                              stdout=subprocess.DEVNULL,
                                              stderr=subprocess.DEVNULL))

    def close(self) -> None:
        for p in self._running:
            p.wait(timeout=10)
        self._running = []


class DeviceSender(KeySender):
    """Injects the press into PsychoPy's keyboard device (when xdotool is not available)."""

    kind = "psychopy-device"

    def __init__(self, keyboard: Any) -> None:
        self.keyboard = keyboard

    def send(self, key: str) -> None:
        from psychopy import core
        from psychopy.hardware.keyboard import KeyPress

        press = KeyPress(code=key, tDown=core.getTime())
        self.keyboard.device.receiveMessage(press)


def key_sender(keyboard: Any) -> KeySender:
    """xdotool when there is an X display and xdotool is installed, else the device."""
    exe = shutil.which("xdotool")
    if exe and os.environ.get("DISPLAY"):
        return XdotoolSender(exe)
    return DeviceSender(keyboard)


# ---------------------------------------------------------------------------------------
# responders


class Responder:
    """Hooks the task calls; the base class (a person at the keyboard) does nothing.

    ``now`` is PsychoPy's clock (``core.getTime()``, the clock of flip times).
    """

    kind = "keyboard"

    def attach(self, keyboard: Any, keys: Mapping[str, str], advance: str) -> None:
        """The session starts: the keyboard, each category's key, and the advance key."""

    def on_screen(self, screen: str, now: float) -> None:
        """An instruction screen waiting for the advance key is up."""

    def on_onset(self, trial: Trial, now: float) -> None:
        """A trial's image has just appeared."""

    def tick(self, now: float) -> None:
        """Called after every frame."""

    def learn(self, trial: Trial) -> None:
        """A training trial ended; its feedback showed ``trial['category']``."""

    def describe(self) -> dict[str, Any]:
        """What the sidecar records about this responder."""
        return {"kind": self.kind}

    def close(self) -> None:
        """The session ends."""


class KeyboardResponder(Responder):
    """A participant pressing keys on PsychoPy's ``Keyboard`` (ptb backend)."""

    kind = "keyboard"


class SimulatedObserver(Responder):
    """Base of observers that decide in code and answer with real key events."""

    kind = "simulated"

    def __init__(self, categories: Sequence[str], seed: int, settings: Simulate) -> None:
        self.categories = tuple(categories)
        self.seed = int(seed)
        self.settings = settings
        self.keys: dict[str, str] = {}
        self.advance = "space"
        self.sender: KeySender | None = None
        self._due: list[tuple[float, str]] = []

    def attach(self, keyboard: Any, keys: Mapping[str, str], advance: str,
               sender: Callable[[Any], KeySender] = key_sender) -> None:
        self.keys, self.advance = dict(keys), advance
        self.sender = sender(keyboard)

    def rng(self, trial: Trial) -> np.random.Generator:
        """The decision stream of one trial."""
        return np.random.default_rng(np.random.SeedSequence(
            self.seed, spawn_key=(STREAMS["observer"], int(trial["block"]),
                                  int(trial["trial"]))))

    def probabilities(self, trial: Trial) -> np.ndarray:
        """Probability of answering each category (in ``self.categories`` order)."""
        raise NotImplementedError

    def decide(self, trial: Trial) -> tuple[str, float]:
        """The category this observer answers on ``trial`` and its response time (s)."""
        rng = self.rng(trial)
        p = self.probabilities(trial)
        category = self.categories[int(rng.choice(len(p), p=p))]
        # Log-normal around rt_s, slower the less sure the observer is (rt_entropy per bit).
        slower = self.settings.rt_entropy * self.uncertainty(trial)
        rt = float(self.settings.rt_s * np.exp(self.settings.rt_sd * rng.standard_normal()
                                               + slower))
        return category, rt

    def uncertainty(self, trial: Trial) -> float:
        """How unsure the observer is on ``trial``, in bits (0 for one that keeps no
        posterior)."""
        return 0.0

    def on_screen(self, screen: str, now: float) -> None:
        self._due.append((now + ADVANCE_DELAY_S, self.advance))

    def on_onset(self, trial: Trial, now: float) -> None:
        category, rt = self.decide(trial)
        self._due.append((now + rt, self.keys[category]))

    def tick(self, now: float) -> None:
        if self.sender is None:
            return
        while self._due and self._due[0][0] <= now:
            _, key = self._due.pop(0)
            self.sender.send(key)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "seed_stream": [self.seed, STREAMS["observer"]],
                "settings": self.settings.to_dict(),
                "sender": self.sender.kind if self.sender else None}

    def close(self) -> None:
        self._due = []
        if self.sender is not None:
            self.sender.close()


class RandomObserver(SimulatedObserver):
    """Answers each category with equal probability."""

    kind = "random"

    def probabilities(self, trial: Trial) -> np.ndarray:
        return np.full(len(self.categories), 1.0 / len(self.categories))


class BayesianObserver(SimulatedObserver):
    """Learns ``p(F|C)`` from training feedback; answers by softmax of the posterior.

    Parameters
    ----------
    categories : sequence of str
    features : dict
        Stimulus id -> ``(d,)`` bool feature vector (:func:`observer_features`). A stimulus
        without features (a fragment) is answered at random.
    seed : int
        The session seed.
    settings : Simulate
        ``beta``, ``lapse``, ``prior`` and the response-time distribution.
    """

    kind = "bayes"

    def __init__(self, categories: Sequence[str], features: Mapping[str, np.ndarray],
                 seed: int, settings: Simulate) -> None:
        super().__init__(categories, seed, settings)
        self.features = {k: np.asarray(v, dtype=bool) for k, v in features.items()}
        dims = {v.shape for v in self.features.values()}
        if len(dims) > 1:
            raise InputError(f"feature vectors of different shapes {sorted(dims)}; expected "
                             "one length for every stimulus")
        d = next(iter(dims))[0] if dims else 0
        self.seen = np.zeros(len(self.categories))
        self.present = np.zeros((len(self.categories), d))

    def likelihood(self) -> np.ndarray:
        """``p(F_j = 1 | C)``, shape (categories, d): posterior means of the Beta prior
        (with ``prior = 0`` the fraction of the category's training images with ``F_j = 1``,
        as in the paper; 0.5 before any image of the category)."""
        a = self.settings.prior
        total = np.broadcast_to(self.seen[:, None] + 2.0 * a, self.present.shape)
        return np.divide(self.present + a, total, out=np.full(self.present.shape, 0.5),
                         where=total > 0)

    def posterior(self, stimulus: str) -> np.ndarray:
        """``p(C | F)`` of a stimulus (flat prior over categories)."""
        f = self.features[stimulus]
        p1 = np.clip(self.likelihood(), 1e-12, 1.0 - 1e-12)
        log = np.where(f, np.log(p1), np.log1p(-p1)).sum(axis=1)
        log -= log.max()
        post = np.exp(log)
        return post / post.sum()

    def uncertainty(self, trial: Trial) -> float:
        """The entropy (bits) of the observer's posterior over the categories."""
        if trial["stimulus"] not in self.features:
            return math.log2(len(self.categories))
        post = self.posterior(trial["stimulus"])
        nonzero = post[post > 0]
        return float(-(nonzero * np.log2(nonzero)).sum())

    def probabilities(self, trial: Trial) -> np.ndarray:
        k = len(self.categories)
        if trial["stimulus"] not in self.features:
            return np.full(k, 1.0 / k)
        log = self.settings.beta * np.log(np.maximum(self.posterior(trial["stimulus"]),
                                                     1e-300))
        soft = np.exp(log - log.max())
        soft /= soft.sum()
        return self.settings.lapse / k + (1.0 - self.settings.lapse) * soft

    def learn(self, trial: Trial) -> None:
        if trial["phase"] != "training" or trial["stimulus"] not in self.features:
            return
        c = self.categories.index(trial["category"])
        self.seen[c] += 1
        self.present[c] += self.features[trial["stimulus"]]


def make_observer(name: str, stimset: StimulusSet, seed: int,
                  settings: Simulate) -> SimulatedObserver:
    """The observer ``--simulate NAME`` asks for."""
    if name == "random":
        return RandomObserver(stimset.categories, seed, settings)
    if name == "bayes":
        features = (fragment_features(stimset, settings.features) if settings.features
                    else observer_features(stimset))
        return BayesianObserver(stimset.categories, features, seed, settings)
    raise InputError(f"simulated observer {name!r}; expected one of {', '.join(OBSERVERS)}")
