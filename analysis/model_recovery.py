"""Model recovery: does the cross-validated comparison name the model that made the choices?

Simulated observers of each kind in `toolkit.inference.models.MODELS` (the fragment ideal
observer, prototype, exemplar (GCM) and pixel template) learn from their own exposures and
choose through the softmax-with-lapse link; `compare_models` then scores every model on each
observer's choices by cross-validated log-likelihood. The table of generating model against
the model picked is the model-recovery confusion matrix; its diagonal should dominate.

The world: images are pixel vectors, each category's exemplars scattered about its own mean
image; the binary fragment features are detectors read from the pixels (a projection of
the image over a threshold), so the pixel and fragment models see the same images, as they
do in a rendered set.

    .venv/bin/python analysis/model_recovery.py                  # 40 per model, ~1 min
    .venv/bin/python analysis/model_recovery.py --random-items --test 50 --out small/

By default each observer is tested on 400 diagnostic items (the ones on which the models,
given that observer's exposures, predict most differently). Measured at seed 1: 37, 37, 37
and 40 of 40 observers of each kind recovered (fragments, prototype, exemplar, template);
on 100 diagnostic items 30, 25, 28 and 38; on 400 items taken as they come 14, 10, 21 and
40: the three fragment-feature models mimic one another there, since they are all close
to linear in the same binary features.

Writes ``OUT/model-recovery.csv`` (one row per simulated participant) and
``OUT/model-recovery.png`` (the confusion matrix).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

PIXELS = 64


def world(seed: int, categories: int, fragments: int, subtypes: int, spread: float,
          separation: float = 0.6) -> dict[str, Any]:
    """Sub-type means, exemplar spread and fragment detectors of one stimulus world.

    Each category is a family of ``subtypes`` branches (as a lineage's descendants are), each
    branch's exemplars scattered about its own mean image.
    """
    from toolkit.inference.informativeness import mutual_information

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
    base = rng.normal(size=PIXELS)
    means = base + rng.normal(scale=separation, size=(categories, 1, PIXELS))
    branches = means + rng.normal(scale=0.8, size=(categories, subtypes, PIXELS))
    # Candidate detectors, of which the most informative are kept, as fragments are chosen.
    candidates = rng.normal(size=(20 * fragments, PIXELS)) / np.sqrt(PIXELS)
    w = {"branches": branches, "spread": spread, "detectors": candidates,
         "thresholds": np.zeros(len(candidates))}
    codes = np.repeat(np.arange(categories), 200)
    pixels, _ = images(w, codes, rng)
    scores = pixels @ candidates.T
    w["thresholds"] = np.median(scores, axis=0)
    present = scores > w["thresholds"]
    mi = [mutual_information(present[:, j], codes) for j in range(len(candidates))]
    keep = np.argsort(mi)[::-1][:fragments]
    w["detectors"], w["thresholds"] = candidates[keep], w["thresholds"][keep]
    return w


def images(w: dict[str, Any], codes: np.ndarray, rng: np.random.Generator
           ) -> tuple[np.ndarray, np.ndarray]:
    """Pixels and fragment features of new exemplars of the categories ``codes``."""
    branch = rng.integers(w["branches"].shape[1], size=len(codes))
    pixels = w["branches"][codes, branch] + w["spread"] * rng.normal(size=(len(codes),
                                                                           PIXELS))
    return pixels, pixels @ w["detectors"].T > w["thresholds"]


def diagnostic_test(w: dict[str, Any], train: tuple[np.ndarray, np.ndarray],
                    train_codes: np.ndarray, count: int, alpha: float,
                    rng: np.random.Generator
                    ) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """``count`` test images chosen from 20 times as many new exemplars as the items on
    which the models, given these exposures, disagree most."""
    from toolkit.inference.models import MODELS, diagnostic_items, model_evidence

    n_cat = len(w["branches"])
    codes = np.repeat(np.arange(n_cat), 20 * count // n_cat)
    pixels, features = images(w, codes, rng)
    evidence = {m: model_evidence(m, train[1], train_codes, features, n_cat,
                                  train_pixels=train[0], test_pixels=pixels, alpha=alpha)
                for m in MODELS}
    chosen = rng.permutation(diagnostic_items(evidence, count))
    return (pixels[chosen], features[chosen]), codes[chosen]


def simulate(model: str, participant: int, w: dict[str, Any], seed: int, train: int,
             test: int, alpha: float, steepness: tuple[float, float] = (1.5, 4.0),
             diagnostic: bool = False) -> tuple[pd.DataFrame, dict[str, np.ndarray],
                                                dict[str, np.ndarray], dict[str, Any]]:
    """One observer of kind ``model``: trials, features and pixels of each image, truth."""
    from toolkit.inference.behaviour import choice_probabilities
    from toolkit.inference.models import MODELS, model_evidence

    rng = np.random.default_rng(np.random.SeedSequence(
        seed, spawn_key=(1, MODELS.index(model), participant)))
    n_cat = len(w["branches"])
    codes = {phase: rng.permutation(np.repeat(np.arange(n_cat), n))
             for phase, n in (("train", train), ("test", test))}
    made = {phase: images(w, c, rng) for phase, c in codes.items()}
    if diagnostic:
        made["test"], codes["test"] = diagnostic_test(w, made["train"], codes["train"],
                                                     len(codes["test"]), alpha, rng)
    specificity = float(rng.choice([2.0, 4.0, 8.0, 16.0]))
    evidence = model_evidence(model, made["train"][1], codes["train"], made["test"][1], n_cat,
                              train_pixels=made["train"][0], test_pixels=made["test"][0],
                              alpha=alpha, specificity=specificity)
    # Steepness per unit of this model's own evidence spread, so every kind errs alike.
    finite = np.where(np.isfinite(evidence), evidence, np.nan)
    spread = float(np.nanstd(finite - np.nanmean(finite, axis=1, keepdims=True))) or 1.0
    beta = float(rng.uniform(*steepness)) / spread
    lapse = float(rng.uniform(0.0, 0.1))
    p = choice_probabilities(evidence, beta, lapse)
    chosen = (rng.random(len(p))[:, None] > np.cumsum(p, axis=1)).sum(axis=1)
    rows, features, pixels = [], {}, {}
    name = f"{model}-{participant:03d}"
    for phase, c in codes.items():
        for i, k in enumerate(c):
            image = f"{name}-{phase}-{i}"
            features[image], pixels[image] = made[phase][1][i], made[phase][0][i]
            choice = str(k) if phase == "train" else str(chosen[i])
            rows.append({"participant": name, "phase": phase, "category": str(k),
                         "choice": choice, "image_sha256": image})
    truth = {"participant": name, "model": model, "true_beta": beta, "true_lapse": lapse,
             "true_specificity": specificity if model == "exemplar" else np.nan}
    return pd.DataFrame(rows), features, pixels, truth


def main(argv: list[str] | None = None) -> int:
    from toolkit.inference.models import MODELS, compare_models
    from toolkit.inference.report import new_figure, save_figure
    from toolkit.io import write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=40, help="per model")
    parser.add_argument("--categories", type=int, default=2)
    parser.add_argument("--fragments", type=int, default=12)
    parser.add_argument("--train", type=int, default=40, help="training images per category")
    parser.add_argument("--test", type=int, default=200, help="test images per category")
    parser.add_argument("--subtypes", type=int, default=3, help="branches per category")
    parser.add_argument("--separation", type=float, default=0.6,
                        help="scatter of the category means, per pixel")
    parser.add_argument("--spread", type=float, default=1.0,
                        help="exemplar scatter about the category mean, per pixel")
    parser.add_argument("--alpha", type=float, default=1.0,
                        help="the fragment observers' pseudo-count, and the analysis's")
    parser.add_argument("--steepness", type=float, nargs=2, default=(1.5, 4.0),
                        metavar=("LO", "HI"), help="the observers' beta times the spread of "
                        "their evidence, drawn uniformly from LO-HI")
    parser.add_argument("--random-items", dest="diagnostic", action="store_false",
                        help="test on new exemplars as they come, not on the items that tell "
                        "the models apart (chosen from 20x as many by "
                        "toolkit.inference.models.diagnostic_items)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("analysis/results/model-recovery"))
    args = parser.parse_args(argv)

    w = world(args.seed, args.categories, args.fragments, args.subtypes, args.spread,
              args.separation)
    rows = []
    for model in MODELS:
        for p in range(args.participants):
            trials, features, pixels, truth = simulate(model, p, w, args.seed, args.train,
                                                       args.test, args.alpha,
                                                       tuple(args.steepness),
                                                       args.diagnostic)
            fit = compare_models(trials, features, pixels, priors="flat", alpha=args.alpha)
            rows.append({**truth, **fit.iloc[0].drop(["participant"]).to_dict()})
    table = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "model-recovery.csv", table.to_csv(index=False))
    matrix = pd.crosstab(pd.Categorical(table["model"], MODELS),
                         pd.Categorical(table["best"], MODELS), dropna=False)
    matrix.index.name, matrix.columns.name = "generating", "picked"
    share = matrix.to_numpy() / matrix.to_numpy().sum(axis=1, keepdims=True)
    print(f"{args.participants} simulated participants per model, {args.categories} "
          f"categories, {args.categories * args.train} training and "
          f"{args.categories * args.test} test trials each, {args.fragments} fragments, "
          f"{len(MODELS)} models, 5-fold cross-validated log-likelihood")
    print(matrix.to_string())
    for i, model in enumerate(MODELS):
        print(f"  {model}: picked for {share[i, i]:.3f} of its own observers")
    fig = new_figure((4.8, 4.2))
    ax = fig.subplots()
    ax.imshow(share, vmin=0, vmax=1, cmap="Greys")
    for (i, j), value in np.ndenumerate(share):
        ax.text(j, i, f"{value:.2f}", ha="center", va="center",
                color="white" if value > 0.5 else "black", fontsize=9)
    ax.set_xticks(range(len(MODELS)), MODELS, rotation=30)
    ax.set_yticks(range(len(MODELS)), MODELS)
    ax.set_xlabel("model picked (cross-validated log-likelihood)")
    ax.set_ylabel("model that made the choices")
    ax.set_title(f"model recovery, {args.participants} simulated observers each", fontsize=9)
    save_figure(fig, args.out / "model-recovery.png")
    print(f"  {args.out / 'model-recovery.csv'}, {args.out / 'model-recovery.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
