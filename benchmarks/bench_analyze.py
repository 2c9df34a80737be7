"""The whole per-subject analysis at study scale: 100 subjects x 800 trials, 10 fragments.

Builds a synthetic study with the experiment's trial-table columns: 2,000 images (1,000 per
category, K and L) with precomputed binary features of 10 fragments, each present with a
category-dependent probability; each subject has 400 training trials (feedback) and 400 test
trials on images drawn at random, and answers like a noisy Bayesian observer (softmax with
lapse on their own posteriors, beta 1.5, lapse 0.05), with 1% missed responses. It then times
:func:`toolkit.inference.behaviour.analyze`: per subject, p(F|C) from the exposures, posteriors,
MAP choices, agreement with its Clopper-Pearson interval, kappa, the softmax-with-lapse fit
with profile-likelihood intervals, the prototype and chance baselines with AIC/BIC, the
trial-by-trial ideal learner, and the pooled row. There is no peer library doing this; the
goal is absolute: at most 5 s. Beside it, the hierarchical fit over all subjects
(:func:`toolkit.inference.population.fit_trials`) and the cross-validated model comparison
on 40 of the subjects (:func:`toolkit.inference.models.compare_models`) are timed.

Run: ``.venv/bin/python benchmarks/bench_analyze.py [--subjects N] [--trials T] [--repeats R]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pandas as pd

from toolkit.inference.bayes import likelihoods, posteriors
from toolkit.inference.behaviour import analyze, choice_probabilities
from toolkit.inference.models import compare_models
from toolkit.inference.population import fit_trials


def study(subjects: int, trials: int, fragments: int = 10, images: int = 2000, seed: int = 0
          ) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """A synthetic trial table and ``{image_sha256: features}``."""
    rng = np.random.default_rng(seed)
    cats = np.array(["K", "L"])
    category = cats[np.arange(images) % 2]
    p_k = rng.uniform(0.2, 0.8, fragments)
    p_l = np.clip(p_k + rng.normal(0, 0.25, fragments), 0.05, 0.95)
    p = np.where((category == "K")[:, None], p_k, p_l)
    feats = rng.random((images, fragments)) < p
    shas = [f"{i:064x}" for i in range(images)]
    frames = []
    half = trials // 2
    for s in range(subjects):
        shown = rng.integers(0, images, trials)
        phase = np.array(["train"] * half + ["test"] * (trials - half))
        truth = category[shown]
        lik = likelihoods(feats[shown[:half]], truth[:half], category_order=("K", "L"))
        post = posteriors(lik, "exposure", feats[shown])
        probs = choice_probabilities(post.log_normalised, 1.5, 0.05)
        choice = np.where(rng.random(trials) < probs[:, 0], "K", "L").astype(object)
        choice[rng.random(trials) < 0.01] = ""
        frames.append(pd.DataFrame({
            "participant": f"s{s:03d}", "session": 1, "block": np.arange(trials) // 100,
            "phase": phase, "trial": np.arange(trials), "stimulus_id": [f"e{i}" for i in shown],
            "category": truth, "image": [f"images/e{i}.png" for i in shown],
            "image_sha256": [shas[i] for i in shown], "key": "f", "choice": choice,
            "correct": (choice == truth).astype(int), "rt": 0.8, "onset": 0.0, "frames": 30,
            "dropped_frames": 0}))
    return pd.concat(frames, ignore_index=True), dict(zip(shas, feats, strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=100)
    parser.add_argument("--trials", type=int, default=800)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    table, features = study(args.subjects, args.trials)
    print(f"{args.subjects} subjects x {args.trials} trials ({len(table)} rows), "
          f"{len(next(iter(features.values())))} fragments, {len(features)} images")
    times = []
    result = None
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = analyze(table, features, rng=0)
        times.append(time.perf_counter() - start)
    assert result is not None
    pooled = result.subjects.iloc[-1]
    print(f"analyze (with profile intervals and learning curves): median "
          f"{statistics.median(times):.2f} s over {args.repeats} runs "
          f"(min {min(times):.2f} s; goal <= 5 s)")
    print(f"pooled: agreement {pooled['agreement']:.3f} "
          f"[{pooled['agreement_lo']:.3f}, {pooled['agreement_hi']:.3f}], kappa "
          f"{pooled['kappa']:.3f}, beta {pooled['beta']:.2f} [{pooled['beta_lo']:.2f}, "
          f"{pooled['beta_hi']:.2f}] (true 1.5), lapse {pooled['lapse']:.3f} "
          f"[{pooled['lapse_lo']:.3f}, {pooled['lapse_hi']:.3f}] (true 0.05), "
          f"best by AIC: {pooled['best_aic']}")
    start = time.perf_counter()
    analyze(table, features, rng=0, intervals=False, learning=False)
    print(f"analyze without intervals or learning curves: {time.perf_counter() - start:.2f} s")
    fit_trials(result.trials, result.categories)  # numba's first call loads its kernel
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        pooled_fit = fit_trials(result.trials, result.categories)
        times.append(time.perf_counter() - start)
    print(f"hierarchical fit (partial pooling of beta and lapse over {args.subjects} "
          f"subjects): median {statistics.median(times):.2f} s; population beta "
          f"{pooled_fit.value('beta'):.2f} (true 1.5), lapse {pooled_fit.value('lapse'):.3f} "
          "(true 0.05)")
    first = table["participant"].isin(table["participant"].unique()[:40])
    start = time.perf_counter()
    models = compare_models(table[first], features, folds=5)
    print(f"model comparison (4 models, 5-fold cross-validation, 40 subjects x 400 test "
          f"trials, no pixels): {time.perf_counter() - start:.2f} s; best: "
          f"{models['best'].value_counts().to_dict()}")


if __name__ == "__main__":
    main()
