"""Partial pooling: a hierarchical fit of the link's beta and lapse across subjects.

With 40 test trials a subject's own maximum-likelihood beta and lapse are poorly pinned
down (beta's upper end is often open). A population model lends each subject strength
from the others: every subject's ``log beta`` is drawn from ``Normal(mu_beta, sigma_beta)``
and their lapse from a logit-normal on (0, :data:`~toolkit.inference.behaviour.LAPSE_MAX`),
``logit(lapse / LAPSE_MAX) ~ Normal(mu_lapse, sigma_lapse)``, the same softmax-with-lapse
link as :func:`~toolkit.inference.behaviour.fit_link` (any number of categories).

The fit is empirical Bayes by exact quadrature: each subject's likelihood is evaluated
once on a fixed grid over (log beta, logit lapse), the population parameters maximise the
marginal likelihood (the subjects' likelihoods integrated over that grid under the
population density; L-BFGS from :mod:`scipy.optimize`) with a boundary-avoiding penalty on
the two sds (Chung, Rabe-Hesketh, Dorie, Gelman & Liu 2013: a gamma(2, rate -> 0) prior,
which adds ``log sigma``), and each subject's shrunken
estimate is their posterior under the fitted population: the posterior median with an
equal-tailed credible interval on the grid. Intervals on the population parameters come
from the observed information (the inverse Hessian of the marginal log-likelihood), cut
to the range searched (sigma in 0.05-5, the means within the grid); an estimate on the
edge of that range, or without curvature, gets NaN for its interval.

No sampler is needed for two parameters per subject, so the fit is deterministic and takes
well under a second for a hundred subjects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numba import njit
from scipy import optimize, special, stats

from toolkit.errors import InputError
from toolkit.inference.behaviour import LAPSE_MAX, LEVEL, _Link

LOG_BETA = np.linspace(math.log(1e-2), math.log(1e3), 93)
"""The quadrature grid over log beta."""

LOGIT_LAPSE = np.linspace(-9.0, 5.0, 57)
"""The quadrature grid over logit(lapse / LAPSE_MAX): lapse from 6e-5 to 0.497."""

POPULATION = ("mu_beta", "sigma_beta", "mu_lapse", "sigma_lapse")
"""The population parameters (means and sds of log beta and logit(lapse / LAPSE_MAX))."""


def grid_loglik(evidence: Any, choices: Any) -> np.ndarray:
    """(len(LOG_BETA), len(LOGIT_LAPSE)) log-likelihood of one subject's choices on the grid.

    Parameters
    ----------
    evidence : (m, n_cat) float
        The evidence (log posteriors) of each trial's categories.
    choices : (m,) int
        The category index chosen on each trial.
    """
    link = _Link(evidence, choices)
    soft, _, _ = link.soft(np.exp(LOG_BETA))  # (n_beta, m)
    return _lapse_grid(soft, LAPSE_MAX * special.expit(LOGIT_LAPSE), link.n_cat, _Link.FLOOR)


@njit(cache=True)
def _lapse_grid(soft: np.ndarray, lapse: np.ndarray, n_cat: int, floor: float
                ) -> np.ndarray:  # pragma: no cover - compiled
    """sum over trials of log(lapse / n_cat + (1 - lapse) soft), for every (beta, lapse)."""
    out = np.zeros((soft.shape[0], lapse.shape[0]))
    for b in range(soft.shape[0]):
        for j in range(lapse.shape[0]):
            guess, keep = lapse[j] / n_cat, 1.0 - lapse[j]
            total = 0.0
            for t in range(soft.shape[1]):
                total += math.log(max(guess + keep * soft[b, t], floor))
            out[b, j] = total
    return out


@dataclass(frozen=True, eq=False)
class PopulationFit:
    """The hierarchical fit.

    Attributes
    ----------
    population : pandas.DataFrame
        One row per population parameter (:data:`POPULATION`): ``estimate``, ``lo``, ``hi``;
        then the population's median ``beta`` (exp mu_beta) and ``lapse``
        (LAPSE_MAX expit(mu_lapse)) with the intervals carried through.
    subjects : pandas.DataFrame
        Per participant: the shrunken ``beta`` and ``lapse`` (posterior medians under the
        fitted population) with their credible intervals (``beta_lo``, ``beta_hi``, ...).
    loglik : float
        The maximised penalised marginal log-likelihood.
    level : float
    """

    population: pd.DataFrame
    subjects: pd.DataFrame
    loglik: float
    level: float = LEVEL

    def value(self, name: str) -> float:
        """The estimate of one population parameter (or 'beta', 'lapse')."""
        return float(self.population.set_index("parameter").loc[name, "estimate"])


def _log_prior(theta: np.ndarray) -> np.ndarray:
    """(n_beta, n_lapse) log population density on the grid, normalised over the grid."""
    mu_b, log_sb, mu_l, log_sl = theta
    lb = stats.norm.logpdf(LOG_BETA, mu_b, math.exp(log_sb))
    ll = stats.norm.logpdf(LOGIT_LAPSE, mu_l, math.exp(log_sl))
    prior = lb[:, None] + ll[None, :]
    return prior - special.logsumexp(prior)


@dataclass(frozen=True)
class _Likelihoods:
    """Every subject's likelihood on the grid, each scaled by its own maximum: (n, grid)."""

    scaled: np.ndarray
    log_scale: np.ndarray

    @classmethod
    def of(cls, grids: np.ndarray) -> _Likelihoods:
        top = grids.max(axis=(1, 2))
        return cls(np.exp(grids - top[:, None, None]).reshape(len(grids), -1), top)


