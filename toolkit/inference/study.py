"""One study's analysis: a stimulus set, its fragments, the experiment's data, the report.

The steps the paper's Protocol 6 takes, over the files the earlier stages wrote:

1. :func:`select_fragments`: candidates cut from the set's training images inside the
   object masks, scored against every training image, MI-maximising thresholds, greedy
   selection of ``k`` informative fragments, and matched uninformative controls.
2. :func:`read_data`: every participant's data file, checked against the set (the sidecar's
   manifest sha256, the columns, each image's sha256 against the manifest).
3. :func:`image_features`: each shown image's binary fragment features, by sha256, cached.
4. :func:`analyze_study`: per-subject exact p(F|C) over the subject's own exposures,
   Bayes-rule predictions of the test choices, the comparison with behaviour, and the report.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from toolkit.errors import InputError
from toolkit.experiment.datafile import sidecars
from toolkit.inference.informativeness import Selection
from toolkit.progress import say
from toolkit.stimset.manifest import Stimulus, StimulusSet

TRAINING, TEST = "training", "test"
"""The experiment's phase names of exposures (with feedback) and of test trials."""

COLUMNS = ("participant", "session", "block", "phase", "trial", "stimulus", "category",
           "image", "image_sha256", "response")
"""Data-file columns the analysis reads."""


@dataclass(frozen=True)
class FragmentSettings:
    """How fragments are chosen (defaults suit 512-pixel images of one object)."""

    k: int = 8
    sizes: tuple[int, ...] = (48, 64, 96)
    candidates: int = 400
    inside: float = 0.5
    """Fraction of a candidate that must lie on the object: below 1, fragments may take in
    the silhouette, which carries much of a shape category's information."""
    min_std: float = 0.08
    """Least standard deviation of a candidate's luminance: smooth shading alone matches
    almost anywhere (NCC near 1), so candidates must hold an edge or a fold."""
    controls: bool = True
    control_mi: float | None = None
    """The most information (bits) a control fragment may carry on the training images
    (``None``: what a fragment carries by chance there, :func:`chance_mi`)."""
    window: int | None = None
    seed: int = 0
    images: str = "auto"
    """Which images fragments are cut from and measured on: ``"shown"`` (what the
    participant saw), ``"clean"`` (a camouflaged set's clean renders of the same views: an
    observer who has found the object), or ``"auto"`` (clean where the set has them)."""


IMAGES = ("auto", "shown", "clean")
"""The values of :attr:`FragmentSettings.images`."""


def measured_images(stimset: StimulusSet, images: str) -> str:
    """``"shown"`` or ``"clean"``: which images of ``stimset`` fragments are measured on."""
    if images not in IMAGES:
        raise InputError(f"fragment images {images!r}; expected one of {', '.join(IMAGES)}")
    has_clean = bool(stimset.stimuli) and all(s.clean for s in stimset.stimuli)
    if images == "clean" and not has_clean:
        raise InputError(f"stimulus set {stimset.root} has no clean renders (a build writes "
                         "them for camouflaged sets only); expected images 'shown'")
    if images == "auto":
        return "clean" if has_clean else "shown"
    return images


def measured_path(stimset: StimulusSet, stimulus: Stimulus, images: str) -> Path:
    """The file of ``stimulus`` that fragments are measured on (``images``: shown, clean)."""
    return stimset.path(stimulus.clean if images == "clean" else stimulus.image)


def training_images(stimset: StimulusSet, images: str = "shown"
                    ) -> tuple[list[str], list[np.ndarray], list[np.ndarray], list[str]]:
    """(stimulus ids, luminance images, object masks, categories) of the training images
    (``images``: the shown images or the clean renders, see :func:`measured_images`)."""
    from PIL import Image

    from toolkit.inference.fragments import load_luminance

    chosen = stimset.select(role="train")
    if not chosen:
        raise InputError(f"stimulus set {stimset.root} has no training images to cut "
                         "fragments from")
    images_, masks = [], []
    for s in chosen:
        images_.append(load_luminance(measured_path(stimset, s, images)))
        with Image.open(stimset.path(s.mask)) as mask:
            masks.append(np.asarray(mask.convert("L")) >= 128)
    return [s.id for s in chosen], images_, masks, [s.category for s in chosen]


