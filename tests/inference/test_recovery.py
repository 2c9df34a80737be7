"""The analysis recovers the beta and lapse of the toolkit's own simulated observer."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "analysis"))

from recovery import simulate

from toolkit.inference.behaviour import analyze


def test_fitted_intervals_cover_the_observers_own_beta_and_lapse():
    inside = {"beta": [], "lapse": []}
    errors = []
    for p in range(30):
        trials, features, truth = simulate(p, seed=7, fragments=8, train=40, test=100,
                                           prior=1.0)
        row = analyze(trials, features, priors="flat", alpha=1.0, train_phase="training",
                      test_phase="test", learning=False).subjects.iloc[0]
        for name in inside:
            inside[name].append(row[f"{name}_lo"] <= truth[f"true_{name}"] <= row[f"{name}_hi"])
        errors.append(abs(np.log(row["beta"] / truth["true_beta"])))
    assert np.mean(inside["beta"]) >= 0.85 and np.mean(inside["lapse"]) >= 0.85
    assert np.median(errors) < np.log(1.5)  # beta within a factor 1.5 for most



def test_the_sidecars_say_who_answered(tmp_path):
    import json
    import math

    from toolkit.inference.study import observers

    bayes = {"kind": "bayes", "settings": {"beta": 2.5, "lapse": 0.05, "prior": 1.0}}
    sessions = {"P01_session1": [{"responder": {"kind": "keyboard"}}],
                "S01_session1": [{"responder": bayes}, {"responder": bayes}],
                "S02_session1": [{"responder": bayes}],
                "S02_session2": [{"responder": {**bayes, "settings": {"beta": 4.0}}}]}
    for name, parts in sessions.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(
            {"format": "embryo-session/1", "participant": name.split("_")[0],
             "parts": parts}))
    who = observers(tmp_path).set_index("participant")
    assert who.loc["P01", "observer"] == "person" and math.isnan(who.loc["P01", "true_beta"])
    assert who.loc["S01", "observer"] == "simulated bayes" and who.loc["S01", "true_beta"] == 2.5
    assert who.loc["S02", "observer"] == "mixed"  # two sessions by different observers


@pytest.mark.parametrize("rt_entropy", [0.0, 0.8])
def test_response_times_follow_uncertainty_when_the_observer_makes_them(rt_entropy):
    """Observers slower by ``rt_entropy`` log seconds per bit of their posterior entropy:
    the analysis, sharing their model, recovers that slope (and none when there is none)."""
    from toolkit.inference.behaviour import rt_uncertainty

    trials, features, _ = simulate(0, seed=3, fragments=8, train=40, test=150, prior=1.0,
                                   rt_entropy=rt_entropy)
    result = analyze(trials, features, priors="flat", alpha=1.0, train_phase="training",
                     test_phase="test", learning=False, intervals=False)
    fits = rt_uncertainty(result.trials).set_index("participant")
    row = fits.loc["S000"]
    assert row["n"] == 300 and row["slope_lo"] <= rt_entropy <= row["slope_hi"]
    if rt_entropy:
        assert row["slope_lo"] > 0 and row["spearman_p"] < 0.001
