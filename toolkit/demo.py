"""The main job end to end: a stimulus set, simulated participants, fragments, analysis, report.

:func:`run_demo` does what a lab does, on the built-in demo recipe, and reuses whatever a
previous run finished:

1. builds the stimulus set (``embryo build``; a finished, intact set is kept);
2. writes the counterbalanced assignments (``embryo assign``);
3. selects informative fragments from the training images (``embryo fragments select``);
4. runs each simulated participant through the real PsychoPy task, each on its own virtual
   screen (``embryo run --simulate bayes``; complete sessions are kept, incomplete ones
   resumed). The observers learn p(F|C) of the selected fragments from feedback and choose
   by softmax with lapses, each participant with its own inverse temperature;
5. analyses every participant (``embryo analyze``, with the observers' own pseudo-count on
   p(F|C) as its alpha, so the chain is checked end to end: the report sets each observer's
   own beta and lapse beside the fitted ones) and writes the HTML report, with the stimuli's
   pictures: contact sheets, the family tree, a morph strip and a PCA strip.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from toolkit.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
DEMO_RECIPE = ROOT / "stimuli" / "recipes" / "demo.toml"
DEMO_CONFIG = ROOT / "experiments" / "category_learning" / "demo.toml"


@dataclass(frozen=True)
class Demo:
    """Where the demo's parts go: folders of these names under ``out``."""

    out: Path
    stimuli: Path
    fragments: Path
    data: Path
    figures: Path
    report: Path

    @classmethod
    def under(cls, out: Path) -> Demo:
        return cls(out, *(out / f.name for f in fields(cls)[1:]))


def say(message: str) -> None:
    from toolkit.progress import say as line

    line(f"embryo demo: {message}", sys.stderr)  # nothing under embryo -q


def run_demo(out: str | Path = "out/demo", recipe: str | Path = DEMO_RECIPE,
             config: str | Path = DEMO_CONFIG, participants: int = 8, parallel: int = 4,
             seed: int = 1) -> Path:
    """Run the whole pipeline into ``out``; returns the report's ``index.html``.

    Parameters
    ----------
    out : path-like
        Everything goes under it: ``stimuli/``, ``fragments/``, ``data/``, ``figures/``,
        ``report/``.
    recipe : path-like
        The stimulus-set recipe (default: ``stimuli/recipes/demo.toml``).
    config : path-like
        The session settings for the simulated participants (default: the study's
        ``demo.toml``, a brisk pace).
    participants : int
        Simulated participants, ``P01``, ``P02``, ...
    parallel : int
        Sessions run at once, each under its own ``xvfb-run``.
    seed : int
        Seed of the participants' session seeds and inverse temperatures.
    """
    from toolkit.experiment.config import Config
    from toolkit.inference.informativeness import load_selection
    from toolkit.inference.study import (
        FragmentSettings,
        analyze_study,
        save_fragments,
        select_fragments,
    )
    from toolkit.io import folder_out
    from toolkit.stimset import counterbalance
    from toolkit.stimset.build import build
    from toolkit.stimset.executors import Local
    from toolkit.stimset.manifest import require_intact
    from toolkit.stimset.recipe import read_recipe

    if participants < 1 or parallel < 1:
        raise InputError(f"{participants} participants, {parallel} at once; expected at "
                         "least 1 of each")
    # Validate everything, then write: the recipe and the config before any folder.
    where = Demo.under(folder_out(out))
    source = read_recipe(recipe)
    Config.from_toml(config)
    where.out.mkdir(parents=True, exist_ok=True)
    say(f"stimulus set from {Path(recipe).name} -> {where.stimuli}")
    with Local() as executor:
        stimset = build(source, where.stimuli, executor)
    require_intact(stimset)
    counterbalance.prepare(stimset, source.recipe.counterbalance, participants)
    selection_file = where.fragments / "selection.json"
    selection = _reuse_selection(selection_file, stimset.sha256)
    if selection is None:
        say("selecting informative fragments from the training images")
        # The default sizes suit 512-pixel images; keep them in proportion to these.
        width = int(stimset.stimuli[0].scene["width"])
        sizes = tuple(max(8, round(z * width / 512)) for z in FragmentSettings().sizes)
        informative, controls = select_fragments(stimset, FragmentSettings(sizes=sizes))
        save_fragments(where.fragments, stimset, informative, controls)
    selection = load_selection(selection_file)
    say(f"{participants} simulated participants through the PsychoPy task "
        f"({parallel} at once)")
    configs = _participant_configs(where, Path(config), selection_file, participants, seed)
    _sessions(where, configs, parallel)
    say("figures of the stimuli (morph and PCA strips)")
    extra = _stimulus_figures(where, stimset)
    say("analysing every participant")
    # With the observers' own model (their pseudo-count on p(F|C)), so that their beta and
    # lapse are what the fits recover.
    prior = Config.from_toml(config).simulate.prior
    report = analyze_study(where.data, stimset, selection, where.report, alpha=prior,
                           extra=extra)
    return report


