"""The hierarchical (partially pooled) fit of beta and lapse (toolkit.inference.population)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import special

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "analysis"))

from recovery import simulate

from toolkit.errors import InputError
from toolkit.inference.behaviour import LAPSE_MAX, _Link, analyze, fit_link
from toolkit.inference.population import (
    LOG_BETA,
    LOGIT_LAPSE,
    fit_population,
    fit_trials,
    grid_loglik,
)


def test_the_grid_holds_the_links_own_log_likelihood():
    rng = np.random.default_rng(2)
    evidence = np.log(rng.dirichlet([1, 1, 1], 30))
    evidence[3, 1] = -np.inf  # an impossible category
    choices = rng.integers(0, 3, 30)
    grid = grid_loglik(evidence, choices)
    link = _Link(evidence, choices)
    for i, j in ((0, 0), (40, 20), (92, 56)):
        soft = link.soft(np.array([math.exp(LOG_BETA[i])]))[0]
        lapse = LAPSE_MAX * special.expit(LOGIT_LAPSE[j])
        assert grid[i, j] == pytest.approx(link.loglik(soft, np.array([lapse]))[0], rel=1e-12)


def _population(seed: int, n: int, test: int
                ) -> tuple[pd.DataFrame, dict[str, np.ndarray], np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    betas = np.exp(rng.normal(math.log(2.0), 0.5, n))
    lapses = 0.5 * special.expit(rng.normal(special.logit(0.1), 0.5, n))
    frames, features = [], {}
    for p in range(n):
        trials, feats, _ = simulate(p, seed, 8, 40, test, 1.0, beta=float(betas[p]),
                                    lapse=float(lapses[p]))
        trials["image_sha256"] = f"P{p}-" + trials["image_sha256"]
        frames.append(trials)
        features.update({f"P{p}-{k}": v for k, v in feats.items()})
    return pd.concat(frames, ignore_index=True), features, betas, lapses


def test_partial_pooling_recovers_the_population_and_beats_fitting_each_alone():
    trials, features, betas, lapses = _population(11, 40, 20)  # 40 test trials each
    fit = analyze(trials, features, priors="flat", alpha=1.0, train_phase="training",
                  test_phase="test", learning=False)
    pooled = fit_trials(fit.trials, fit.categories)
    population = pooled.population.set_index("parameter")
    assert population.loc["mu_beta", "lo"] <= math.log(2.0) <= population.loc["mu_beta", "hi"]
    assert abs(pooled.value("lapse") - 0.05) < 0.04
    alone = fit.subjects[fit.subjects["level"] == "subject"]
    error_alone = np.sqrt(np.mean(np.log(alone["beta"].to_numpy() / betas) ** 2))
    error_pooled = np.sqrt(np.mean(np.log(pooled.subjects["beta"].to_numpy() / betas) ** 2))
    assert error_pooled < 0.5 * error_alone
    lapse_alone = np.sqrt(np.mean((alone["lapse"].to_numpy() - lapses) ** 2))
    lapse_pooled = np.sqrt(np.mean((pooled.subjects["lapse"].to_numpy() - lapses) ** 2))
    assert lapse_pooled < lapse_alone
    inside = (pooled.subjects["beta_lo"] <= betas) & (betas <= pooled.subjects["beta_hi"])
    assert inside.mean() >= 0.85
    assert pooled.subjects["participant"].tolist() == alone["participant"].tolist()


def test_a_subject_who_tells_nothing_gets_the_population():
    rng = np.random.default_rng(4)
    informative = [np.log(rng.dirichlet([1, 1], 60)) for _ in range(20)]
    choices = [np.argmax(e + rng.gumbel(size=e.shape) / 2.0, axis=1) for e in informative]
    # Evidence equal for both categories: the choices say nothing about beta.
    flat = np.zeros((10, 2))
    fit = fit_population([*informative, flat], [*choices, rng.integers(0, 2, 10)],
                         [f"s{i}" for i in range(21)])
    last = fit.subjects.iloc[-1]
    assert last["beta_lo"] < fit.value("beta") < last["beta_hi"]
    single = fit_link(flat, rng.integers(0, 2, 10), intervals=True)
    assert single.beta_ci[1] == math.inf  # alone, nothing bounds it


def test_bad_input_is_named():
    e = np.zeros((4, 2))
    with pytest.raises(InputError, match="expected at least two to pool"):
        fit_population([e], [np.zeros(4, dtype=int)], ["a"])
    with pytest.raises(InputError, match="2 evidence arrays, 1 choice arrays and 2 names"):
        fit_population([e, e], [np.zeros(4, dtype=int)], ["a", "b"])
    with pytest.raises(InputError, match="lacks column 'posterior_B'"):
        fit_trials(pd.DataFrame({"participant": [], "responded": [], "choice": [],
                                 "posterior_A": []}), ["A", "B"])
