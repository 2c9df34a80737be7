"""Psychometric functions along a morph continuum, fitted with psignifit."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from toolkit.errors import InputError
from toolkit.inference.psychometric import continuum, fit_psychometric, psychometric_curve

TRUE = {"threshold": 0.4, "width": 0.3, "guess": 0.05, "lapse": 0.05}


def _observer(rng: np.random.Generator, per_level: int) -> tuple[np.ndarray, np.ndarray]:
    levels = np.repeat(np.linspace(0, 1, 8), per_level)
    return levels, rng.random(len(levels)) < psychometric_curve(TRUE, levels)


def test_psignifit_recovers_a_known_psychometric_function():
    levels, chose = _observer(np.random.default_rng(1), 80)
    fit = fit_psychometric(levels, chose)
    for name in ("threshold", "width"):
        assert fit[f"{name}_lo"] <= TRUE[name] <= fit[f"{name}_hi"], name
    assert abs(fit["threshold"] - TRUE["threshold"]) < 0.05
    assert fit["eta"] == 0.0 and fit["n_trials"] == 640 and fit["n_levels"] == 8


def test_the_curve_is_psignifits_parameterisation():
    # Half way between the asymptotes at the threshold; the width spans 5 % to 95 %.
    assert psychometric_curve(TRUE, 0.4) == pytest.approx(0.05 + 0.9 / 2)
    core = (psychometric_curve(TRUE, [0.25, 0.55]) - 0.05) / 0.9
    np.testing.assert_allclose(core, [0.05, 0.95])
    assert stats.norm.ppf(0.95) == pytest.approx(1.6449, abs=1e-4)


def test_bad_choices_are_named():
    with pytest.raises(InputError, match="2 morph level"):
        fit_psychometric([0.0, 1.0, 0.0], [True, False, True])
    with pytest.raises(InputError, match="expected levels in"):
        fit_psychometric([0.0, 0.5, 2.0], [True, False, True])
    with pytest.raises(InputError, match="two equal"):
        fit_psychometric([0.0, 0.5], [True])


def test_the_model_curve_follows_the_posterior_through_the_fitted_link():
    rng = np.random.default_rng(2)
    rows = []
    for who in ("P1", "P2"):
        levels, chose = _observer(rng, 20)
        p_l = np.clip(levels, 0.01, 0.99)  # the model's posterior of L grows with the level
        rows.append(pd.DataFrame({"participant": who, "morph_level": levels,
                                  "responded": True, "choice": np.where(chose, "L", "K"),
                                  "posterior_K": 1 - p_l, "posterior_L": p_l}))
    trials = pd.concat([*rows, pd.DataFrame({"participant": ["P1"], "morph_level": [np.nan],
                                             "responded": [True], "choice": ["K"],
                                             "posterior_K": [0.9], "posterior_L": [0.1]})])
    subjects = pd.DataFrame({"participant": ["P1", "P2", "pooled"], "beta": [1.0] * 3,
                             "lapse": [0.0] * 3})
    fits, curves = continuum(trials, subjects, ("K", "L"), ("K", "L"))
    assert fits["participant"].tolist() == ["P1", "P2", "pooled"]
    # beta 1, no lapse: p(choose L) is the posterior itself, which reaches 1/2 at level 1/2.
    assert fits["model_threshold"].to_numpy() == pytest.approx([0.5] * 3)
    pooled = curves[curves["participant"] == "pooled"]
    assert pooled["trials"].tolist() == [40] * 8  # the trial off the continuum is not here
    np.testing.assert_allclose(pooled["model_second"], np.clip(np.linspace(0, 1, 8), 0.01,
                                                               0.99))
    assert fits.loc[2, "threshold_lo"] <= 0.4 <= fits.loc[2, "threshold_hi"]
    with pytest.raises(InputError, match="no test trial with a response lies on a morph"):
        continuum(trials[trials["morph_level"].isna()], subjects, ("K", "L"), ("K", "L"))
    with pytest.raises(InputError, match="continuum ends"):
        continuum(trials, subjects, ("K", "Q"), ("K", "L"))
