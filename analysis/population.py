"""Partial pooling: does the hierarchical fit recover a population, and beat per-subject fits?

Each simulated population draws its participants' beta and lapse from the model's own
population distribution (log beta normal, logit(lapse / 0.5) normal); each participant is the
toolkit's simulated Bayesian observer (as in `recovery.py`) with few test trials. Every
participant is fitted alone (`analyze`, maximum likelihood) and all together
(`toolkit.inference.population.fit_trials`); the script prints the population parameters'
recovery (mean estimate, coverage of the 95 % intervals) and the per-subject error of both
fits against each observer's own values.

    .venv/bin/python analysis/population.py                         # 20 populations, ~1 min
    .venv/bin/python analysis/population.py --test 50 --populations 5

Writes ``OUT/population.csv`` (one row per simulated participant) and ``OUT/population.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import special

sys.path.insert(0, str(Path(__file__).resolve().parent))

from recovery import simulate


def main(argv: list[str] | None = None) -> int:
    from toolkit.inference.behaviour import analyze
    from toolkit.inference.population import POPULATION, fit_trials
    from toolkit.inference.report import new_figure, save_figure
    from toolkit.io import write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--populations", type=int, default=20)
    parser.add_argument("--participants", type=int, default=40, help="per population")
    parser.add_argument("--train", type=int, default=40, help="training images per category")
    parser.add_argument("--test", type=int, default=20, help="test images per category")
    parser.add_argument("--fragments", type=int, default=8)
    parser.add_argument("--prior", type=float, default=1.0)
    parser.add_argument("--mu-beta", type=float, default=math.log(2.0))
    parser.add_argument("--sigma-beta", type=float, default=0.5)
    parser.add_argument("--mu-lapse", type=float, default=float(special.logit(0.1)),
                        help="mean of logit(lapse / 0.5); the default is lapse 0.05")
    parser.add_argument("--sigma-lapse", type=float, default=0.7)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("analysis/results/population"))
    args = parser.parse_args(argv)
    truth = dict(zip(POPULATION, (args.mu_beta, args.sigma_beta, args.mu_lapse,
                                  args.sigma_lapse), strict=True))

    rows, estimates, seconds = [], [], []
    for r in range(args.populations):
        rng = np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(r,)))
        betas = np.exp(rng.normal(args.mu_beta, args.sigma_beta, args.participants))
        lapses = 0.5 * special.expit(rng.normal(args.mu_lapse, args.sigma_lapse,
                                                args.participants))
        frames, features = [], {}
        for p in range(args.participants):
            trials, feats, _ = simulate(p, 1000 * args.seed + r, args.fragments, args.train,
                                        args.test, args.prior, beta=float(betas[p]),
                                        lapse=float(lapses[p]))
            # Each observer's images are their own draws: name them apart.
            trials["image_sha256"] = f"P{p}-" + trials["image_sha256"]
            frames.append(trials)
            features.update({f"P{p}-{k}": v for k, v in feats.items()})
        fit = analyze(pd.concat(frames, ignore_index=True), features, priors="flat",
                      alpha=args.prior, train_phase="training", test_phase="test",
                      learning=False)
        start = time.perf_counter()
        pooled = fit_trials(fit.trials, fit.categories)
        seconds.append(time.perf_counter() - start)
        alone = fit.subjects[fit.subjects["level"] == "subject"].reset_index(drop=True)
        shrunk = pooled.subjects
        for p in range(args.participants):
            rows.append({"population": r, "participant": alone.loc[p, "participant"],
                         "true_beta": betas[p], "true_lapse": lapses[p],
                         "beta_alone": alone.loc[p, "beta"],
                         "lapse_alone": alone.loc[p, "lapse"],
                         "beta_pooled": shrunk.loc[p, "beta"],
                         "beta_pooled_lo": shrunk.loc[p, "beta_lo"],
                         "beta_pooled_hi": shrunk.loc[p, "beta_hi"],
                         "lapse_pooled": shrunk.loc[p, "lapse"]})
        for _, row in pooled.population.iterrows():
            if row["parameter"] in truth:
                estimates.append({"population": r, **row.to_dict()})
    table, est = pd.DataFrame(rows), pd.DataFrame(estimates)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text(args.out / "population.csv", table.to_csv(index=False))
    print(f"{args.populations} populations x {args.participants} simulated participants, "
          f"{2 * args.train} training and {2 * args.test} test trials each")
    for name, true in truth.items():
        mine = est[est["parameter"] == name]
        inside = ((mine["lo"] <= true) & (true <= mine["hi"])).mean()
        print(f"  {name}: true {true:.3f}, mean estimate {mine['estimate'].mean():.3f} "
              f"(sd {mine['estimate'].std():.3f}); 95% interval coverage {inside:.2f}")
    for name, log in (("beta", True), ("lapse", False)):
        def error(fitted: pd.Series, name: str = name, log: bool = log) -> float:
            true = table[f"true_{name}"]
            gap = np.log(fitted / true) if log else fitted - true
            return float(np.sqrt(np.mean(gap**2)))
        unit = "log " if log else ""
        print(f"  {name}: RMS error in {unit}{name}, each alone {error(table[f'{name}_alone']):.3f}"
              f", partially pooled {error(table[f'{name}_pooled']):.3f}")
    inside = ((table["beta_pooled_lo"] <= table["true_beta"])
              & (table["true_beta"] <= table["beta_pooled_hi"])).mean()
    print(f"  per-subject 95% credible intervals of beta cover the observer's own in {inside:.2f}")
    print(f"  hierarchical fit: median {np.median(seconds):.2f} s for {args.participants} "
          "participants")
    fig = new_figure((8.4, 3.8))
    for ax, name in zip(fig.subplots(1, 2), ("beta", "lapse"), strict=True):
        true = table[f"true_{name}"]
        ax.scatter(true, table[f"{name}_alone"], s=6, color="tab:gray", label="each alone")
        ax.scatter(true, table[f"{name}_pooled"], s=6, color="black",
                   label="partially pooled")
        top = float(true.max()) * 1.5
        ax.plot([0, top], [0, top], ":", color="gray", lw=0.8)
        if name == "beta":
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_ylim(float(true.min()) / 3, top * 3)
        else:
            ax.set_ylim(-0.01, 0.5)
        ax.set_xlabel(f"the observer's own {name}")
        ax.set_ylabel(f"fitted {name}")
        ax.legend(fontsize=7)
    save_figure(fig, args.out / "population.png")
    print(f"  {args.out / 'population.csv'}, {args.out / 'population.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
