"""Comparing the ideal observer with what each subject chose.

Per subject (and pooled over subjects) on the test trials with a response:

- human and model accuracy, and **choice agreement** (how often the human chose the model's
  MAP category) with an exact **Clopper-Pearson** binomial interval (:func:`proportion_ci`);
- **error consistency**, Cohen's kappa between the human's and the model's trial-by-trial
  correctness (Geirhos et al. 2020, :func:`cohen_kappa`);
- the **softmax-with-lapse link** from model evidence to the human's choice,

  ``p(choose c) = lapse / n_cat + (1 - lapse) * softmax(beta * evidence)_c``,

  with the evidence the log posterior of each category (for two categories the softmax part
  is the logistic of ``beta`` times the log posterior odds). ``beta >= 0`` is how closely the
  human follows the posterior (0: not at all, large: always the MAP); ``lapse`` in [0, 0.5] is
  the rate of choices made at random. Both are fitted by maximum likelihood
  (:func:`fit_link`) with **profile-likelihood** intervals (the parameter values whose
  profile log-likelihood is within ``chi2(level, 1) / 2`` of the maximum), which behave near
  the ``lapse = 0`` boundary where observed-information intervals do not;
- comparison by AIC and BIC with two baselines: **chance** (0 parameters) and a
  **prototype** observer, whose evidence for a category is minus the Euclidean distance of the
  test image's feature vector to that category's mean training feature vector, through the
  same fitted link (2 parameters).

Categories whose posterior is 0 get evidence -inf: the softmax part never chooses them (the
limit ``beta -> 0+`` included), only lapses do. (The softmax ignores a constant added to a
trial's evidence, so normalised and unnormalised log posteriors give the same link.)

The model's choice on a trial is its MAP category, ties broken at random from the seeded
``rng`` (:func:`~toolkit.inference.bayes.map_choice`); trials without a response are kept in
the trial table but left out of every metric and fit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import special, stats

from toolkit.errors import InputError
from toolkit.inference.bayes import (
    Likelihoods,
    PriorSpec,
    _break_ties,
    _learning,
    likelihoods,
    posteriors,
)

LEVEL = 0.95
BETA_MAX = 1000.0
"""Upper end of the beta search; an upper interval bound beyond it is reported as inf."""

LAPSE_MAX = 0.5

REQUIRED = ("participant", "phase", "category", "choice", "image_sha256")
"""Columns :func:`analyze` needs from the experiment's trial table."""


# --------------------------------------------------------------------------- simple metrics


def proportion_ci(successes: int, trials: int, level: float = LEVEL) -> tuple[float, float]:
    """Exact (Clopper-Pearson) binomial interval for ``successes`` out of ``trials``.

    Returns (nan, nan) for no trials.
    """
    x, n = int(successes), int(trials)
    if n < 0 or not 0 <= x <= n:
        raise InputError(f"{x} successes out of {n} trials; expected 0 <= successes <= trials")
    if not 0 < level < 1:
        raise InputError(f"level = {level!r}; expected a probability in (0, 1)")
    if n == 0:
        return (math.nan, math.nan)
    tail = (1 - level) / 2
    lo = 0.0 if x == 0 else float(stats.beta.ppf(tail, x, n - x + 1))
    hi = 1.0 if x == n else float(stats.beta.ppf(1 - tail, x + 1, n - x))
    return (lo, hi)