def select_fragments(stimset: StimulusSet, settings: FragmentSettings = FragmentSettings()
                     ) -> tuple[Selection, Selection | None]:
    """The ``k`` most informative fragments of the set's training images, and controls.

    Returns
    -------
    informative : Selection
    controls : Selection or None
        As many uninformative fragments (MI near 0), matched in size; ``None`` when
        ``settings.controls`` is off.
    """
    from toolkit.inference.fragments import ncc_max
    from toolkit.inference.informativeness import (
        candidates,
        chance_mi,
        select_greedy,
        uninformative,
    )

    measured = measured_images(stimset, settings.images)
    ids, images, masks, labels = training_images(stimset, measured)
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed))
    pool = candidates(images, masks, settings.sizes, settings.candidates, rng, sources=ids,
                      inside=settings.inside, min_std=settings.min_std)
    scores = ncc_max(images, pool, window=settings.window, progress="scoring candidates")
    meta = {"stimulus_set": {"name": stimset.name, "sha256": stimset.sha256},
            "seed": settings.seed, "categories": list(stimset.categories),
            "sizes": list(settings.sizes), "candidates": len(pool), "inside": settings.inside,
            "min_std": settings.min_std, "images": measured,
            "training_images": len(ids), "window": settings.window}
    choice = select_greedy(scores, labels, settings.k)
    informative = Selection.from_choice(pool, choice, "informative", meta)
    if not settings.controls:
        return informative, None
    bound = settings.control_mi
    if bound is None:
        bound = chance_mi(scores, labels, rng)
    control = uninformative(scores, labels, settings.k, matched_to=choice.indices.tolist(),
                            sizes=[p.size for p in pool], rng=rng, max_mi=bound)
    return informative, Selection.from_choice(pool, control, "uninformative",
                                              {**meta, "control_mi": bound})


def expected_accuracy(stimset: StimulusSet, settings: FragmentSettings | None = None,
                      alpha: float = 1.0) -> dict[str, Any]:
    """How well the fragment ideal observer tells the set's categories apart: trained on
    every training image, tested on every test image (novel exemplars).

    The ``k`` most informative fragments of the training images
    (:func:`select_fragments`; by default fragment sizes scaled to the images' width from
    those for 512 pixels), p(F|C) counted over the training images with ``alpha``
    pseudo-counts (and exactly, ``alpha`` 0), flat priors, the maximum a posteriori category
    with ties split evenly.

    Returns
    -------
    dict
        ``accuracy`` (with ``alpha``), ``accuracy_exact``, ``chance``, ``test_images``,
        ``fragments``, ``mi_bits`` (the fragments' summed information) and
        ``per_category`` (accuracy on each category's test images, with ``alpha``).

    Raises
    ------
    InputError
        If the set has no training or no test images.
    """
    from toolkit.inference.bayes import likelihoods, posteriors
    from toolkit.inference.fragments import binary, load_luminance, ncc_max

    train, test = stimset.select(role="train"), stimset.select(role="test")
    if not train or not test:
        raise InputError(f"stimulus set {stimset.root} has {len(train)} training and "
                         f"{len(test)} test images; expected some of each")
    if settings is None:
        width = int(stimset.stimuli[0].scene.get("width", 512))
        settings = FragmentSettings(sizes=tuple(max(6, round(s * width / 512))
                                                for s in FragmentSettings.sizes))
    informative, _ = select_fragments(stimset, replace(settings, controls=False))
    measured = measured_images(stimset, settings.images)

    def features(stimuli: list[Stimulus]) -> np.ndarray:
        images = [load_luminance(measured_path(stimset, s, measured)) for s in stimuli]
        return binary(ncc_max(images, informative.fragments), informative.thresholds)

    trained, tested = features(train), features(test)
    out: dict[str, Any] = {"chance": 1.0 / len(stimset.categories), "test_images": len(test),
                           "fragments": len(informative.fragments),
                           "mi_bits": float(sum(informative.mi))}
    for key, pseudo in (("accuracy", alpha), ("accuracy_exact", 0.0)):
        lik = likelihoods(trained, [s.category for s in train], alpha=pseudo)
        best = posteriors(lik, "flat", tested).map_set()
        truth = np.array([lik.categories.index(s.category) for s in test])
        right = best[np.arange(len(test)), truth] / best.sum(axis=1)
        out[key] = float(right.mean())
        if key == "accuracy":
            out["per_category"] = {c: float(right[truth == i].mean())
                                   for i, c in enumerate(lik.categories) if (truth == i).any()}
    return out