def _marginal(theta: np.ndarray, lik: _Likelihoods) -> tuple[float, np.ndarray]:
    """The penalised marginal log-likelihood and its gradient in (mu_b, log sigma_b, mu_l,
    log sigma_l).

    The penalty ``log sigma_b + log sigma_l`` (a gamma(2, rate -> 0) prior on each sd,
    Chung et al. 2013) keeps a population sd off zero, where maximum marginal likelihood
    often puts it with few subjects and then shrinks every subject onto one value.

    The gradient is each subject's posterior expectation of the population log density's
    score, less its expectation under the population itself (the grid normalisation).
    """
    pi = np.exp(_log_prior(theta)).reshape(-1)
    # Far from every subject the scaled likelihood underflows: keep the log finite there.
    z = np.maximum(lik.scaled @ pi, 1e-300)
    value = float((np.log(z) + lik.log_scale).sum())
    # Posterior weights summed over subjects, then split into the two margins.
    post = ((1.0 / z) @ lik.scaled * pi).reshape(len(LOG_BETA), len(LOGIT_LAPSE))
    prior = pi.reshape(post.shape) * len(z)
    grad = []
    for (mu, log_sd), x, w in (((theta[0], theta[1]), LOG_BETA,
                                post.sum(axis=1) - prior.sum(axis=1)),
                               ((theta[2], theta[3]), LOGIT_LAPSE,
                                post.sum(axis=0) - prior.sum(axis=0))):
        u = (x - mu) / math.exp(log_sd)
        # + 1: the boundary-avoiding gamma(2, 0) prior on the sd (below) adds log sd.
        grad += [float(w @ u) / math.exp(log_sd), float(w @ (u * u - 1)) + 1.0]
    return value + theta[1] + theta[3], np.array(grad)


def _quantiles(weights: np.ndarray, values: np.ndarray, qs: Sequence[float]) -> list[float]:
    """Quantiles of a distribution given by ``weights`` on the grid points ``values``."""
    cdf = np.cumsum(weights)
    cdf /= cdf[-1]
    return [float(np.interp(q, cdf, values)) for q in qs]


