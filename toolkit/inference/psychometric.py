"""Psychometric functions along a morph continuum, fitted with psignifit, beside the model.

On a set with a continuum (:class:`~toolkit.stimset.recipe.Continuum`) every test trial on a
morph carries its ``morph_level``, 0 at the first category's end and 1 at the second's.
The proportion of choices of the second category against morph level is fitted, per
participant and pooled, by psignifit 4 (Schütt, Harmeling, Macke & Wichmann 2016; the PyPI
package ``psignifit``): a cumulative-normal sigmoid with free guess (choices of the second
category at the first end) and lapse (choices of the first at the second end) rates, as a
yes/no task, with Bayesian credible intervals (equal-tailed, of each parameter's marginal
posterior) around its posterior mean. ``threshold`` is the morph level of the 50 %
point of the sigmoid, ``width`` the distance between its 5 % and 95 % points.

A single observer's trials are binomial, so each participant's fit fixes psignifit's
overdispersion ``eta`` at 0; the pooled fit lets ``eta`` free to absorb the differences
between participants (on a coarser grid, which keeps it to seconds).

Beside each fit lies the **model's curve** along the same continuum: the mean over that
participant's trials at each level of the probability the fitted softmax-with-lapse link
gives the second category (from the fragment observer's posterior on the image shown), and
the level where that curve crosses one half (``model_threshold``, by linear interpolation).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from toolkit.errors import InputError
from toolkit.inference.behaviour import LEVEL, choice_probabilities

PARAMETERS = {"threshold": "threshold", "width": "width", "guess": "gamma",
              "lapse": "lambda"}
"""The table's names of psignifit's parameters."""

_POOLED_GRID = ({"threshold": 30, "width": 30, "lambda": 15, "gamma": 15, "eta": 10},
                {"threshold": 15, "width": 15, "lambda": 8, "gamma": 8, "eta": 8})


def fit_psychometric(levels: Any, chose_second: Any, *, level: float = LEVEL,
                     overdispersion: bool = False) -> dict[str, float]:
    """Fit psignifit's yes/no cumulative-normal psychometric function to binary choices.

    Parameters
    ----------
    levels : (n,) float
        The morph level of each trial, in [0, 1].
    chose_second : (n,) bool
        Whether the second category was chosen.
    level : float
        Credible-interval coverage.
    overdispersion : bool
        Let psignifit's ``eta`` free (for data pooled over observers).

    Returns
    -------
    dict
        ``threshold``, ``width``, ``guess``, ``lapse`` (and ``eta``): posterior means, each
        with ``_lo`` and ``_hi`` (the equal-tailed credible interval), ``n_trials`` and
        ``n_levels``.
    """
    import psignifit

    x = np.asarray(levels, dtype=np.float64)
    y = np.asarray(chose_second, dtype=bool)
    if x.shape != y.shape or x.ndim != 1 or not np.isfinite(x).all():
        raise InputError(f"morph levels {x.shape} and choices {y.shape}; expected two equal "
                         "1-D arrays of finite levels and booleans")
    if x.size and (x.min() < 0 or x.max() > 1):
        raise InputError(f"morph levels from {x.min():g} to {x.max():g}; expected levels in "
                         "[0, 1]")
    values = np.unique(x)
    if len(values) < 3:
        raise InputError(f"{len(values)} morph level(s) with choices; expected at least 3 to "
                         "fit a psychometric function")
    data = np.column_stack([values, [y[x == v].sum() for v in values],
                            [(x == v).sum() for v in values]]).astype(np.float64)
    # The continuum's own range sets psignifit's priors (its data-range heuristic would
    # assume the levels cover the function, and warns with few trials per level).
    options: dict[str, Any] = {"sigmoid": "norm", "experiment_type": "yes/no",
                               "confP": (level,), "stimulus_range": (0.0, 1.0)}
    if overdispersion:
        options.update(grid_steps=_POOLED_GRID[0], steps_moving_bounds=_POOLED_GRID[1])
    else:
        options["fixed_parameters"] = {"eta": 0.0}
    result = psignifit.psignifit(data, **options)
    # The posterior means, which the marginal intervals hold (the joint MAP, psignifit's
    # default, can sit at a grid's edge outside them when the data are few or flat).
    estimate, intervals = result.parameter_estimate_mean, result.confidence_intervals
    out: dict[str, float] = {"n_trials": float(len(x)), "n_levels": float(len(values))}
    for name, key in (*PARAMETERS.items(), ("eta", "eta")):
        lo, hi = intervals[key][str(level)]
        out.update({name: float(estimate[key]), f"{name}_lo": float(lo),
                    f"{name}_hi": float(hi)})
    return out


def psychometric_curve(fit: Mapping[str, float], levels: Any) -> np.ndarray:
    """p(choose second) of a :func:`fit_psychometric` result at ``levels``.

    psignifit's parameterisation: ``guess + (1 - guess - lapse) * Phi((x - threshold) /
    (width / (2 * 1.6449)))``, the width spanning the sigmoid's 5 % to 95 % points.
    """
    from scipy import stats

    x = np.asarray(levels, dtype=np.float64)
    scale = fit["width"] / (2 * stats.norm.ppf(0.95))
    core = stats.norm.cdf((x - fit["threshold"]) / scale)
    return fit["guess"] + (1 - fit["guess"] - fit["lapse"]) * core


def _crossing(levels: np.ndarray, p: np.ndarray) -> float:
    """The first level where ``p`` (rising with level) reaches 1/2, by linear interpolation;
    NaN when it never does."""
    above = np.flatnonzero(p >= 0.5)
    if not above.size:
        return math.nan
    j = int(above[0])
    if j == 0:
        return float(levels[0])
    x0, x1, p0, p1 = levels[j - 1], levels[j], p[j - 1], p[j]
    return float(x0 + (0.5 - p0) * (x1 - x0) / (p1 - p0))


def continuum(trials: pd.DataFrame, subjects: pd.DataFrame, ends: Sequence[str],
              categories: Sequence[str], level: float = LEVEL
              ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Psychometric fits along the continuum, per participant and pooled, with the model.

    Parameters
    ----------
    trials : pandas.DataFrame
        The per-trial table of :func:`~toolkit.inference.behaviour.analyze`
        (``morph_level``, ``responded``, ``choice``, ``posterior_<category>``).
    subjects : pandas.DataFrame
        Its subjects table (each participant's fitted ``beta`` and ``lapse``; the pooled
        row's for the pooled curve).
    ends : (str, str)
        The continuum's first and second categories.
    categories : sequence of str
        The category order of the posterior columns.
    level : float

    Returns
    -------
    fits : pandas.DataFrame
        One row per participant plus ``pooled``: the psignifit parameters with intervals,
        and ``model_threshold``.
    curves : pandas.DataFrame
        Per participant (and pooled) and morph level: trials, the proportion choosing the
        second category, and the model's mean predicted probability of that choice.
    """
    cats = list(categories)
    if len(ends) != 2 or any(e not in cats for e in ends):
        raise InputError(f"continuum ends {list(ends)!r}; expected two of {', '.join(cats)}")
    on = trials[trials["morph_level"].notna() & trials["responded"].astype(bool)] \
        if "morph_level" in trials.columns else trials.iloc[:0]
    if on.empty:
        raise InputError("no test trial with a response lies on a morph continuum; expected "
                         "a stimulus set with [continuum]")
    second = cats.index(ends[1])
    fitted = subjects.set_index("participant")
    rows, curve_rows = [], []
    groups = [(str(who), mine) for who, mine in on.groupby("participant", sort=False)]
    for who, mine in [*groups, ("pooled", on)]:
        with np.errstate(divide="ignore"):
            evidence = np.log(mine[[f"posterior_{c}" for c in cats]].to_numpy(float))
        link = fitted.loc[who]
        model = choice_probabilities(evidence, float(link["beta"]),
                                     float(link["lapse"]))[:, second]
        x = mine["morph_level"].to_numpy(float)
        chose = (mine["choice"].astype(str) == ends[1]).to_numpy()
        values = np.unique(x)
        mean_model = np.array([model[x == v].mean() for v in values])
        for v, m in zip(values, mean_model, strict=True):
            curve_rows.append({"participant": who, "morph_level": float(v),
                               "trials": int((x == v).sum()),
                               "chose_second": float(chose[x == v].mean()),
                               "model_second": float(m)})
        row: dict[str, Any] = {"participant": who, "level": "pooled" if who == "pooled"
                               else "subject"}
        try:
            row.update(fit_psychometric(x, chose, level=level,
                                        overdispersion=who == "pooled"))
        except InputError as exc:
            raise InputError(f"participant {who}: {exc}") from None
        row["model_threshold"] = _crossing(values, mean_model)
        rows.append(row)
    return pd.DataFrame(rows), pd.DataFrame(curve_rows)
