"""``embryo web``: the session as a static site that runs in any browser.

The site holds

- ``index.html``, ``task.js``, ``style.css``: the page (see ``static/``);
- ``jspsych/``: jsPsych and its keyboard-response plugin, copied from the pinned npm packages
  that ``scripts/setup.sh`` installs (``npm ci``), with their licence;
- ``stimuli/`` and ``fragments/``: the images, byte for byte as the set has them;
- ``study.json``: the set (its manifest sha256 and folder), the config, the columns of the
  data file, the sha256 of every image and how a participant id arrives (URL parameters);
- ``slots/slot-NNN.json``: for a site run without ``embryo serve`` (standalone or in JATOS),
  each counterbalanced slot's assignment and its schedule, made with that slot's session
  seed (from ``--seed``). ``embryo serve`` makes each session's schedule itself, with a fresh
  seed it records, as ``embryo run`` does.

Settings a browser cannot honour are refused when the site is built: a Monitor Center
monitor, linearised luminance, and sizes in degrees or centimetres (a page does not know
the screen's physical size or the viewing distance).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.experiment import datafile, design
from toolkit.experiment.config import Config, load_config
from toolkit.stimset import counterbalance
from toolkit.stimset.manifest import StimulusSet, load_set, require_intact

FORMAT = "embryo-site/1"
"""The ``study.json`` format."""

STATIC = Path(__file__).with_name("static")
"""The page's own files."""

ID_PARAMS = ("PROLIFIC_PID",)
"""URL parameters that always carry a participant id (Prolific's)."""

JSPSYCH = {"jspsych": ("dist/index.browser.min.js", "jspsych.js"),
           "@jspsych/plugin-html-keyboard-response": ("dist/index.browser.min.js",
                                                      "plugin-html-keyboard-response.js")}
"""The npm packages the page loads: file in the package, and its name in ``jspsych/``."""


def node_modules() -> Path:
    """Where ``npm ci`` put the pinned packages (``EMBRYO_NODE_MODULES`` overrides)."""
    given = os.environ.get("EMBRYO_NODE_MODULES")
    return Path(given) if given else Path(__file__).resolve().parents[2] / "node_modules"


def pinned() -> dict[str, str]:
    """The versions ``package.json`` pins, by package."""
    path = Path(__file__).resolve().parents[2] / "package.json"
    if not path.is_file():
        return {}
    return dict(json.loads(path.read_text(encoding="utf-8")).get("dependencies", {}))


def jspsych_files() -> dict[str, Path]:
    """The files to copy into ``jspsych/``, checked: present, and of the pinned versions."""
    root, want = node_modules(), pinned()
    files = {}
    for package, (inside, name) in JSPSYCH.items():
        meta = root / package / "package.json"
        if not meta.is_file():
            raise InputError(f"npm package {package} not found in {root}; expected "
                             "`make setup` (npm ci) to have installed it")
        version = json.loads(meta.read_text(encoding="utf-8")).get("version")
        if package in want and version != want[package]:
            raise InputError(f"npm package {package} in {root} is version {version}; expected "
                             f"{want[package]} (package.json): run `make setup`")
        files[name] = root / package / inside
        licence = root / package / "LICENSE"
        if licence.is_file():
            files[f"LICENSE-{package.split('/')[-1]}"] = licence
    return files


def check_online(cfg: Config) -> None:
    """Refuse the settings a browser cannot honour (one line naming the setting)."""
    if cfg.monitor.name:
        raise InputError(f"setting 'monitor.name' = {cfg.monitor.name!r}: a Monitor Center "
                         "calibration cannot be applied in a browser; expected it empty for "
                         "`embryo web`")
    if cfg.monitor.linearize:
        raise InputError("setting 'monitor.linearize' = true: a browser shows sRGB values as "
                         "the participant's display does; expected false for `embryo web`")
    if cfg.stimulus.units in ("deg", "cm"):
        raise InputError(f"setting 'stimulus.units' = {cfg.stimulus.units!r}: a page does not "
                         "know the screen's size or the viewing distance; expected 'pix', "
                         "'height' or 'norm' for `embryo web`")


def slot_seed(seed: int, slot: int) -> int:
    """The session seed of a slot's schedule in a site run without the server."""
    # 32 bits: the page reads it as a JavaScript number, exact only below 2**53
    return int(np.random.SeedSequence([seed, slot]).generate_state(1)[0])


def slot_plan(stimset: StimulusSet, cfg: Config, fragments: tuple[design.Fragment, ...],
              slot: int, seed: int) -> dict[str, Any]:
    """A slot's assignment and schedule, as ``slots/slot-NNN.json`` holds them."""
    plan = counterbalance.load_design(stimset) or counterbalance.recipe_design(stimset)
    chosen = counterbalance.assignment(stimset, plan, slot)
    design.check_assignment(stimset, chosen, cfg)
    session_seed = slot_seed(seed, slot)
    trials = design.schedule(stimset, chosen, cfg, session_seed, fragments)
    return {"slot": slot, "seed": session_seed, "assignment": chosen.to_dict(),
            "schedule_sha256": design.schedule_sha256(trials), "trials": trials}