def save_fragments(folder: str | Path, stimset: StimulusSet, informative: Selection,
                   controls: Selection | None) -> Path:
    """Write the selection (and ``controls/``) with a figure each; returns the JSON path."""
    root = Path(folder)
    sources = _sources(stimset, informative)
    path = informative.save(root)
    _figure(informative, sources, root / "fragments.png")
    if controls is not None:
        controls.save(root / "controls")
        _figure(controls, sources, root / "controls" / "fragments.png")
    return path


def _sources(stimset: StimulusSet, selection: Selection) -> dict[str, Path]:
    """Each stimulus's image the selection's fragments were cut from, by stimulus id."""
    images = selection.meta.get("images", "shown")
    return {s.id: measured_path(stimset, s, images) for s in stimset.stimuli}


def _figure(selection: Selection, sources: Mapping[str, Path], path: Path) -> None:
    import matplotlib.pyplot as plt
    from PIL import Image

    from toolkit.inference.informativeness import plot_fragments

    images = {}
    for f in selection.fragments:
        with Image.open(sources[f.source]) as image:
            images[f.source] = np.asarray(image.convert("RGB"))
    figure = plot_fragments(selection, images, path)
    plt.close(figure)


# -- data -----------------------------------------------------------------------------------


def read_data(folder: str | Path, stimset: StimulusSet) -> pd.DataFrame:
    """Every session's trials in ``folder``, checked against ``stimset``.

    Raises
    ------
    InputError
        No data files; a data file recorded with another stimulus set; missing columns; an
        image whose sha256 in the log differs from the set's manifest.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"data folder not found: {root}")
    records = sidecars(root)
    named = {name for _, r in records for name in (r.get("data_file"), r.get("keys_file"))}
    stray = [p for p in sorted(root.glob("*.csv")) if p.name not in named]
    if stray:
        raise InputError(f"{stray[0]}: no session record names it; expected the JSON the "
                         "experiment writes beside each data file")
    if not records:
        raise InputError(f"{root} holds no data files (session records, <stem>.json, with "
                         "their <stem>.csv); expected the experiment's data folder")
    expected = {s.image: stimset.files[s.image] for s in stimset.stimuli}
    sessions_found = []
    for sidecar, record in records:
        path = sidecar.with_name(str(record.get("data_file", "")))
        try:
            recorded = record["stimulus_set"]["sha256"]
            key = (str(record["participant"]), int(record["session"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{sidecar}: not a session sidecar ({exc})") from None
        if not path.is_file():
            raise InputError(f"{sidecar}: its data file {path.name} is missing")
        if recorded != stimset.sha256:
            raise InputError(f"{path} comes from another stimulus set (manifest sha256 "
                             f"{recorded[:12]}..., expected {stimset.sha256[:12]}... of "
                             f"{stimset.root})")
        sessions_found.append((key, path, bool(record.get("completed"))))
    tables = []
    # In each participant's order of sessions (session10 sorts after session2), so that
    # trial-by-trial learning follows the order of exposure.
    for (participant, session), path, completed in sorted(sessions_found):
        table = _read_session(path, participant, session)
        shown = table[table["phase"].isin((TRAINING, TEST))]
        for image, sha in zip(shown["image"], shown["image_sha256"], strict=True):
            if expected.get(image) != sha:
                raise InputError(f"{path}: image {image} was logged with sha256 "
                                 f"{str(sha)[:12]}..., but the set's manifest has "
                                 f"{str(expected.get(image, 'no such image'))[:12]}...")
        table["completed"] = completed
        tables.append(table)
    return pd.concat(tables, ignore_index=True)


def _same(row: Mapping[str, Any]) -> tuple[Any, ...]:
    """A row's values with NaN as None, so that two rows compare equal (NaN != NaN)."""
    return tuple(None if isinstance(v, float) and math.isnan(v) else v for v in row.values())


