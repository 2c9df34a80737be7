"""The settings of a category-learning session: ``config.toml``, frozen and validated.

Every section is a :class:`~toolkit.params.Params`, so an unknown key, a wrong type or a value
out of range is one line naming the dotted setting (``stimulus.duration_s``) and what is
allowed. Durations are given in seconds and converted to frames of the measured refresh rate
when the window opens (:func:`frames`). The response keys are not here: they come from the
participant's counterbalanced assignment (:mod:`toolkit.stimset.counterbalance`).

Texts may use placeholders: ``{keys}`` (the key of each category, e.g. "F for K or J for L")
in ``instructions``, ``test``, ``fragments`` and ``prompt``; ``{block}``, ``{blocks}`` and
``{accuracy}`` (percent correct) in ``block_break``; ``{category}`` (the right category) in
the feedback texts. Any other placeholder is refused when the file is read.
"""

from __future__ import annotations

import math
import os
import string
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from toolkit.errors import InputError
from toolkit.params import Params, choice, number

UNITS = ("pix", "deg", "cm", "height", "norm")
"""PsychoPy units a size may be given in."""


class ConfigError(InputError):
    """A session setting that is unknown, missing, of the wrong type, or out of range."""


@dataclass(frozen=True)
class _Section(Params):
    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = ConfigError


def _check_rgb(name: str, value: tuple[int, ...]) -> None:
    if not all(isinstance(c, int) and 0 <= c <= 255 for c in value):
        raise ConfigError(f"setting '{name}' = {list(value)!r}; expected [r, g, b] integers "
                          "0..255")


def _check_placeholders(name: str, text: str, allowed: tuple[str, ...]) -> None:
    try:
        fields_used = [f for _, f, _, _ in string.Formatter().parse(text) if f is not None]
    except ValueError as exc:
        raise ConfigError(f"setting '{name}' = {text!r} is not a valid text template ({exc}); "
                          "write a literal brace as {{ or }}") from None
    for used in fields_used:
        if used not in allowed:
            hint = ("only " + ", ".join("{" + a + "}" for a in allowed) if allowed
                    else "no placeholders")
            raise ConfigError(f"setting '{name}' uses the placeholder {{{used}}}; expected "
                              f"{hint}")


DATE_FORMAT = "%Y-%m-%d_%Hh%M.%S.%f"
"""PsychoPy's ``data.getDateStr()`` format (to the millisecond): the ``{date}`` of a file name."""