def study_record(stimset: StimulusSet, cfg: Config, config: Path | None,
                 fragments: tuple[design.Fragment, ...], seed: int, slots: int,
                 id_param: str, completion_url: str) -> dict[str, Any]:
    """What ``study.json`` holds (see the module docstring)."""
    from PIL import Image

    from toolkit import __version__

    with Image.open(stimset.path(stimset.stimuli[0].image)) as first:
        reference = max(first.size)  # fragments are scaled against it, as in embryo run
    files = {f"stimuli/{s.image}": stimset.files[s.image] for s in stimset.stimuli}
    files.update({f"fragments/{f.image}": f.sha256 for f in fragments})
    return {
        "format": FORMAT, "toolkit": __version__,
        "stimulus_set": {"root": str(stimset.root.resolve()), "name": stimset.name,
                         "sha256": stimset.sha256, "seed": stimset.seed,
                         "categories": list(stimset.categories)},
        "config": cfg.to_dict(),
        "config_file": str(config.resolve()) if config is not None else None,
        "columns": list(datafile.WEB_COLUMNS), "key_columns": list(datafile.KEY_COLUMNS),
        "id_params": [*ID_PARAMS, id_param] if id_param not in ID_PARAMS else list(ID_PARAMS),
        "completion_url": completion_url, "seed": seed, "slots": slots,
        "reference_px": reference,
        "jspsych": pinned().get("jspsych", ""), "files": dict(sorted(files.items())),
    }


def _check_id_param(name: str) -> None:
    if not name or not name.replace("_", "").isalnum():
        raise InputError(f"--id-param {name!r}; expected a URL parameter name of letters, "
                         "digits and '_'")


def build_site(stimuli: str | os.PathLike[str], out: str | os.PathLike[str], *,
               config: str | os.PathLike[str] | None = None, seed: int = 1,
               slots: int | None = None, id_param: str = "participant",
               completion_url: str = "") -> Path:
    """Write the static site of the session over the set ``stimuli`` into ``out``.

    Parameters
    ----------
    stimuli : path
        The stimulus set (verified file by file).
    out : path
        The site's folder: new or empty, or holding this very site already (then nothing
        changes).
    config : path, optional
        The session's ``config.toml`` (the PsychoPy task's); default :class:`Config` ().
    seed : int
        Seed of the slots' schedules for a site run without the server.
    slots : int, optional
        Slots written for a site run without the server; default one counterbalancing
        cycle.
    id_param : str
        The URL parameter that carries the participant id, beside ``PROLIFIC_PID``.
    completion_url : str
        Where the end screen sends the participant (Prolific's completion link); empty:
        nowhere.

    Returns
    -------
    Path
        ``out``.
    """
    from toolkit.experiment.session import fragments_of
    from toolkit.io import staged, write_text

    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed {seed!r}; expected a whole number 0 or more")
    _check_id_param(id_param)
    if completion_url and not completion_url.startswith(("https://", "http://")):
        raise InputError(f"--completion-url {completion_url!r}; expected an http(s) address")
    config_path = Path(config) if config is not None else None
    cfg = load_config(config_path)
    check_online(cfg)
    stimset = load_set(Path(stimuli))
    require_intact(stimset)
    plan = counterbalance.load_design(stimset) or counterbalance.recipe_design(stimset)
    count = counterbalance.cycle(stimset, plan) if slots is None else slots
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 10000:
        raise InputError(f"--slots {slots!r}; expected a whole number 1..10000")
    fragment_root, fragments = fragments_of(cfg, stimset)
    library = jspsych_files()
    record = study_record(stimset, cfg, config_path, fragments, seed, count, id_param,
                          completion_url)
    text = json.dumps(record, indent=1) + "\n"
    target = Path(out)
    if target.is_dir() and any(target.iterdir()):
        existing = target / "study.json"
        if existing.is_file() and existing.read_text(encoding="utf-8") == text:
            return target
        raise InputError(f"--out {target} is not empty; expected a new folder for the site "
                         "(or the same site again)")
    plans = [slot_plan(stimset, cfg, fragments, slot, seed) for slot in range(count)]
    with staged(target, [stimset.root / "manifest.json"]) as stage:
        for name in ("index.html", "task.js", "style.css"):
            shutil.copyfile(STATIC / name, stage / name)
        (stage / "jspsych").mkdir()
        for name, source in library.items():
            shutil.copyfile(source, stage / "jspsych" / name)
        for relative in record["files"]:
            folder, name = relative.split("/", 1)
            source = stimset.root / name if folder == "stimuli" else Path(
                str(fragment_root)) / name
            (stage / relative).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, stage / relative)
        (stage / "slots").mkdir()
        for entry in plans:
            write_text(stage / "slots" / f"slot-{entry['slot']:03d}.json",
                       json.dumps(entry, indent=1) + "\n")
        write_text(stage / "study.json", text)  # last: a site without it is no site
    return target


def load_site(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """A site's ``study.json``, checked: the format, and the files the page needs."""
    from toolkit.io import read_json

    root = Path(folder)
    path = root / "study.json"
    if not path.is_file():
        raise InputError(f"site {root}: study.json not found; expected a folder written by "
                         "`embryo web`")
    record = read_json(path, "site record", FORMAT, InputError)
    for name in ("index.html", "task.js", "jspsych/jspsych.js", *record.get("files", {})):
        if not (root / name).is_file():
            raise InputError(f"site {root}: {name} is missing; expected the site as "
                             "`embryo web` wrote it")
    return record


__all__ = ["build_site", "check_online", "load_site", "slot_plan"]