def observers(folder: str | Path) -> pd.DataFrame:
    """Who answered in each participant's sessions, from the sidecars: ``observer`` is
    ``"person"`` (the keyboard) or ``"simulated <kind>"`` (``embryo run --simulate``), with a
    simulated observer's own ``true_beta``, ``true_lapse`` and ``true_prior`` (its
    pseudo-count on p(F|C)); NaN for a person, and ``"mixed"`` when the parts differ."""
    rows: dict[str, dict[str, Any]] = {}
    for sidecar, record in sidecars(folder):
        try:
            participant = str(record["participant"])
            parts = [p["responder"] for p in record.get("parts", []) if "responder" in p]
        except (KeyError, TypeError) as exc:
            raise InputError(f"{sidecar}: not a session sidecar ({exc})") from None
        for responder in parts:
            kind = str(responder.get("kind", "keyboard"))
            settings = responder.get("settings", {}) if kind != "keyboard" else {}
            row = {"observer": "person" if kind == "keyboard" else f"simulated {kind}",
                   "true_beta": float(settings.get("beta", math.nan)),
                   "true_lapse": float(settings.get("lapse", math.nan)),
                   "true_prior": float(settings.get("prior", math.nan))}
            before = rows.setdefault(participant, row)
            if _same(before) != _same(row):
                before.update(observer="mixed", true_beta=math.nan, true_lapse=math.nan,
                              true_prior=math.nan)
    return pd.DataFrame([{"participant": p, **r} for p, r in rows.items()],
                        columns=["participant", "observer", "true_beta", "true_lapse",
                                 "true_prior"])


def _read_session(path: Path, participant: str, session: int) -> pd.DataFrame:
    """One data file as a table (a last line cut short by a kill is left out)."""
    from toolkit.experiment.datafile import COLUMNS as WRITTEN
    from toolkit.experiment.datafile import read_rows

    if path.stat().st_size == 0:  # killed before its header: no trials
        return pd.DataFrame(columns=list(WRITTEN))
    with open(path, encoding="utf-8", errors="replace") as fh:
        header = fh.readline().strip().split(",")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path}: columns {missing} are missing; expected the "
                         "experiment's data file columns")
    table = pd.DataFrame(read_rows(path, participant, session), columns=list(WRITTEN))
    for column in ("session", "part", "block", "trial"):
        table[column] = table[column].astype(int)
    table["rt"] = pd.to_numeric(table["rt"])
    level = table["morph_level"]
    table["morph_level"] = pd.to_numeric(level.where(level != ""))
    table["correct"] = table["correct"].map({"1": True, "0": False, "": None})
    return table


def image_features(stimset: StimulusSet, selection: Selection, shas: Sequence[str],
                   cache: str | Path) -> dict[str, np.ndarray]:
    """Binary features (F = 1 when the score reaches its threshold) of each image, by sha256.

    Scores are cached in ``cache`` by image sha256 and fragment id, so rerunning an analysis
    (or analysing more subjects) computes only what is new.
    """
    from toolkit.inference.fragments import FeatureCache, binary

    images = selection.meta.get("images", "shown")
    if images == "clean":
        measured_images(stimset, "clean")  # a set without clean renders: say so
    # Each shown image is measured on its own file, or on its clean render (cached by that).
    by_sha = {stimset.files[s.image]: (stimset.files[s.clean if images == "clean" else
                                                     s.image], measured_path(stimset, s, images))
              for s in stimset.stimuli}
    wanted = sorted(set(shas))
    unknown = [s for s in wanted if s not in by_sha]
    if unknown:
        raise InputError(f"image sha256 {unknown[0][:12]}... is not in the stimulus set "
                         f"{stimset.root}")
    Path(cache).mkdir(parents=True, exist_ok=True)
    files = {by_sha[s][0]: by_sha[s][1] for s in wanted}
    scores = FeatureCache(cache).scores(files, selection.fragments,
                                        window=selection.meta.get("window"))
    values = binary(scores, selection.thresholds)  # rows in the order of ``files``
    measured = dict(zip(files, values, strict=True))
    return {s: measured[by_sha[s][0]] for s in wanted}


PIXEL_SIZE = 32
"""Side, in pixels, of the downsampled luminance images the pixel-template model compares."""