@dataclass(frozen=True)
class Experiment(_Section):
    """The experiment's name and how its data files are named.

    ``data_file`` is the stem of each session's files (``.csv``, ``.json``, ``.log``,
    ``_keys.csv``); it may use ``{participant}``, ``{expName}``, ``{session}`` and
    ``{date}`` (the session's start, PsychoPy's ``data.getDateStr()``). The default is the
    name PsychoPy Builder gives a data file.
    """

    name: str = "category-learning"
    """``expName``: in the file names and in every row."""
    data_file: str = "{participant}_{expName}_{date}"
    dialog: bool = False
    """Ask for the participant, the session and ``fields`` in a start-up dialog (PsychoPy's
    ``gui.DlgFromDict``, like Builder's expInfo) before anything starts."""
    fields: tuple[str, ...] = ()
    """More entries of the start-up dialog (e.g. ``["age", "handedness"]``), kept in the
    sidecar's ``info``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.name or not self.name.replace("-", "").replace("_", "").isalnum():
            raise ConfigError(f"setting 'name' = {self.name!r}; expected letters, digits, "
                              "'-' or '_'")
        _check_placeholders("data_file", self.data_file,
                            ("participant", "expName", "session", "date"))
        reserved = {"participant", "session"}
        for name in self.fields:
            if (not isinstance(name, str) or not name.replace("_", "").isalnum()
                    or name in reserved or self.fields.count(name) > 1):
                raise ConfigError(f"setting 'fields' = {list(self.fields)!r}; expected "
                                  "distinct names of letters, digits and '_', other than "
                                  "participant and session")
        if "{participant}" not in self.data_file or any(
                c in self.data_file for c in "/\\:"):
            raise ConfigError(f"setting 'data_file' = {self.data_file!r}; expected a file "
                              "name stem with {participant} and no folder")


@dataclass(frozen=True)
class Window(_Section):
    """The PsychoPy window."""

    size: tuple[int, int] = (1280, 1024)
    fullscr: bool = False
    screen: int = number(0, 0, 16, "index of the screen to open the window on")
    color: tuple[int, int, int] = (128, 128, 128)
    refresh_hz: float = number(0.0, 0.0, 1000.0,
                               "refresh rate to time by; 0: measured (vsync) or 60 (clock)")
    pacing: str = choice("auto", ("auto", "vsync", "clock"),
                         "what times frames: the display's vertical blank ('vsync'), a "
                         "software clock at refresh_hz for displays that cannot sync, such "
                         "as Xvfb ('clock'), or whichever the GL context supports ('auto')")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not all(isinstance(v, int) and 64 <= v <= 16384 for v in self.size):
            raise ConfigError(f"setting 'size' = {list(self.size)!r}; expected [width, height] "
                              "in pixels, each 64..16384")
        _check_rgb("color", self.color)


@dataclass(frozen=True)
class Monitor(_Section):
    """The display: its size and viewing distance (for sizes in degrees or cm), and how its
    luminance is linearised.

    ``name`` names a monitor calibrated in PsychoPy's Monitor Center; its width, distance,
    resolution and calibration (gamma, or measured luminances) are then used, and the
    settings below only where it has none. ``linearize = true`` maps every image's, the
    background's and the text's sRGB values through the calibration (PsychoPy's
    ``Monitor.linearizeLums``), so that each value shows at its intended luminance
    (Lmin + (Lmax - Lmin) * sRGB-decoded value) rather than at whatever the display's own
    response gives it. The display's own gamma table is left as the operating system has it.
    """

    name: str = ""
    """A Monitor Center monitor; empty: one made from the settings here."""
    width_px: int = number(0, 0, 100000,
                           "horizontal resolution of the screen; 0: the system's value")
    width_cm: float = number(53.0, 1.0, 1000.0, "width of the screen's visible image, cm")
    distance_cm: float = number(57.0, 1.0, 10000.0, "eye-to-screen distance, cm")
    gamma: float = number(0.0, 0.0, 10.0,
                          "display gamma to linearise with; 0: the Monitor Center "
                          "calibration's (none without one)")
    linearize: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.name and (self.name.strip() != self.name or "/" in self.name):
            raise ConfigError(f"setting 'name' = {self.name!r}; expected the name of a "
                              "Monitor Center monitor")
        if 0.0 < self.gamma < 0.1:
            raise ConfigError(f"setting 'gamma' = {self.gamma!r}; expected 0 (the "
                              "calibration's) or a display gamma such as 2.2")


@dataclass(frozen=True)
class Stimulus(_Section):
    """How and how long each trial image is shown."""

    size: float = number(0.0, 0.0, 100000.0,
                         "largest side of the image in `units`; 0 shows it at its own pixels")
    units: str = choice("pix", UNITS, "units of `size`")
    interpolate: bool = False
    """Smooth a scaled image (linear); false shows nearest pixels, and a session refuses a
    size that would show the images at a non-integer scale."""
    duration_s: float = number(1.0, 0.001, 600.0,
                               "longest time the image stays on (it goes at the response)")
    response_s: float = number(3.0, 0.001, 600.0,
                               "time allowed to respond, from image onset (>= duration_s)")
    fixation_s: float = number(0.5, 0.0, 60.0, "fixation cross before each image")
    fixation: str = "+"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.response_s < self.duration_s:
            raise ConfigError(f"setting 'response_s' = {self.response_s!r} is shorter than "
                              f"'duration_s' = {self.duration_s!r}; expected response_s >= "
                              "duration_s")


@dataclass(frozen=True)
class Feedback(_Section):
    """What training trials say after the response."""

    duration_s: float = number(1.0, 0.0, 60.0, "how long the feedback stays on")
    correct: str = "Correct: {category}"
    incorrect: str = "Wrong: it was {category}"
    timeout: str = "Too slow: it was {category}"
    correct_color: tuple[int, int, int] = (90, 220, 110)
    incorrect_color: tuple[int, int, int] = (255, 110, 90)
    timeout_color: tuple[int, int, int] = (255, 205, 80)
    sound: bool = False
    """Also a tone at the feedback's onset (PsychoPy's sound module): high when correct,
    low otherwise. Where no audio device works (Xvfb, a lab machine without one) the
    feedback stays silent, and the log and the sidecar say why."""
    correct_hz: float = number(880.0, 20.0, 20000.0, "tone of a correct answer, Hz")
    incorrect_hz: float = number(220.0, 20.0, 20000.0, "tone of a wrong or late answer, Hz")
    sound_s: float = number(0.15, 0.01, 5.0, "length of the tone, seconds")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("correct", "incorrect", "timeout"):
            _check_placeholders(name, getattr(self, name), ("category",))
            _check_rgb(f"{name}_color", getattr(self, f"{name}_color"))


@dataclass(frozen=True)
class Text(_Section):
    """The instruction screens and the look of all text."""

    height: float = number(28.0, 1.0, 1000.0, "letter height, pixels")
    color: tuple[int, int, int] = (255, 255, 255)
    wrap: float = number(900.0, 50.0, 20000.0, "line width before wrapping, pixels")
    instructions: str = (
        "You will see objects from different categories.\n\n"
        "Press {keys}.\n\n"
        "After each answer you will be told the right category. Answer as quickly and as "
        "accurately as you can.\n\n"
        "Press space to begin.")
    block_break: str = ("Block {block} done: {accuracy}% correct.\n\n"
                        "Take a short rest, then press space to go on.")
    test: str = ("Now you will see new objects and get no feedback.\n\n"
                 "Press {keys}.\n\nPress space to begin.")
    fragments: str = ("Now you will see parts of objects. Which category does each part "
                      "come from?\n\nPress {keys}.\n\nPress space to begin.")
    end: str = "This session is over. Thank you!"
    end_s: float = number(3.0, 0.0, 600.0,
                          "the end screen stays this long, or until the advance key")
    prompt: str = "{keys}"
    """The key reminder at the bottom of the window while a response is taken (empty:
    none)."""
    examples: bool = False
    """The instructions also show one image of each category, captioned with the category
    and its key: the first of the participant's own training images of it. They are
    exposures the participant sees with their category: the sidecar lists them (with
    their sha256) and the log says when; p(F|C) counts only the training trials."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_rgb("color", self.color)
        for name, allowed in (("instructions", ("keys",)), ("test", ("keys",)),
                              ("fragments", ("keys",)), ("prompt", ("keys",)),
                              ("block_break", ("block", "blocks", "accuracy")), ("end", ())):
            _check_placeholders(name, getattr(self, name), allowed)