def fit_population(evidence: Sequence[Any], choices: Sequence[Any],
                   participants: Sequence[str], level: float = LEVEL) -> PopulationFit:
    """Fit the population model to several subjects' choices.

    Parameters
    ----------
    evidence : sequence of (m_s, n_cat) float
        Each subject's evidence (log posteriors) on their test trials with a response.
    choices : sequence of (m_s,) int
        Each subject's chosen category indices.
    participants : sequence of str
        Their names, in the same order.
    level : float
        Coverage of every interval.

    Returns
    -------
    PopulationFit
    """
    if not len(evidence) == len(choices) == len(participants):
        raise InputError(f"{len(evidence)} evidence arrays, {len(choices)} choice arrays and "
                         f"{len(participants)} names; expected one of each per subject")
    if len(participants) < 2:
        raise InputError(f"{len(participants)} subject(s); expected at least two to pool")
    if not 0 < level < 1:
        raise InputError(f"level = {level!r}; expected a probability in (0, 1)")
    grids = np.stack([grid_loglik(e, c) for e, c in zip(evidence, choices, strict=True)])
    start = np.array([math.log(2.0), 0.0, -2.0, 0.0])
    bounds = [(LOG_BETA[0], LOG_BETA[-1]), (math.log(0.05), math.log(5.0)),
              (LOGIT_LAPSE[0], LOGIT_LAPSE[-1]), (math.log(0.05), math.log(5.0))]
    lik = _Likelihoods.of(grids)

    def cost(t: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = _marginal(t, lik)
        return -value, -grad

    done = optimize.minimize(cost, start, jac=True, method="L-BFGS-B", bounds=bounds)
    theta = done.x
    z = float(stats.norm.ppf(0.5 + level / 2))
    se = _standard_errors(theta, lik, bounds)
    rows = []
    for name, value, error, (least, most) in zip(POPULATION, theta, se, bounds, strict=True):
        # Within the range the fit searches: beyond it the data were not asked.
        lo, hi = max(value - z * error, least), min(value + z * error, most)
        if name.startswith("sigma"):  # fitted on the log scale: back-transform the interval
            value, lo, hi = math.exp(value), math.exp(lo), math.exp(hi)
        rows.append({"parameter": name, "estimate": value, "lo": lo, "hi": hi})
    mb, ml = rows[0], rows[2]
    rows.append({"parameter": "beta", "estimate": math.exp(mb["estimate"]),
                 "lo": math.exp(mb["lo"]), "hi": math.exp(mb["hi"])})
    rows.append({"parameter": "lapse", **{k: LAPSE_MAX * float(special.expit(ml[k]))
                                          for k in ("estimate", "lo", "hi")}})
    prior = _log_prior(theta)
    tail = (1 - level) / 2
    subjects = []
    for who, grid in zip(participants, grids, strict=True):
        post = grid + prior
        post = np.exp(post - post.max())
        b = _quantiles(post.sum(axis=1), LOG_BETA, (0.5, tail, 1 - tail))
        la = _quantiles(post.sum(axis=0), LOGIT_LAPSE, (0.5, tail, 1 - tail))
        subjects.append({"participant": str(who),
                         "beta": math.exp(b[0]), "beta_lo": math.exp(b[1]),
                         "beta_hi": math.exp(b[2]),
                         **{k: LAPSE_MAX * float(special.expit(v))
                            for k, v in zip(("lapse", "lapse_lo", "lapse_hi"), la,
                                            strict=True)}})
    return PopulationFit(pd.DataFrame(rows), pd.DataFrame(subjects), -float(done.fun), level)


def _standard_errors(theta: np.ndarray, lik: _Likelihoods, bounds: Sequence[tuple[float, float]]
                     ) -> np.ndarray:
    """Standard errors from the Hessian of the marginal log-likelihood (central differences
    of its gradient); NaN where the estimate sits on a bound or the curvature is not
    negative there."""
    step = 1e-4
    k = len(theta)
    hess = np.empty((k, k))
    for i in range(k):
        e = np.eye(k)[i] * step
        hess[i] = (_marginal(theta + e, lik)[1] - _marginal(theta - e, lik)[1]) / (2 * step)
    hess = (hess + hess.T) / 2
    se = np.full(k, np.nan)
    free = np.array([lo + 1e-3 < t < hi - 1e-3 for t, (lo, hi) in zip(theta, bounds,
                                                                      strict=True)])
    if free.any():
        h = -hess[np.ix_(free, free)]
        if np.all(np.linalg.eigvalsh(h) > 0):
            se[free] = np.sqrt(np.diag(np.linalg.inv(h)))
    return se


def fit_trials(trials: pd.DataFrame, categories: Sequence[str], level: float = LEVEL
               ) -> PopulationFit:
    """:func:`fit_population` on the per-trial table of
    :func:`~toolkit.inference.behaviour.analyze` (its ``posterior_<category>`` columns
    and responded test trials), one subject per participant."""
    cats = list(categories)
    missing = [c for c in ("participant", "responded", "choice",
                           *(f"posterior_{c}" for c in cats)) if c not in trials.columns]
    if missing:
        raise InputError(f"trial table lacks column {missing[0]!r}; expected the per-trial "
                         "table of analyze")
    done = trials[trials["responded"].astype(bool)]
    code = {c: i for i, c in enumerate(cats)}
    evidence, choices, names = [], [], []
    for who, mine in done.groupby("participant", sort=False):
        with np.errstate(divide="ignore"):
            evidence.append(np.log(mine[[f"posterior_{c}" for c in cats]].to_numpy(float)))
        choices.append(mine["choice"].astype(str).map(code).to_numpy(dtype=np.int64))
        names.append(str(who))
    return fit_population(evidence, choices, names, level)
