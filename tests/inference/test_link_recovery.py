"""Parameter recovery for the softmax-with-lapse link (psignifit style), and its edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.inference.bayes import likelihoods, posteriors
from toolkit.inference.behaviour import BETA_MAX, choice_probabilities, fit_link


def simulated_posteriors(rng: np.random.Generator, trials: int) -> tuple[np.ndarray, np.ndarray]:
    """Log posteriors of a subject's test trials, as the toolkit computes them: 10 fragments
    of assorted informativeness, p(F|C) from 100 exposures per category."""
    p_k = rng.uniform(0.1, 0.9, 10)
    p_l = np.clip(p_k + rng.normal(0, 0.3, 10), 0.05, 0.95)
    train = np.repeat(["K", "L"], 100)
    feats = rng.random((200, 10)) < np.where((train == "K")[:, None], p_k, p_l)
    lik = likelihoods(feats, train)
    truth = np.where(rng.random(trials) < 0.5, "K", "L")
    test = rng.random((trials, 10)) < np.where((truth == "K")[:, None], p_k, p_l)
    return posteriors(lik, "flat", test).log_normalised, truth


def test_true_parameters_lie_in_the_95_percent_intervals():
    rng = np.random.default_rng(20240601)
    sims, trials = 200, 400
    inside_beta = inside_lapse = 0
    ratios = []
    for _ in range(sims):
        beta, lapse = rng.uniform(0.6, 2.0), rng.uniform(0.02, 0.15)
        evidence, _ = simulated_posteriors(rng, trials)
        p = choice_probabilities(evidence, beta, lapse)
        choices = (rng.random(trials) >= p[:, 0]).astype(np.int64)  # 0: K, 1: L
        fit = fit_link(evidence, choices)
        inside_beta += fit.beta_ci[0] <= beta <= fit.beta_ci[1]
        inside_lapse += fit.lapse_ci[0] <= lapse <= fit.lapse_ci[1]
        assert fit.beta_ci[0] <= fit.beta <= fit.beta_ci[1]
        assert fit.lapse_ci[0] <= fit.lapse <= fit.lapse_ci[1]
        ratios.append(fit.beta / beta)
    assert inside_beta / sims >= 0.90, inside_beta
    assert inside_lapse / sims >= 0.90, inside_lapse
    assert 0.9 < float(np.median(ratios)) < 1.1


def test_fit_maximises_the_likelihood():
    rng = np.random.default_rng(5)
    evidence, _ = simulated_posteriors(rng, 300)
    p = choice_probabilities(evidence, 1.3, 0.08)
    choices = (rng.random(300) >= p[:, 0]).astype(np.int64)
    fit = fit_link(evidence, choices, intervals=False)
    assert np.isnan(fit.beta_ci).all()

    def loglik(beta: float, lapse: float) -> float:
        q = choice_probabilities(evidence, beta, lapse)
        return float(np.log(q[np.arange(300), choices]).sum())

    assert fit.loglik == pytest.approx(loglik(fit.beta, fit.lapse), abs=1e-9)
    betas, lapses = np.linspace(0.5, 3, 60), np.linspace(0, 0.5, 51)
    best = max(loglik(b, lam) for b in betas for lam in lapses)
    assert fit.loglik >= best - 1e-9
    assert fit.aic == pytest.approx(4 - 2 * fit.loglik)
    assert fit.bic == pytest.approx(2 * np.log(300) - 2 * fit.loglik)


def test_an_observer_always_choosing_the_map_has_no_upper_beta_bound():
    rng = np.random.default_rng(2)
    evidence, _ = simulated_posteriors(rng, 200)
    choices = np.argmax(evidence, axis=1)
    fit = fit_link(evidence, choices)
    assert fit.beta == BETA_MAX or fit.beta > 50
    assert fit.beta_ci[1] == np.inf
    assert fit.lapse == 0.0 and fit.lapse_ci[0] == 0.0


def test_impossible_categories_are_only_chosen_by_lapses():
    with np.errstate(divide="ignore"):
        evidence = np.log(np.array([[1.0, 0.0], [0.7, 0.3], [0.0, 1.0], [0.4, 0.6]] * 50))
    p = choice_probabilities(evidence, 2.0, 0.1)
    assert p[0].tolist() == pytest.approx([0.95, 0.05])
    np.testing.assert_allclose(p.sum(axis=1), 1)
    # Choosing an impossible category once forces a lapse > 0.
    choices = np.argmax(evidence, axis=1)
    choices[0] = 1
    fit = fit_link(evidence, choices)
    assert fit.lapse > 0 and np.isfinite(fit.loglik)


def test_two_category_link_is_a_logistic_of_the_log_odds():
    post = np.array([[0.9, 0.1], [0.5, 0.5], [0.2, 0.8]])
    p = choice_probabilities(np.log(post), 1.7, 0.12)
    odds = np.log(post[:, 0] / post[:, 1])
    np.testing.assert_allclose(p[:, 0], 0.06 + 0.88 / (1 + np.exp(-1.7 * odds)), rtol=1e-12)
    # Three categories: a softmax of beta * log posterior.
    post3 = np.array([[0.5, 0.3, 0.2]])
    p3 = choice_probabilities(np.log(post3), 2.0, 0.0)
    np.testing.assert_allclose(p3, post3**2 / (post3**2).sum(), rtol=1e-12)