@dataclass(frozen=True)
class Training(_Section):
    """Training blocks: the assignment's blocks, repeated, with an optional criterion.

    Without a criterion (``criterion = 0``) the session runs every block of the assignment
    ``repetitions`` times. With one, training blocks follow each other (the assignment's
    blocks in turn, reshuffled on each later pass) until a block's accuracy reaches
    ``criterion`` or ``max_blocks`` blocks have run.
    """

    repetitions: int = number(1, 1, 1000, "passes through the assignment's training blocks")
    criterion: float = number(0.0, 0.0, 1.0,
                              "block accuracy that ends training early (0: no criterion)")
    max_blocks: int = number(10, 1, 10000, "most training blocks when there is a criterion")


@dataclass(frozen=True)
class NovelTest(_Section):
    """The test block: the assignment's novel exemplars, without feedback."""

    enabled: bool = True


@dataclass(frozen=True)
class Fragments(_Section):
    """The optional fragment test: fragment images, without feedback.

    ``folder`` (relative paths are taken from the stimulus set's folder) holds PNG files;
    those in a subfolder named after a category belong to that category, those directly in
    the folder have no category (their ``correct`` is left empty).
    """

    enabled: bool = False
    folder: str = "fragments"
    size: float = number(0.0, 0.0, 100000.0,
                         "largest side in stimulus units; 0 scales each fragment as its "
                         "source image is scaled")