def _reuse_selection(path: Path, sha256: str) -> object | None:
    """The fragments of a previous run, if they were selected from this very set."""
    from toolkit.inference.informativeness import load_selection

    if not path.is_file():
        return None
    try:
        selection = load_selection(path)
    except InputError:
        return None
    if selection.meta.get("stimulus_set", {}).get("sha256") != sha256:
        return None
    return selection


def _participant_configs(where: Demo, config: Path, selection: Path, participants: int,
                         seed: int) -> list[tuple[str, Path, int]]:
    """(participant, config file, session seed) for each; each observer has its own beta.

    Participant ``i`` draws its beta and session seed from ``SeedSequence(seed, (i,))``, so
    they do not depend on how many participants there are.
    """
    from toolkit.experiment.config import Config
    from toolkit.io import write_text
    from toolkit.params import toml_text

    base = Config.from_toml(config)
    folder = where.data / "configs"
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(participants):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        beta, session_seed = float(rng.uniform(1.0, 6.0)), int(rng.integers(0, 2**31))
        participant = f"P{i + 1:02d}"
        settings = base.to_dict()
        settings["simulate"] = {**settings["simulate"], "beta": round(beta, 3),
                                "features": str(selection.resolve())}
        path = folder / f"{participant}.toml"
        text = toml_text(settings)
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            write_text(path, text)
        out.append((participant, path, session_seed))
    return out


def _sessions(where: Demo, configs: list[tuple[str, Path, int]], parallel: int) -> None:
    """Run the sessions, ``parallel`` at once, starting them in participant order.

    Each session is started only once the one before it has taken its counterbalanced slot
    (its sidecar exists), so participant ``i`` always gets slot ``i``: the demo's data do
    not depend on which process happens to be quicker.
    """
    import time

    from toolkit.experiment.datafile import find, read_sidecar

    logs = where.data / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    running: list[tuple[str, subprocess.Popen[bytes], Path]] = []

    def finish(participant: str, process: subprocess.Popen[bytes], log: Path) -> None:
        status = process.wait()
        lines = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()
        if status != 0:
            raise InputError(f"session of {participant} failed (exit {status}): "
                             f"{lines[-1] if lines else 'no message'} (see {log})")
        say(f"{participant}: {lines[-1] if lines else 'done'}")

    for participant, config, seed in configs:
        sidecar = find(where.data, participant, 1)
        command = [sys.executable, "-m", "toolkit.cli.main", "run", "--participant",
                   participant, "--stimuli", str(where.stimuli), "--data", str(where.data),
                   "--simulate", "bayes"]
        if sidecar is not None:
            if read_sidecar(sidecar).get("completed"):
                say(f"{participant}: complete (kept)")
                continue
            command.append("--resume")
        else:
            command += ["--config", str(config), "--seed", str(seed)]
        while len(running) >= parallel:
            finish(*running.pop(0))
        log = logs / f"{participant}.txt"
        # Each session on its own virtual screen: simulated key presses go to the focused
        # window, so two sessions must never share a display.
        env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
        with open(log, "wb") as sink:
            process = subprocess.Popen(command, env=env, stdout=sink, stderr=subprocess.STDOUT)
        running.append((participant, process, log))
        while find(where.data, participant, 1) is None and process.poll() is None:
            time.sleep(0.05)
    for item in running:
        finish(*item)


def _stimulus_figures(where: Demo, stimset: object) -> dict[str, Path]:
    """Contact sheets, the family tree, a morph strip between the categories, a PCA strip."""
    from toolkit.io import read_mesh
    from toolkit.shapespace.figures import strip
    from toolkit.shapespace.morph import series
    from toolkit.shapespace.pca import fit
    from toolkit.stimset.manifest import StimulusSet

    assert isinstance(stimset, StimulusSet)
    where.figures.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Path] = {f"contact sheet, category {c}": stimset.path(f"sheets/{c}.png")
                                for c in stimset.categories}
    tree = stimset.path("lineage/family-tree.png")
    if tree.is_file():
        figures["family tree"] = tree
    first = {c: next(e for e in stimset.exemplars if e.category == c)
             for c in stimset.categories}
    meshes = {e.id: read_mesh(stimset.path(e.mesh)) for e in stimset.exemplars}
    a, b = (meshes[first[c].id] for c in stimset.categories[:2])
    if a.corresponds(b):
        path = where.figures / "morph.png"
        if not path.is_file():
            t = np.linspace(0.0, 1.0, 7)
            strip(series(a, b, t), [f"t = {v:.2f}" for v in t], path,
                  title=f"morph from {first[stimset.categories[0]].id} to "
                        f"{first[stimset.categories[1]].id}")
        figures["morph strip"] = path
    corresponding = [m for m in meshes.values() if m.corresponds(a)]
    if len(corresponding) >= 3:
        path = where.figures / "pca.png"
        if not path.is_file():
            space = fit(corresponding, scale="sd")
            weights = np.linspace(2.0, -2.0, 7)
            strip(space.strip(0, weights), [f"{w:+.1f} sd" for w in weights], path,
                  title=f"PC1 of all {len(corresponding)} exemplars")
        figures["PCA strip"] = path
    return figures
