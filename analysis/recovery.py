"""Parameter recovery: does the analysis find the beta and lapse of the observers it analyses?

Simulated participants are the toolkit's own Bayesian observer (the one `embryo run --simulate
bayes` puts in the PsychoPy task: it learns p(F|C) from feedback with a pseudo-count and
chooses by softmax over its log posterior, with lapses), each with its own beta and lapse,
trained and tested on binary fragment features drawn from category-conditional Bernoulli
probabilities. Each participant is then analysed by `toolkit.inference.behaviour.analyze` with
the same pseudo-count, and the fitted beta and lapse are set against the observer's own:
the coverage of the 95 % profile-likelihood intervals, the median error, and how often an
interval is open (beta's upper end unbounded when the posteriors are nearly certain).

    .venv/bin/python analysis/recovery.py                      # 200 participants, ~1 min
    .venv/bin/python analysis/recovery.py --participants 40 --test 40 --out recovery/

Writes ``OUT/recovery.csv`` (one row per participant) and ``OUT/recovery.png``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

CATEGORIES = ("A", "B")


def simulate(participant: int, seed: int, fragments: int, train: int, test: int,
             prior: float, rt_entropy: float = 0.0, beta: float | None = None,
             lapse: float | None = None
             ) -> tuple[pd.DataFrame, dict[str, np.ndarray], dict[str, float]]:
    """One participant's trials (with response times, ``rt_entropy`` log seconds slower per
    bit of the observer's posterior entropy), the features of every image, and the
    observer's own beta and lapse (drawn uniformly from 0.5-4 and 0-0.2 unless given)."""
    from toolkit.experiment.config import Simulate
    from toolkit.experiment.responders import BayesianObserver

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(participant,)))
    drawn = float(rng.uniform(0.5, 4.0)), float(rng.uniform(0.0, 0.2))
    beta = drawn[0] if beta is None else beta
    lapse = drawn[1] if lapse is None else lapse
    # Moderately informative features: p(F = 1 | C) drawn per category and fragment.
    theta = rng.uniform(0.15, 0.85, size=(len(CATEGORIES), fragments))
    rows, features = [], {}
    for phase, per_category in (("training", train), ("test", test)):
        shown = [(c, i) for c in range(len(CATEGORIES)) for i in range(per_category)]
        for number, k in enumerate(rng.permutation(len(shown)), start=1):
            c, i = shown[int(k)]
            image = f"{phase}-{CATEGORIES[c]}-{i}"
            features[image] = rng.random(fragments) < theta[c]
            rows.append({"participant": f"S{participant:03d}", "phase": phase, "block": 1 +
                         (phase == "test"), "trial": number, "stimulus_id": image,
                         "image_sha256": image, "category": CATEGORIES[c]})
    observer = BayesianObserver(CATEGORIES, features, int(rng.integers(2**31)),
                                Simulate(beta=beta, lapse=lapse, prior=prior,
                                         rt_entropy=rt_entropy))
    for row in rows:
        trial = {**row, "stimulus": row["stimulus_id"]}  # as the session's schedule names it
        row["choice"], row["rt"] = observer.decide(trial)
        observer.learn(trial)
    return pd.DataFrame(rows), features, {"true_beta": beta, "true_lapse": lapse}


def main(argv: list[str] | None = None) -> int:
    from toolkit.inference.behaviour import analyze
    from toolkit.inference.report import new_figure, save_figure
    from toolkit.io import write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--fragments", type=int, default=8)
    parser.add_argument("--train", type=int, default=40, help="training images per category")
    parser.add_argument("--test", type=int, default=100, help="test images per category")
    parser.add_argument("--prior", type=float, default=1.0,
                        help="the observers' pseudo-count, and the analysis's alpha")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("analysis/results/recovery"))
    args = parser.parse_args(argv)

    rows = []
    for p in range(args.participants):
        trials, features, truth = simulate(p, args.seed, args.fragments, args.train, args.test,
                                           args.prior)
        fit = analyze(trials, features, priors="flat", alpha=args.prior,
                      train_phase="training", test_phase="test", learning=False)
        row = fit.subjects.iloc[0]
        rows.append({"participant": row["participant"], **truth,
                     **{k: float(row[k]) for k in ("beta", "beta_lo", "beta_hi", "lapse",
                                                   "lapse_lo", "lapse_hi")}})
    table = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "recovery.csv", table.to_csv(index=False))
    fig = new_figure((8.4, 3.8))
    print(f"{args.participants} simulated participants, {2 * args.train} training and "
          f"{2 * args.test} test trials each, {args.fragments} fragments, pseudo-count "
          f"{args.prior:g} in the observers and the analysis")
    for ax, name in zip(fig.subplots(1, 2), ("beta", "lapse"), strict=True):
        true, fitted = table[f"true_{name}"], table[name]
        inside = (table[f"{name}_lo"] <= true) & (true <= table[f"{name}_hi"])
        open_end = ~np.isfinite(table[f"{name}_hi"])
        error = (fitted - true).abs()
        print(f"  {name}: 95% interval coverage {inside.mean():.3f}; median |error| "
              f"{error.median():.3f} (true {true.min():.2f}-{true.max():.2f}); open upper end "
              f"in {open_end.mean():.3f}")
        ax.scatter(true, fitted, s=8, c=np.where(inside, "black", "tab:red"))
        top = float(max(true.max(), fitted.max())) * 1.05
        bottom = 0.0
        if name == "beta":  # fits at the upper bound of beta lie decades above the rest
            bottom = float(min(true.min(), fitted[fitted > 0].min())) / 1.5
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.plot([bottom, top], [bottom, top], ":", color="gray", lw=0.8)
        ax.set_xlim(bottom, top)
        ax.set_ylim(bottom, top)
        ax.set_xlabel(f"the observer's own {name}")
        ax.set_ylabel(f"fitted {name}")
        ax.set_title(f"{name}: coverage {inside.mean():.2f} (red: outside)", fontsize=9)
    save_figure(fig, args.out / "recovery.png")
    print(f"  {args.out / 'recovery.csv'}, {args.out / 'recovery.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