@dataclass(frozen=True)
class Photodiode(_Section):
    """A square in a corner of the window, white on exactly the frames that show the image
    and black on every other frame, for a photodiode taped over it to time the onsets by."""

    enabled: bool = False
    size_px: int = number(40, 4, 2000, "side of the square, pixels")
    corner: str = choice("bottom-left", ("bottom-left", "bottom-right", "top-left",
                                         "top-right"), "corner of the window it sits in")


@dataclass(frozen=True)
class Keys(_Section):
    """Keys that are not responses (PsychoPy key names)."""

    quit: tuple[str, ...] = ("escape",)
    advance: str = "space"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.quit or not all(isinstance(k, str) and k for k in self.quit):
            raise ConfigError(f"setting 'quit' = {list(self.quit)!r}; expected a list of key "
                              "names such as ['escape']")
        if self.advance in self.quit or not self.advance:
            raise ConfigError(f"setting 'advance' = {self.advance!r}; expected a key name that "
                              "is not a quit key")


@dataclass(frozen=True)
class Session(_Section):
    """How an interrupted session continues."""

    resume_at: str = choice("trial", ("trial", "block"),
                            "'trial': the next trial not on disk; 'block': the start of the "
                            "first unfinished block (its earlier trials are shown again)")


@dataclass(frozen=True)
class Simulate(_Section):
    """The simulated observers of ``--simulate`` (see :mod:`toolkit.experiment.responders`)."""

    beta: float = number(5.0, 0.0, 1000.0, "softmax inverse temperature on log posteriors")
    lapse: float = number(0.05, 0.0, 1.0, "probability of a uniformly random answer")
    prior: float = number(1.0, 0.0, 1000.0,
                          "pseudo-count of the Beta prior on p(F|C) (0: plain fractions)")
    rt_s: float = number(0.6, 0.001, 60.0, "median simulated response time, seconds")
    rt_sd: float = number(0.25, 0.0, 5.0, "spread of the log response time")
    rt_entropy: float = number(0.0, 0.0, 10.0, "growth of the log response time per bit of "
                                               "the observer's posterior entropy")
    features: str = ""
    """The Bayesian observer's features: empty for coarse grid features of each image, or a
    fragment selection (``selection.json`` of ``embryo fragments select``, or its folder;
    relative to the stimulus set) whose binary fragment features it learns from."""


@dataclass(frozen=True)
class Config(_Section):
    """A whole session (``config.toml``); see each section's class for its settings."""

    FILE: ClassVar[str] = "config"

    experiment: Experiment = field(default_factory=Experiment)
    window: Window = field(default_factory=Window)
    monitor: Monitor = field(default_factory=Monitor)
    stimulus: Stimulus = field(default_factory=Stimulus)
    feedback: Feedback = field(default_factory=Feedback)
    text: Text = field(default_factory=Text)
    training: Training = field(default_factory=Training)
    test: NovelTest = field(default_factory=NovelTest)
    fragments: Fragments = field(default_factory=Fragments)
    photodiode: Photodiode = field(default_factory=Photodiode)
    keys: Keys = field(default_factory=Keys)
    session: Session = field(default_factory=Session)
    simulate: Simulate = field(default_factory=Simulate)


def frames(seconds: float, refresh_hz: float) -> int:
    """Whole frames closest to ``seconds`` at ``refresh_hz`` (at least one if seconds > 0)."""
    if seconds <= 0:
        return 0
    return max(1, math.floor(seconds * refresh_hz + 0.5))


def load_config(path: str | os.PathLike[str] | None = None) -> Config:
    """The config in the TOML file ``path``, or the defaults when ``path`` is ``None``."""
    return Config() if path is None else Config.from_toml(Path(path))