def cohen_kappa(correct_a: Any, correct_b: Any) -> float:
    """Error consistency: Cohen's kappa between two observers' per-trial correctness.

    ``kappa = (c_obs - c_exp) / (1 - c_exp)``, with ``c_obs`` the fraction of trials both got
    right or both got wrong and ``c_exp = p_a p_b + (1 - p_a)(1 - p_b)`` what independent
    observers of the same accuracies would share (Geirhos et al. 2020). NaN when ``c_exp`` is
    1 (one of them always right or always wrong in step with the other: undefined).
    """
    a = np.asarray(correct_a, dtype=float)
    b = np.asarray(correct_b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise InputError(f"correctness of shapes {a.shape} and {b.shape}; expected two equal "
                         "(n,) sequences")
    if not (np.isin(a, (0, 1)).all() and np.isin(b, (0, 1)).all()):
        raise InputError("correctness must be 0/1 (or bool)")
    if a.size == 0:
        return math.nan
    pa, pb = a.mean(), b.mean()
    c_obs = float((a == b).mean())
    c_exp = float(pa * pb + (1 - pa) * (1 - pb))
    if c_exp >= 1.0:
        return math.nan
    return (c_obs - c_exp) / (1 - c_exp)


# --------------------------------------------------------------------------- the link


def _evidence(evidence: Any) -> tuple[np.ndarray, np.ndarray]:
    """Evidence shifted so each row's largest finite entry is 0, and its -inf mask."""
    e = np.asarray(evidence, dtype=np.float64)
    if e.ndim != 2 or e.shape[1] < 2:
        raise InputError(f"evidence has shape {e.shape}; expected (n_trials, n_categories >= 2)")
    if np.isnan(e).any() or np.isposinf(e).any():
        raise InputError("evidence has NaN or +inf entries; expected finite values or -inf "
                         "(category impossible)")
    impossible = np.isneginf(e)
    if impossible.all(axis=1).any():
        raise InputError("a trial's evidence is -inf for every category; expected at least one "
                         "possible category (use normalised log posteriors)")
    top = np.where(impossible, -np.inf, e).max(axis=1, keepdims=True)
    return np.where(impossible, 0.0, e - top), impossible


def choice_probabilities(evidence: Any, beta: float, lapse: float) -> np.ndarray:
    """(m, n_cat) p(choose c) under the softmax-with-lapse link (see the module docstring)."""
    if not beta >= 0 or not 0 <= lapse <= 1:
        raise InputError(f"beta = {beta!r}, lapse = {lapse!r}; expected beta >= 0 and lapse in "
                         "[0, 1]")
    e, impossible = _evidence(evidence)
    z = np.where(impossible, -np.inf, beta * e)
    w = np.exp(z)
    soft = w / w.sum(axis=1, keepdims=True)
    return lapse / e.shape[1] + (1 - lapse) * soft


class _Link:
    """Log-likelihood of choices under the link, and its profiles, vectorised over rows.

    Every method takes a vector of parameter values and works on all of them at once: the
    fits evaluate whole grids of beta or lapse per numpy call instead of one value per call.
    """

    FLOOR = 1e-150  # log(0) would stall the optimisers; a chosen impossible category costs ~345

    def __init__(self, evidence: Any, choices: Any) -> None:
        e, impossible = _evidence(evidence)
        c = np.asarray(choices)
        if c.shape != (e.shape[0],) or not np.issubdtype(c.dtype, np.integer):
            raise InputError(f"choices of shape {c.shape}; expected ({e.shape[0]},) category "
                             "indices")
        if ((c < 0) | (c >= e.shape[1])).any():
            raise InputError(f"a choice index is outside [0, {e.shape[1]})")
        rows = np.arange(e.shape[0])
        self.n_cat, self.m = e.shape[1], e.shape[0]
        # Categories first: sums over a short axis are then a few whole-array additions,
        # far faster in numpy than reductions along a last axis of length 2.
        self.e = np.ascontiguousarray(e.T)
        self.possible = np.ascontiguousarray(~impossible.T)
        self.chosen = e[rows, c]
        self.chosen_possible = ~impossible[rows, c]
        if self.n_cat == 2:
            other = e[rows, 1 - c]
            other_possible = ~impossible[rows, 1 - c]
            both = self.chosen_possible & other_possible
            self.diff = np.where(both, self.chosen - other, 0.0)
            self.both = both
            # One side impossible: the softmax part gives probability 0 or 1 for all beta.
            self.fixed = np.where(self.chosen_possible, 1.0, 0.0)

    def soft(self, beta: np.ndarray, derivatives: bool = False
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """softmax(beta * e) of the chosen category, (k, m) for beta (k,); with
        ``derivatives`` also its first and second derivatives in beta."""
        b = np.asarray(beta, dtype=np.float64).reshape(-1, 1)
        if self.n_cat == 2:
            # Two categories: the logistic of beta times the evidence difference.
            s = np.where(self.both, special.expit(b * self.diff), self.fixed)
            if not derivatives:
                return s, s, s
            ds = s * (1 - s) * self.diff
            return s, ds, ds * (1 - 2 * s) * self.diff
        w = [np.where(self.possible[c], np.exp(b * self.e[c]), 0.0) for c in range(self.n_cat)]
        total = sum(w[1:], w[0])
        s = np.where(self.chosen_possible, np.exp(b * self.chosen), 0.0) / total
        if not derivatives:
            return s, s, s
        mean = sum((w[c] * self.e[c] for c in range(1, self.n_cat)), w[0] * self.e[0]) / total
        square = sum((w[c] * self.e[c] ** 2 for c in range(1, self.n_cat)),
                     w[0] * self.e[0] ** 2) / total
        d = self.chosen - mean
        return s, s * d, s * (d * d - (square - mean * mean))

    def loglik(self, s: np.ndarray, lapse: np.ndarray) -> np.ndarray:
        """(k,) log-likelihood from chosen-category softmax values ``s`` (k, m)."""
        lam = np.asarray(lapse, dtype=np.float64).reshape(-1, 1)
        p = lam / self.n_cat + (1 - lam) * s
        return np.log(np.maximum(p, self.FLOOR)).sum(axis=1)

    def best_lapse(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lapse maximising the log-likelihood for each row of ``s`` (k, m), and that maximum.

        The log-likelihood is concave in lapse, its derivative falls monotonically: a
        safeguarded Newton search for its zero in [0, LAPSE_MAX], all rows together.
        """
        s = np.atleast_2d(s)
        b = 1.0 / self.n_cat - s

        def slope(lam: np.ndarray, curvature: bool = True) -> tuple[np.ndarray, np.ndarray]:
            q = b / np.maximum(s + lam[:, None] * b, self.FLOOR)
            with np.errstate(over="ignore"):
                return q.sum(axis=1), (-(q * q).sum(axis=1) if curvature else q[:, 0])

        k = len(s)
        lo, hi = np.zeros(k), np.full(k, LAPSE_MAX)
        g_lo, g_hi = slope(lo, False)[0], slope(hi, False)[0]
        lam = np.where(g_lo <= 0, 0.0, np.where(g_hi >= 0, LAPSE_MAX, 0.05))
        active = (g_lo > 0) & (g_hi < 0)
        lam = _newton_zero(slope, lam, lo, hi, active, rounds=60, tolerance=1e-12)
        return lam, self.loglik(s, lam)

    def profile_beta(self, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k,) max over lapse of the log-likelihood at each beta, and those lapses."""
        lam, ll = self.best_lapse(self.soft(beta)[0])
        return ll, lam

    def profile_lapse(self, lapse: np.ndarray, start: float, beta_max: float
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(k,) max over beta of the log-likelihood at each lapse, and those betas.

        Safeguarded Newton in log beta (where the profile is nearly quadratic) from ``start``
        (the joint maximum), all lapses together; a step leaving the bracket is replaced by
        bisection.
        """
        lam = np.asarray(lapse, dtype=np.float64).reshape(-1)
        keep = (1 - lam)[:, None]

        def slope(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            beta = np.exp(u)
            s, ds, d2s = self.soft(beta, derivatives=True)
            p = np.maximum(lam[:, None] / self.n_cat + keep * s, self.FLOOR)
            q = keep * ds / p
            g, h = q.sum(axis=1), (keep * d2s / p - q * q).sum(axis=1)
            return beta * g, beta * beta * h + beta * g  # d/du and d2/du2, u = log beta

        k = len(lam)
        lo, hi = np.full(k, math.log(1e-9)), np.full(k, math.log(beta_max))
        # The slope far out is rounding noise about 0 (the softmax saturates), so only the
        # low end's sign is trusted; beta_max itself is compared at the end.
        g_lo = slope(lo)[0]
        u = np.where(g_lo <= 0, lo, math.log(min(max(start, 1e-3), beta_max)))
        u = _newton_zero(slope, u, lo, hi, g_lo > 0, rounds=100, tolerance=1e-10)
        beta = np.where(g_lo <= 0, 0.0, np.exp(u))
        ll = self.loglik(self.soft(beta)[0], lam)
        at_max = self.loglik(self.soft(np.full(k, beta_max))[0], lam)
        return np.maximum(ll, at_max), np.where(at_max > ll, beta_max, beta)


def _newton_zero(slope: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray, active: np.ndarray, rounds: int,
                 tolerance: float) -> np.ndarray:
    """Zeros of decreasing functions in brackets ``[lo, hi]``, all rows together.

    ``slope(x)`` gives each row's value and derivative; Newton steps, replaced by bisection
    where they would leave the bracket. Only ``active`` rows move.
    """
    lo, hi, active = lo.copy(), hi.copy(), active.copy()
    for _ in range(rounds):
        if not active.any():
            break
        g, h = slope(x)
        lo = np.where(active & (g > 0), x, lo)
        hi = np.where(active & (g <= 0), x, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(h < 0, g / h, np.nan)
        # Converged when the Newton step is negligible (it may then land on the bracket's
        # end, which must not trigger a bisection).
        active &= ~(np.abs(step) <= tolerance)
        new = x - step
        new = np.where((new > lo) & (new < hi), new, 0.5 * (lo + hi))
        x = np.where(active, new, x)
    return x


def _crossing(gap: Callable[[np.ndarray], np.ndarray], a: float, b: float, rising: bool,
              geometric: bool, rounds: int = 2, points: int = 9) -> float:
    """Where ``gap`` crosses 0 between ``a`` (below 0 if ``rising``) and ``b``.

    Each round evaluates ``gap`` on ``points`` values across the bracket at once and keeps
    the sub-interval with the sign change nearest the maximum; a last linear interpolation
    gives the root (the bracket is then 8**rounds times narrower than it started: with the
    starting brackets of :func:`fit_link` the root is then good to about 1e-5 relative).
    """
    ga = gb = 0.0
    for _ in range(rounds):
        xs = (np.geomspace(a, b, points) if geometric and a > 0 else np.linspace(a, b, points))
        ys = gap(xs)
        inside = ys >= 0
        # The maximum is on the side of b when rising, of a when falling: take the crossing
        # closest to it.
        if rising:
            j = int(np.flatnonzero(~inside[:-1] & inside[1:])[-1])
        else:
            j = int(np.flatnonzero(inside[:-1] & ~inside[1:])[0])
        a, b, ga, gb = float(xs[j]), float(xs[j + 1]), float(ys[j]), float(ys[j + 1])
    return a + (b - a) * (0.0 - ga) / (gb - ga) if gb != ga else 0.5 * (a + b)


@dataclass(frozen=True)
class LinkFit:
    """Maximum-likelihood fit of the softmax-with-lapse link.

    Attributes
    ----------
    beta, lapse : float
        Estimates (``beta`` may sit at :data:`BETA_MAX`: the human always chose the MAP).
    beta_ci, lapse_ci : (float, float)
        Profile-likelihood intervals at ``level`` (NaN when not computed; ``beta``'s upper
        bound is inf when the profile stays above the cut-off up to :data:`BETA_MAX`).
    loglik : float
        Maximised log-likelihood (natural log).
    n_trials, n_categories : int
    level : float
    """

    beta: float
    lapse: float
    beta_ci: tuple[float, float]
    lapse_ci: tuple[float, float]
    loglik: float
    n_trials: int
    n_categories: int
    level: float = LEVEL
    n_params: int = 2

    @property
    def aic(self) -> float:
        return 2 * self.n_params - 2 * self.loglik

    @property
    def bic(self) -> float:
        return self.n_params * math.log(max(self.n_trials, 1)) - 2 * self.loglik

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out.update(aic=self.aic, bic=self.bic)
        return out


def fit_link(evidence: Any, choices: Any, *, level: float = LEVEL, intervals: bool = True,
             beta_max: float = BETA_MAX) -> LinkFit:
    """Fit ``beta`` and ``lapse`` of the softmax-with-lapse link by maximum likelihood.

    A grid over beta (0 and 60 log-spaced values up to ``beta_max``), each with its best lapse
    (the log-likelihood is concave in lapse), finds the global region; a finer grid and a
    parabola through its best three points then refine beta on the profile. Intervals are
    profile-likelihood intervals: the values whose profile log-likelihood (maximised over the
    other parameter) lies within ``chi2.ppf(level, 1) / 2`` of the maximum.

    Parameters
    ----------
    evidence : (m, n_cat) float
        Per trial, the evidence for each category (log posteriors; -inf: impossible).
    choices : (m,) int
        The index of the category the human chose.
    level : float
        Interval coverage.
    intervals : bool
        Compute the intervals (most of the time).
    beta_max : float
        Largest beta considered.

    Returns
    -------
    LinkFit
    """
    if not 0 < level < 1:
        raise InputError(f"level = {level!r}; expected a probability in (0, 1)")
    link = _Link(evidence, choices)
    if link.m == 0:
        raise InputError("no trials to fit; expected at least one test trial with a choice")
    grid = np.concatenate([[0.0], np.geomspace(1e-3, beta_max, 61)])
    ll_grid, lam_grid = link.profile_beta(grid)
    i = int(np.argmax(ll_grid))
    beta, ll, lapse = float(grid[i]), float(ll_grid[i]), float(lam_grid[i])
    if 0 < i < len(grid) - 1:
        lo, hi = grid[i - 1], grid[i + 1]
        fine = np.geomspace(lo, hi, 33) if lo > 0 else np.linspace(lo, hi, 33)
        ll_fine, _ = link.profile_beta(fine)
        j = int(np.clip(np.argmax(ll_fine), 1, len(fine) - 2))
        x, y = fine[j - 1:j + 2], ll_fine[j - 1:j + 2]
        # The vertex of the parabola through the best three points.
        den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
        a2 = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
        a1 = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0])
              + x[0] ** 2 * (y[1] - y[2])) / den
        candidates = [float(fine[int(np.argmax(ll_fine))])]
        if a2 < 0:
            candidates.append(float(np.clip(-a1 / (2 * a2), x[0], x[2])))
        ll_c, lam_c = link.profile_beta(np.array(candidates))
        k = int(np.argmax(ll_c))
        if ll_c[k] >= ll:
            beta, ll, lapse = candidates[k], float(ll_c[k]), float(lam_c[k])
    nan2 = (math.nan, math.nan)
    if not intervals:
        return LinkFit(beta, lapse, nan2, nan2, ll, link.m, link.n_cat, level)
    cut = ll - float(stats.chi2.ppf(level, 1)) / 2

    def beta_gap(b: np.ndarray) -> np.ndarray:
        return link.profile_beta(b)[0] - cut

    def lapse_gap(lam: np.ndarray) -> np.ndarray:
        return link.profile_lapse(lam, beta, beta_max)[0] - cut

    # beta: start from the grid's crossings nearest the maximum on either side.
    out_lo = np.flatnonzero((grid < beta) & (ll_grid < cut))
    beta_lo = 0.0 if not out_lo.size else _crossing(
        beta_gap, float(grid[out_lo[-1]]), min(float(grid[out_lo[-1] + 1]), beta), True, True)
    out_hi = np.flatnonzero((grid > beta) & (ll_grid < cut))
    beta_hi = math.inf if not out_hi.size else _crossing(
        beta_gap, max(float(grid[out_hi[0] - 1]), beta), float(grid[out_hi[0]]), False, True)
    ends = lapse_gap(np.array([0.0, LAPSE_MAX]))
    lapse_lo = 0.0 if lapse <= 0 or ends[0] >= 0 else _crossing(
        lapse_gap, 0.0, lapse, True, False)
    lapse_hi = LAPSE_MAX if lapse >= LAPSE_MAX or ends[1] >= 0 else _crossing(
        lapse_gap, lapse, LAPSE_MAX, False, False)
    return LinkFit(beta, lapse, (beta_lo, beta_hi), (lapse_lo, lapse_hi), ll, link.m,
                   link.n_cat, level)


def posterior_entropy(trials: pd.DataFrame) -> np.ndarray:
    """The entropy (bits) of the model's posterior on each trial of :attr:`Analysis.trials`
    (its ``posterior_<c>`` columns)."""
    cats = [c for c in trials.columns if str(c).startswith("posterior_")]
    post = trials[cats].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):  # 0 log 0 is 0
        return -np.where(post > 0, post * np.log2(post), 0.0).sum(axis=1)


def rt_uncertainty(trials: pd.DataFrame, level: float = LEVEL) -> pd.DataFrame:
    """Response time against the model's uncertainty on each test trial, per subject and
    pooled: the least-squares slope of log RT on the entropy (bits) of the model's posterior,
    with its interval, and Spearman's rank correlation of RT with the entropy.

    Parameters
    ----------
    trials : pandas.DataFrame
        :attr:`Analysis.trials` with ``rt`` (seconds; the data's column), ``participant``,
        ``responded`` and ``posterior_<c>``.
    level : float
        Coverage of the slope's t interval.

    Returns
    -------
    pandas.DataFrame
        One row per participant and a pooled one: ``n``, ``slope`` (log seconds per bit),
        ``slope_lo``, ``slope_hi``, ``spearman``, ``spearman_p`` (NaN with fewer than three
        trials or no spread of entropy).
    """
    if "rt" not in trials.columns:
        raise InputError("trial table lacks column 'rt'; expected the trials table of "
                         "behaviour.analyze on data with response times")
    entropy = posterior_entropy(trials)
    rt = pd.to_numeric(trials["rt"], errors="coerce").to_numpy(float)
    ok = trials["responded"].astype(bool).to_numpy() & (rt > 0) & np.isfinite(entropy)
    groups = [(str(p), ok & (trials["participant"].astype(str).to_numpy() == str(p)))
              for p in dict.fromkeys(trials["participant"].astype(str))]
    rows = []
    for (who, sel), level_name in zip([*groups, ("pooled", ok)],
                                      ["subject"] * len(groups) + ["pooled"], strict=True):
        x, y = entropy[sel], np.log(rt[sel])
        row: dict[str, Any] = {"participant": who, "level": level_name, "n": int(sel.sum()),
                               "slope": math.nan, "slope_lo": math.nan, "slope_hi": math.nan,
                               "spearman": math.nan, "spearman_p": math.nan}
        if len(x) >= 3 and np.ptp(x) > 0:
            fit = stats.linregress(x, y)
            half = float(stats.t.ppf((1 + level) / 2, len(x) - 2)) * fit.stderr
            rho = stats.spearmanr(x, y)
            row.update(slope=float(fit.slope), slope_lo=float(fit.slope - half),
                       slope_hi=float(fit.slope + half), spearman=float(rho.statistic),
                       spearman_p=float(rho.pvalue))
        rows.append(row)
    return pd.DataFrame(rows, columns=["participant", "level", "n", "slope", "slope_lo",
                                       "slope_hi", "spearman", "spearman_p"])


def confusion(trials: pd.DataFrame) -> pd.DataFrame:
    """How often each category's test trials were answered with each category, by the
    participants (pooled) and by the model.

    Parameters
    ----------
    trials : pandas.DataFrame
        :attr:`Analysis.trials` (``category``, ``choice``, ``model_choice``, ``responded``).

    Returns
    -------
    pandas.DataFrame
        One row per observer (``participants``, ``model``), true category and chosen
        category: ``count`` and ``proportion`` (of that category's answered trials).
    """
    for col in ("category", "choice", "model_choice"):
        if col not in trials.columns:
            raise InputError(f"trial table lacks column {col!r}; expected the trials table of "
                             "behaviour.analyze")
    done = trials[trials["responded"].astype(bool)] if "responded" in trials else trials
    cats = sorted(set(trials["category"].astype(str)))
    rows = []
    for who, column in (("participants", "choice"), ("model", "model_choice")):
        for true in cats:
            answered = done.loc[done["category"].astype(str) == true, column].astype(str)
            for chosen in cats:
                n = int((answered == chosen).sum())
                rows.append({"observer": who, "category": true, "chosen": chosen, "count": n,
                             "proportion": n / len(answered) if len(answered) else math.nan})
    return pd.DataFrame(rows, columns=["observer", "category", "chosen", "count",
                                       "proportion"])


def item_effects(trials: pd.DataFrame, exemplar_of: Mapping[str, str],
                 level: float = LEVEL) -> tuple[pd.DataFrame, dict[str, float]]:
    """Accuracy on each test exemplar across participants, the model's beside it.

    Parameters
    ----------
    trials : pandas.DataFrame
        :attr:`Analysis.trials` (``stimulus_id``, ``participant``, ``category``,
        ``responded``, ``human_correct``, ``model_correct``).
    exemplar_of : mapping
        Stimulus id -> exemplar id.
    level : float
        Coverage of the Clopper-Pearson interval of each exemplar's accuracy.

    Returns
    -------
    items : pandas.DataFrame
        One row per exemplar tested, hardest first: ``exemplar``, ``category``,
        ``participants``, ``trials``, ``human_accuracy`` with ``_lo`` and ``_hi``, and
        ``model_accuracy``.
    homogeneity : dict
        Pearson's chi-square test that every exemplar is equally hard (``chi2``, ``df``,
        ``p``; nan with fewer than two exemplars or no error at all).
    """
    if "stimulus_id" not in trials.columns:
        raise InputError("trial table lacks column 'stimulus_id'; expected the trials table "
                         "of behaviour.analyze on data that name each stimulus")
    done = trials[trials["responded"].astype(bool)]
    unknown = sorted(set(done["stimulus_id"].astype(str)) - set(exemplar_of))
    if unknown:
        raise InputError(f"test stimulus '{unknown[0]}' has no exemplar in the stimulus set")
    table = done.assign(exemplar=done["stimulus_id"].astype(str).map(exemplar_of))
    rows = []
    for exemplar, group in table.groupby("exemplar", sort=True):
        n, x = len(group), int(group["human_correct"].sum())
        lo, hi = proportion_ci(x, n, level)
        rows.append({"exemplar": exemplar, "category": str(group["category"].iloc[0]),
                     "participants": int(group["participant"].nunique()), "trials": n,
                     "human_correct": x, "human_accuracy": x / n, "human_accuracy_lo": lo,
                     "human_accuracy_hi": hi,
                     "model_accuracy": float(group["model_correct"].mean())})
    items = pd.DataFrame(rows, columns=["exemplar", "category", "participants", "trials",
                                        "human_correct", "human_accuracy",
                                        "human_accuracy_lo", "human_accuracy_hi",
                                        "model_accuracy"])
    items = items.sort_values(["human_accuracy", "exemplar"], kind="stable",
                              ignore_index=True)
    homogeneity = {"chi2": math.nan, "df": math.nan, "p": math.nan}
    counts = np.stack([items["human_correct"], items["trials"] - items["human_correct"]], 1)
    if len(items) >= 2 and counts[:, 0].sum() and counts[:, 1].sum():
        chi2, p, df, _ = stats.chi2_contingency(counts, correction=False)
        homogeneity = {"chi2": float(chi2), "df": float(df), "p": float(p)}
    return items, homogeneity


def chance_loglik(n_trials: int, n_categories: int) -> float:
    """Log-likelihood of ``n_trials`` choices made uniformly at random."""
    return n_trials * math.log(1.0 / n_categories)


def prototype_evidence(lik: Likelihoods, test_features: Any,
                       fragments: Sequence[int] | None = None) -> np.ndarray:
    """(m, n_cat) minus the Euclidean distance of each test feature vector to each category's
    mean training feature vector (the prototype observer's evidence).

    The mean of a category's binary training features is the unsmoothed ``counts / totals``
    of its likelihoods, so the prototype sees exactly the exposures the Bayesian model does.
    """
    f = np.asarray(test_features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != lik.k:
        raise InputError(f"test features have shape {f.shape}; expected (m, {lik.k})")
    use = list(range(lik.k)) if fragments is None else list(fragments)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = lik.counts[:, use] / lik.totals[:, None]
    means = np.nan_to_num(means, nan=0.5)  # a category never shown: no prototype; the middle
    d = np.sqrt(((f[:, None, use] - means[None, :, :]) ** 2).sum(axis=2))
    return -d


# --------------------------------------------------------------------------- analysis


@dataclass(frozen=True, eq=False)
class Analysis:
    """Everything :func:`analyze` found.

    Attributes
    ----------
    subjects : pandas.DataFrame
        One row per participant plus a final pooled row (``level`` 'subject' / 'pooled').
    trials : pandas.DataFrame
        One row per test trial: posteriors, model choice, agreement, link probabilities.
    learning : pandas.DataFrame
        One row per training trial: the human's and the ideal learner's correctness.
    likelihoods : dict of participant -> Likelihoods
    categories : tuple of str
    """

    subjects: pd.DataFrame
    trials: pd.DataFrame
    learning: pd.DataFrame
    likelihoods: Mapping[str, Likelihoods] = field(default_factory=dict)
    categories: tuple[str, ...] = ()


def _feature_table(features: Mapping[str, Any] | pd.DataFrame) -> tuple[pd.Index, np.ndarray]:
    if isinstance(features, pd.DataFrame):
        index, values = features.index.astype(str), features.to_numpy()
    else:
        if not features:
            raise InputError("no image features given; expected image_sha256 -> feature vector")
        index = pd.Index([str(k) for k in features])
        values = np.array([np.asarray(v).reshape(-1) for v in features.values()])
    if values.ndim != 2 or (values.dtype != bool and not np.isin(values, (0, 1)).all()):
        raise InputError("image features must be equal-length vectors of 0/1 (or bool)")
    if index.has_duplicates:
        raise InputError("image features list an image_sha256 twice; expected one vector each")
    return index, values.astype(bool)


def _label(value: Any) -> str:
    """A category label or choice as str: no response is ''; 2.0 read from a CSV is '2'."""
    if value is None or (not isinstance(value, str) and pd.isna(value)):
        return ""
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return str(int(value))
    return str(value)


def _labels(values: pd.Series) -> np.ndarray:
    """A column of labels as an object array of str ('' for none)."""
    if pd.api.types.is_numeric_dtype(values.dtype):
        return np.array([_label(v) for v in values.tolist()], dtype=object)
    text = values.astype(object).where(values.notna(), "")
    return text.astype(str).to_numpy(dtype=object)


def _metrics(human: np.ndarray, model: np.ndarray, truth: np.ndarray, level: float
             ) -> dict[str, Any]:
    n = len(truth)
    h_ok, m_ok, agree = human == truth, model == truth, human == model
    lo, hi = proportion_ci(int(agree.sum()), n, level)
    hlo, hhi = proportion_ci(int(h_ok.sum()), n, level)
    return {"n_choices": n,
            "human_accuracy": h_ok.mean() if n else math.nan,
            "human_accuracy_lo": hlo, "human_accuracy_hi": hhi,
            "model_accuracy": m_ok.mean() if n else math.nan,
            "agreement": agree.mean() if n else math.nan,
            "agreement_lo": lo, "agreement_hi": hi,
            "kappa": cohen_kappa(h_ok, m_ok) if n else math.nan}


def _fits(bayes: np.ndarray, proto: np.ndarray, choice: np.ndarray, n_cat: int, level: float,
          intervals: bool) -> dict[str, Any]:
    n = len(choice)
    out: dict[str, Any] = {}
    if n == 0:
        return out
    fit = fit_link(bayes, choice, level=level, intervals=intervals)
    pfit = fit_link(proto, choice, level=level, intervals=False)
    chance = chance_loglik(n, n_cat)
    out.update(beta=fit.beta, beta_lo=fit.beta_ci[0], beta_hi=fit.beta_ci[1],
               lapse=fit.lapse, lapse_lo=fit.lapse_ci[0], lapse_hi=fit.lapse_ci[1],
               loglik_bayes=fit.loglik, aic_bayes=fit.aic, bic_bayes=fit.bic,
               loglik_prototype=pfit.loglik, beta_prototype=pfit.beta,
               lapse_prototype=pfit.lapse, aic_prototype=pfit.aic, bic_prototype=pfit.bic,
               loglik_chance=chance, aic_chance=-2 * chance, bic_chance=-2 * chance)
    aic = {"bayes": fit.aic, "prototype": pfit.aic, "chance": -2 * chance}
    bic = {"bayes": fit.bic, "prototype": pfit.bic, "chance": -2 * chance}
    out["best_aic"] = min(aic, key=lambda k: aic[k])
    out["best_bic"] = min(bic, key=lambda k: bic[k])
    return out


def analyze(trials: pd.DataFrame, features: Mapping[str, Any] | pd.DataFrame, *,
            priors: PriorSpec = "exposure", alpha: Any = 0,
            fragments: Sequence[int] | None = None, level: float = LEVEL, rng: Any = 0,
            train_phase: str = "train", test_phase: str = "test", intervals: bool = True,
            learning: bool = True) -> Analysis:
    """Per-subject comparison of the ideal observer with the subject's choices.

    For each participant, p(F|C) comes from the images of all their training trials (the
    feedback category of each); every test trial is predicted from it. Test trials without a
    choice are kept in ``trials`` but left out of every metric and fit. The pooled row puts
    all subjects' trials together (one link fit for all; its intervals ignore differences
    between subjects).

    Parameters
    ----------
    trials : pandas.DataFrame
        The experiment's rows (:data:`REQUIRED` columns at least; ``trial``, ``block``,
        ``session``, ``stimulus_id``, ``rt``, ``morph_level`` are carried along when
        present), in the order shown.
    features : mapping of image_sha256 -> (k,) bool, or DataFrame indexed by image_sha256
        Binary fragment features of every image shown.
    priors : 'exposure' (default), 'flat' or mapping
    alpha : number
        Likelihood smoothing (:func:`~toolkit.inference.bayes.likelihoods`).
    fragments : sequence of int, optional
        Which fragments the model uses (default all).
    level : float
        Coverage of every interval.
    rng
        Seed for breaking ties between equally probable categories (one child stream per
        participant, in order of first appearance).
    train_phase, test_phase : str
        Values of ``phase`` marking exposures and test trials (other phases are ignored).
    intervals : bool
        Profile-likelihood intervals for the link fits.
    learning : bool
        Also compute the trial-by-trial ideal learner on the training trials.

    Returns
    -------
    Analysis
    """
    missing = [c for c in REQUIRED if c not in trials.columns]
    if missing:
        raise InputError(f"trial table lacks column {missing[0]!r}; expected columns "
                         f"{', '.join(REQUIRED)}")
    index, table = _feature_table(features)
    data = trials.reset_index(drop=True)
    phase = data["phase"].astype(str).to_numpy()
    used = (phase == train_phase) | (phase == test_phase)
    if not used.any():
        raise InputError(f"no trials with phase {train_phase!r} or {test_phase!r}; expected "
                         "training and test trials")
    data = data[used].reset_index(drop=True)
    phase = phase[used]
    participant = data["participant"].astype(str).to_numpy(dtype=object)
    truth = _labels(data["category"])
    choice = _labels(data["choice"])
    cats = tuple(sorted(set(truth.tolist())))
    if "" in cats:
        first = int(np.flatnonzero(truth == "")[0])
        raise InputError(f"trial {first} (participant {participant[first]}) has no category; "
                         "expected the true category on every trial")
    if len(cats) < 2:
        raise InputError(f"only category {cats!r} appears; expected at least two categories")
    bad = sorted(set(choice.tolist()) - set(cats) - {""})
    if bad:
        raise InputError(f"choice {bad[0]!r} is not a category; expected one of "
                         f"{', '.join(cats)} (or empty for no response)")
    sha = data["image_sha256"].astype(str).to_numpy(dtype=object)
    where = index.get_indexer(sha)
    if (where < 0).any():
        first = int(np.flatnonzero(where < 0)[0])
        raise InputError(f"no features for image {sha[first]} (participant "
                         f"{participant[first]}); expected features for every image shown")
    feats = table[where]
    code = {c: i for i, c in enumerate(cats)}
    choice_code = np.array([code.get(c, -1) for c in choice.tolist()], dtype=np.int64)
    cat_names = np.array(cats, dtype=object)
    # Columns once as arrays: slicing pandas columns per participant costs more than the model.
    extra = {c: data[c].to_numpy() for c in ("session", "block", "trial", "stimulus_id", "rt",
                                             "morph_level") if c in data.columns}
    who_code, order = pd.factorize(pd.Series(participant), sort=False)
    by_who = np.split(np.argsort(who_code, kind="stable"),
                      np.cumsum(np.bincount(who_code, minlength=len(order)))[:-1])
    streams = np.random.default_rng(rng).spawn(len(order))
    is_train, is_test = phase == train_phase, phase == test_phase

    rows: list[dict[str, Any]] = []
    cols: dict[str, list[np.ndarray]] = {}
    lcols: dict[str, list[np.ndarray]] = {}
    liks: dict[str, Likelihoods] = {}
    pooled: dict[str, list[np.ndarray]] = {k: [] for k in ("human", "model", "truth", "bayes",
                                                          "proto", "choice")}

    def add(into: dict[str, list[np.ndarray]], **arrays: Any) -> None:
        for key, value in arrays.items():
            into.setdefault(key, []).append(np.asarray(value))

    for who, mine, stream in zip(order, by_who, streams, strict=True):
        who = str(who)
        tr, test = mine[is_train[mine]], mine[is_test[mine]]
        if not tr.size or not test.size:
            raise InputError(f"participant {who} has {tr.size} training and {test.size} test "
                             "trials; expected some of each")
        try:
            lik = likelihoods(feats[tr], truth[tr], alpha, category_order=cats)
            post = posteriors(lik, priors, feats[test], fragments)
        except InputError as exc:
            raise InputError(f"participant {who}: {exc}") from None
        liks[who] = lik
        tie_rng, learn_rng = stream.spawn(2)
        model = cat_names[_break_ties(post.map_set(), tie_rng)]
        human, true, chosen_all = choice[test], truth[test], choice_code[test]
        responded = chosen_all >= 0
        chosen = chosen_all[responded]
        logpost = post.log_normalised
        proto = prototype_evidence(lik, feats[test], fragments)
        row: dict[str, Any] = {"participant": who, "level": "subject",
                               "n_train": int(tr.size), "n_test": int(test.size),
                               "n_no_choice": int((~responded).sum()),
                               "n_undefined": int(post.undefined.sum())}
        row.update(_metrics(human[responded], model[responded], true[responded], level))
        fits = _fits(logpost[responded], proto[responded], chosen, len(cats), level, intervals)
        row.update(fits)
        rows.append(row)
        for key, value in (("human", human[responded]), ("model", model[responded]),
                           ("truth", true[responded]), ("bayes", logpost[responded]),
                           ("proto", proto[responded]), ("choice", chosen)):
            pooled[key].append(value)
        p_choice = np.full(test.size, np.nan)
        if fits:
            probs = choice_probabilities(logpost[responded], fits["beta"], fits["lapse"])
            p_choice[responded] = probs[np.arange(chosen.size), chosen]
        add(cols, participant=np.full(test.size, who, dtype=object),
            **{c: v[test] for c, v in extra.items()}, image_sha256=sha[test], category=true,
            choice=human, responded=responded, model_choice=model,
            human_correct=(human == true).astype(int), model_correct=(model == true).astype(int),
            agree=(human == model).astype(int), undefined=post.undefined,
            **{f"posterior_{c}": post.normalised[:, i] for i, c in enumerate(cats)},
            p_choice=p_choice)
        if learning:
            curve = _learning(feats[tr], truth[tr], None, priors, alpha, fragments, cats,
                              learn_rng)
            hc = choice[tr]
            add(lcols, participant=np.full(tr.size, who, dtype=object),
                **{c: v[tr] for c, v in extra.items()}, position=np.arange(tr.size),
                category=truth[tr], choice=hc, responded=hc != "",
                human_correct=(hc == truth[tr]).astype(int), model_correct=curve["correct"],
                model_expected_correct=curve["expected_correct"],
                model_p_true=curve["p_true"], model_defined=curve["defined"])

    cat = {k: np.concatenate(v) for k, v in pooled.items()}
    prow: dict[str, Any] = {"participant": "pooled", "level": "pooled",
                            "n_train": sum(r["n_train"] for r in rows),
                            "n_test": sum(r["n_test"] for r in rows),
                            "n_no_choice": sum(r["n_no_choice"] for r in rows),
                            "n_undefined": sum(r["n_undefined"] for r in rows)}
    prow.update(_metrics(cat["human"], cat["model"], cat["truth"], level))
    prow.update(_fits(cat["bayes"], cat["proto"], cat["choice"], len(cats), level, intervals))
    subjects = pd.DataFrame([*rows, prow])
    per_trial = pd.DataFrame({k: np.concatenate(v) for k, v in cols.items()})
    learn = pd.DataFrame({k: np.concatenate(v) for k, v in lcols.items()})
    return Analysis(subjects, per_trial, learn, liks, cats)