def image_pixels(stimset: StimulusSet, shas: Sequence[str], size: int = PIXEL_SIZE
                 ) -> dict[str, np.ndarray]:
    """Each shown image's luminance, area-averaged down to ``size`` x ``size``, by sha256.

    What the participant saw (the camouflage included), for the pixel-template model of
    :mod:`toolkit.inference.models`.
    """
    from skimage.transform import resize

    from toolkit.inference.fragments import load_luminance

    path = {stimset.files[s.image]: stimset.root / s.image for s in stimset.stimuli}
    out = {}
    for sha in sorted(set(shas)):
        if sha not in path:
            raise InputError(f"image sha256 {sha[:12]}... is not in the stimulus set "
                             f"{stimset.root}")
        image = load_luminance(path[sha])
        out[sha] = resize(image, (size, size), order=1, anti_aliasing=True).reshape(-1)
    return out


def analyze_study(data: str | Path, stimset: StimulusSet, selection: Selection,
                  out: str | Path, priors: str = "exposure", alpha: float = 0.0,
                  extra: Mapping[str, Any] | None = None, cache: str | Path | None = None,
                  incomplete: bool = False) -> Path:
    """Analyse every subject in ``data`` and write the report into ``out``.

    ``extra`` figures (name -> PNG path, bytes or matplotlib figure), such as pictures of the
    stimuli, come first in the report. ``cache`` is the folder of the image features
    (default ``out/feature-cache``). Sessions that did not finish are left out unless
    ``incomplete``, and so is a participant left with no training or no test trial; each
    is named in one line on stderr and in the report's notes.

    Returns
    -------
    pathlib.Path
        The report's ``index.html``.
    """
    import matplotlib.pyplot as plt

    from toolkit.inference.behaviour import analyze, confusion, item_effects, rt_uncertainty
    from toolkit.inference.models import compare_models
    from toolkit.inference.report import (
        plot_agreement,
        plot_confusion,
        plot_continuum,
        plot_item_effects,
        plot_learning_curves,
        plot_model_comparison,
        plot_pooling,
        plot_psychometric,
        plot_recovery,
        plot_response_times,
        write_report,
    )

    trials, left_out = _analysable(read_data(data, stimset), incomplete)
    for line in left_out:
        say(f"{data}: {line}", sys.stderr)
    who = observers(data)
    shown = trials[trials["phase"].isin((TRAINING, TEST))].copy()
    out = Path(out)
    features = image_features(stimset, selection, shown["image_sha256"].tolist(),
                              Path(cache) if cache is not None else out / "feature-cache")
    shown = shown.rename(columns={"response": "choice", "stimulus": "stimulus_id"})
    shown["choice"] = shown["choice"].fillna("")
    result = analyze(shown, features, priors=priors, alpha=alpha, train_phase=TRAINING,
                     test_phase=TEST)
    pooled = result.subjects[result.subjects["level"] == "pooled"].iloc[0]
    if not np.isfinite(pooled.get("beta", np.nan)):
        raise InputError(f"no test trial in {data} has a response; expected choices to "
                         "compare with the model")
    items, homogeneity = item_effects(result.trials, {s.id: s.exemplar for s in stimset.stimuli})
    subjects = result.subjects.merge(who, on="participant", how="left")
    subjects.insert(1, "observer", subjects.pop("observer").fillna(""))
    simulated = subjects[subjects["observer"] == "simulated bayes"]
    confused = confusion(result.trials)
    timing = rt_uncertainty(result.trials)
    population, subjects = _pooled(result, subjects)
    ends = continuum_ends(stimset)
    morphs = None
    if ends is not None and result.trials["morph_level"].notna().any():
        from toolkit.inference.psychometric import continuum

        morphs = continuum(result.trials, result.subjects, ends, result.categories)
    models = compare_models(shown, features, image_pixels(stimset, shown["image_sha256"]),
                            priors=priors, alpha=alpha, train_phase=TRAINING,
                            test_phase=TEST)
    figures: dict[str, Any] = {
        **(extra or {}),
        "model against behaviour": plot_psychometric(result.trials, float(pooled["beta"]),
                                                     float(pooled["lapse"])),
        "agreement per subject": plot_agreement(result.subjects),
        "confusion matrices": plot_confusion(confused),
        # By the design's blocks when there are enough of them to make a curve.
        "learning curves": plot_learning_curves(
            result.learning, block_size=None if "block" in result.learning
            and result.learning["block"].nunique() >= 3 else 10),
        "item effects": plot_item_effects(items),
        "response time against uncertainty": plot_response_times(result.trials, timing),
        **({"model comparison": plot_model_comparison(models)}
           if models["best"].ne("").any() else {}),
        **({"partial pooling": plot_pooling(subjects[subjects["level"] == "subject"])}
           if population is not None else {}),
        **({"morph continuum": plot_continuum(*morphs, ends)}
           if morphs is not None and ends is not None else {}),
        "informative fragments": _fragment_png(out, stimset, selection),
    }
    if len(simulated):
        figures["recovery of the simulated observers"] = plot_recovery(simulated)
    likelihoods = pd.concat([lik.to_frame().assign(participant=p)
                             for p, lik in result.likelihoods.items()], ignore_index=True)
    tables = {"subjects": subjects, "test trials": result.trials,
              "items": items, "confusion": confused, "response times": timing,
              "models": models,
              **({"population": population} if population is not None else {}),
              **({"psychometric": morphs[0], "continuum": morphs[1]}
                 if morphs is not None else {}),
              "likelihoods": likelihoods,
              "learning": result.learning}
    notes = [f"Stimulus set '{stimset.name}' (manifest sha256 {stimset.sha256[:12]}), "
             f"{len(selection)} informative fragments, priors '{priors}', alpha {alpha}.",
             "p(F|C) is counted, for each subject, over exactly the training images that "
             "subject saw (with the category given as feedback); each test choice is predicted "
             "by Bayes' rule (naive Bayes over the fragments).",
             _homogeneity_note(items, homogeneity), _models_note(models),
             *_population_note(population),
             *_observer_notes(subjects, alpha),
             *(f"Left out: {line}." for line in left_out)]
    path = write_report(out, tables, figures, title="Category learning: model and behaviour",
                        notes=notes)
    for figure in figures.values():
        if hasattr(figure, "savefig"):
            plt.close(figure)
    return path


def finished_sessions(trials: pd.DataFrame, verb: str) -> tuple[pd.DataFrame, list[str]]:
    """The trials of the sessions that finished, and a line for each session left out,
    saying what ``--incomplete`` would do instead (``verb``: "analyses", "exports")."""
    lines = []
    sessions = trials.groupby(["participant", "session"], sort=True)["completed"]
    for (participant, session), done in sessions:
        if not done.all():
            lines.append(f"{participant} session {session} did not finish ({len(done)} "
                         f"trials on disk); left out (--incomplete {verb} what it has)")
    return trials[trials["completed"].astype(bool)], lines


def _analysable(trials: pd.DataFrame, incomplete: bool) -> tuple[pd.DataFrame, list[str]]:
    """The trials to analyse, and a line for each session or participant left out."""
    lines: list[str] = []
    if not incomplete:
        trials, lines = finished_sessions(trials, "analyses")
    for participant, mine in trials.groupby("participant", sort=True):
        phases = set(mine["phase"])
        if not {TRAINING, TEST} <= phases:
            lacking = "training" if TRAINING not in phases else "test"
            lines.append(f"{participant} has no {lacking} trial; left out")
            trials = trials[trials["participant"] != participant]
    if trials.empty:
        raise InputError("no session has both training and test trials to analyse"
                         + ("" if incomplete else " (--incomplete includes sessions that did "
                            "not finish)"))
    return trials, lines


def _observer_notes(subjects: pd.DataFrame, alpha: float) -> list[str]:
    """Which participants are simulated, and whether this analysis can recover them."""
    rows = subjects[subjects["level"] == "subject"]
    simulated = rows[rows["observer"].str.startswith("simulated")]
    if not len(simulated):
        return []
    names = ", ".join(simulated["participant"].astype(str))
    notes = [f"Simulated observers (embryo run --simulate), not people: {names}. Their own "
             "beta and lapse are in the subjects table (true_beta, true_lapse) beside the "
             "fitted ones."]
    priors = sorted(set(simulated["true_prior"].dropna().tolist()))
    if priors and priors != [alpha]:
        notes.append(f"The simulated observers smoothed p(F|C) with pseudo-count "
                     f"{', '.join(f'{p:g}' for p in priors)}, but this analysis uses alpha "
                     f"{alpha:g}: it does not share their model, so their beta and lapse are "
                     f"not what it recovers (analyse with --alpha {priors[0]:g}).")
    return notes


def continuum_ends(stimset: StimulusSet) -> tuple[str, str] | None:
    """The first and second categories of the set's morph continuum (None without one)."""
    by_id = {e.id: e for e in stimset.exemplars}
    for e in stimset.exemplars:
        if e.morph_level is not None:
            a, b = e.origin["morph"]
            return by_id[a].category, by_id[b].category
    return None


def _pooled(result: Any, subjects: pd.DataFrame) -> tuple[pd.DataFrame | None, pd.DataFrame]:
    """The population fit's table, and the subjects with their partially pooled estimates
    (``beta_pooled``, ...) beside their own; no fit for fewer than two subjects."""
    from toolkit.inference.population import fit_trials

    fitted = subjects[(subjects["level"] == "subject") & (subjects["n_choices"] > 0)]
    if len(fitted) < 2:
        return None, subjects
    fit = fit_trials(result.trials, result.categories)
    pooled = fit.subjects.rename(columns={c: c.replace("beta", "beta_pooled").replace(
        "lapse", "lapse_pooled") for c in fit.subjects.columns if c != "participant"})
    return fit.population, subjects.merge(pooled, on="participant", how="left")


def _population_note(population: pd.DataFrame | None) -> list[str]:
    """One sentence on the population the participants are partially pooled under."""
    if population is None:
        return []
    row = population.set_index("parameter")

    def told(name: str) -> str:
        r = row.loc[name]
        return f"{r['estimate']:.3g} [{r['lo']:.3g}, {r['hi']:.3g}]"

    return [f"Partial pooling (log beta and logit lapse normal across participants, fitted "
            f"by marginal likelihood): the population's median beta {told('beta')}, lapse "
            f"{told('lapse')}, sd of log beta {told('sigma_beta')}; each participant's "
            "pooled estimate (beta_pooled, lapse_pooled) is shrunk toward it by as much as "
            "their own trials leave open."]


def _models_note(models: pd.DataFrame) -> str:
    """One sentence on which observer model explains each subject's choices best."""
    from toolkit.inference.report import CLEAR_MARGIN

    if not models["best"].ne("").any():
        return ("Model comparison left out: every participant has fewer test responses than "
                "the 5 cross-validation folds.")
    clear = models[(models["best"] != "") & (models["margin"] >= CLEAR_MARGIN)]
    wins = clear["best"].value_counts()
    told = ", ".join(f"{name} for {n}" for name, n in wins.items()) or "none"
    return (f"Model comparison (5-fold cross-validated log-likelihood of the test choices; "
            f"fragments, prototype, exemplar and pixel-template observers): clearly best "
            f"(a lead of {CLEAR_MARGIN:g} or more) {told}, of {len(models)} participants. "
            "Models mimic each other on test items they predict alike; "
            "toolkit.inference.models.diagnostic_items chooses items that tell them apart.")


def _homogeneity_note(items: pd.DataFrame, test: Mapping[str, float]) -> str:
    """One sentence on whether the test exemplars differ in difficulty."""
    tested = f"{len(items)} test exemplars, each seen by {items['participants'].min()}" \
        f"-{items['participants'].max()} participants"
    if not np.isfinite(test["chi2"]):
        return f"Item effects: {tested}; too few (or no) errors to test whether they differ."
    return (f"Item effects: {tested}; accuracy ranges {items['human_accuracy'].min():.2f}-"
            f"{items['human_accuracy'].max():.2f} (chi-square test of equal accuracy: "
            f"chi2({test['df']:.0f}) = {test['chi2']:.1f}, p = {test['p']:.3g}).")


def _fragment_png(out: Path, stimset: StimulusSet, selection: Selection) -> bytes:
    import tempfile

    sources = _sources(stimset, selection)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out) as tmp:
        path = Path(tmp) / "fragments.png"
        _figure(selection, sources, path)
        return path.read_bytes()
