"""Behaviour metrics by hand, and the per-subject analysis of a trial table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from toolkit.errors import InputError
from toolkit.inference.bayes import likelihoods, posteriors
from toolkit.inference.behaviour import (
    analyze,
    choice_probabilities,
    cohen_kappa,
    proportion_ci,
    prototype_evidence,
)


def test_clopper_pearson_interval():
    lo, hi = proportion_ci(0, 10)
    assert lo == 0 and hi == pytest.approx(1 - 0.025 ** (1 / 10), abs=1e-12)
    lo, hi = proportion_ci(10, 10)
    assert lo == pytest.approx(0.025 ** (1 / 10), abs=1e-12) and hi == 1
    lo, hi = proportion_ci(5, 10)
    assert (lo, hi) == pytest.approx((0.187086, 0.812914), abs=1e-6)
    # The defining property: each bound leaves 2.5% in its tail.
    lo, hi = proportion_ci(37, 80)
    assert stats.binom.sf(36, 80, lo) == pytest.approx(0.025, abs=1e-10)
    assert stats.binom.cdf(37, 80, hi) == pytest.approx(0.025, abs=1e-10)
    assert np.isnan(proportion_ci(0, 0)).all()
    with pytest.raises(InputError):
        proportion_ci(11, 10)


def test_cohen_kappa_hand_computed():
    human = [1, 1, 1, 1, 0, 0, 0, 0, 1, 1]
    model = [1, 1, 1, 0, 0, 0, 1, 1, 1, 0]
    # c_obs = 6/10; both 60% correct: c_exp = .6*.6 + .4*.4 = .52; (0.6-0.52)/0.48 = 1/6.
    assert cohen_kappa(human, model) == pytest.approx(1 / 6, abs=1e-12)
    assert cohen_kappa(human, human) == pytest.approx(1.0)
    assert cohen_kappa([1, 0, 1, 0], [0, 1, 0, 1]) == pytest.approx(-1.0)
    assert np.isnan(cohen_kappa([1, 1, 1], [1, 1, 1]))
    with pytest.raises(InputError):
        cohen_kappa([1, 0], [1])


def study(subjects=3, train=80, test=80, beta=2.0, lapse=0.05, random=False, seed=0):
    """A trial table in the experiment's format, from noisy Bayesian observers."""
    rng = np.random.default_rng(seed)
    n_img = 300
    category = np.where(np.arange(n_img) % 2 == 0, "K", "L")
    p = np.where((category == "K")[:, None], [0.8, 0.3, 0.6, 0.5], [0.25, 0.7, 0.4, 0.5])
    feats = rng.random((n_img, 4)) < p
    shas = [f"{i:064x}" for i in range(n_img)]
    rows = []
    for s in range(subjects):
        shown = rng.integers(0, n_img, train + test)
        truth = category[shown]
        lik = likelihoods(feats[shown[:train]], truth[:train], category_order=["K", "L"])
        prob = choice_probabilities(posteriors(lik, "exposure", feats[shown]).log_normalised,
                                    beta, lapse)[:, 0]
        if random:
            prob = np.full(train + test, 0.5)
        choice = np.where(rng.random(train + test) < prob, "K", "L").astype(object)
        for t in range(train + test):
            rows.append({"participant": f"p{s}", "session": 1, "block": t // 20,
                         "phase": "train" if t < train else "test", "trial": t,
                         "stimulus_id": f"e{shown[t]}", "category": truth[t],
                         "image": f"e{shown[t]}.png", "image_sha256": shas[shown[t]],
                         "key": "f", "choice": choice[t], "correct": int(choice[t] == truth[t]),
                         "rt": 0.7, "onset": 0.0, "frames": 30, "dropped_frames": 0})
    return pd.DataFrame(rows), dict(zip(shas, feats, strict=True))


def test_analysis_rows_match_metrics_computed_from_its_trials():
    table, feats = study()
    table.loc[(table["participant"] == "p1") & (table["phase"] == "test")
              & (table["trial"] == 100), "choice"] = np.nan  # no response
    result = analyze(table, feats, rng=0)
    subs = result.subjects
    assert subs["participant"].tolist() == ["p0", "p1", "p2", "pooled"]
    assert subs["level"].tolist() == ["subject"] * 3 + ["pooled"]
    assert subs.loc[1, "n_no_choice"] == 1 and subs.loc[3, "n_no_choice"] == 1
    trials = result.trials
    assert len(trials) == 3 * 80 and len(result.learning) == 3 * 80
    for i, who in enumerate(["p0", "p1", "p2"]):
        mine = trials[(trials["participant"] == who) & trials["responded"]]
        assert subs.loc[i, "n_choices"] == len(mine)
        assert subs.loc[i, "agreement"] == pytest.approx(mine["agree"].mean())
        assert subs.loc[i, "human_accuracy"] == pytest.approx(mine["human_correct"].mean())
        assert subs.loc[i, "model_accuracy"] == pytest.approx(mine["model_correct"].mean())
        assert subs.loc[i, "kappa"] == pytest.approx(
            cohen_kappa(mine["human_correct"], mine["model_correct"]))
        lo, hi = proportion_ci(int(mine["agree"].sum()), len(mine))
        assert (subs.loc[i, "agreement_lo"], subs.loc[i, "agreement_hi"]) == (lo, hi)
        # The model's p(F|C) is the subject's own: recompute from their training rows.
        rows = table[(table["participant"] == who) & (table["phase"] == "train")]
        lik = likelihoods(np.array([feats[s] for s in rows["image_sha256"]]),
                          rows["category"].to_numpy())
        assert result.likelihoods[who].present() == lik.present()
        post = posteriors(lik, "exposure", np.array([feats[s] for s in mine["image_sha256"]]))
        np.testing.assert_allclose(mine["posterior_K"], post.normalised[:, 0], rtol=1e-12)
        best = post.map_set()[np.arange(len(mine)), (mine["model_choice"] == "L").astype(int)]
        assert best.all()
    everyone = trials[trials["responded"]]
    assert subs.loc[3, "agreement"] == pytest.approx(everyone["agree"].mean())
    # Same seed, same result.
    assert analyze(table, feats, rng=0).subjects.equals(subs)


def test_a_bayesian_observer_beats_the_baselines_and_a_random_one_does_not():
    table, feats = study(subjects=2, train=100, test=300, beta=3.0, lapse=0.02)
    subs = analyze(table, feats, rng=0, learning=False).subjects
    assert (subs["aic_bayes"] < subs["aic_chance"]).all()
    assert subs.loc[2, "best_aic"] in ("bayes", "prototype")
    assert subs.loc[2, "beta_lo"] <= 3.0 <= subs.loc[2, "beta_hi"]
    table, feats = study(subjects=2, train=100, test=300, random=True, seed=4)
    subs = analyze(table, feats, rng=0, learning=False).subjects
    assert subs.loc[2, "best_bic"] == "chance"
    assert subs.loc[2, "beta_lo"] == 0.0


def test_prototype_evidence_is_distance_to_category_means():
    lik = likelihoods([[1, 0], [1, 1], [0, 0], [0, 1]], ["K", "K", "L", "L"])
    ev = prototype_evidence(lik, np.array([[1, 0]]))
    # Means: K (1, 0.5), L (0, 0.5).
    np.testing.assert_allclose(ev, [[-0.5, -np.sqrt(1.25)]])


def test_features_as_a_dataframe_and_numeric_labels():
    table, feats = study(subjects=1)
    table["category"] = table["category"].map({"K": 1, "L": 2})
    table["choice"] = table["choice"].map({"K": 1.0, "L": 2.0})  # as read from a CSV
    frame = pd.DataFrame.from_dict(feats, orient="index", columns=list("abcd"))
    result = analyze(table, frame, rng=0, learning=False)
    assert result.categories == ("1", "2")
    assert set(result.trials["choice"]) <= {"1", "2"}


def test_bad_tables_raise_one_line_errors():
    table, feats = study(subjects=2)
    cases = [
        (table.drop(columns="image_sha256"), feats, "lacks column 'image_sha256'"),
        (table.assign(choice=np.where(table["trial"] == 5, "M", table["choice"])), feats,
         "choice 'M' is not a category"),
        (table, dict(list(feats.items())[:10]), "no features for image"),
        (table[~((table["participant"] == "p1") & (table["phase"] == "train"))], feats,
         "participant p1 has 0 training"),
        (table.assign(category="K"), feats, "at least two categories"),
    ]
    for frame, features, text in cases:
        with pytest.raises(InputError) as exc:
            analyze(frame, features, learning=False, intervals=False)
        assert text in str(exc.value) and "\n" not in str(exc.value)
    # A participant who never saw L during training: p(F|L) undefined without smoothing.
    only_k = table[~((table["participant"] == "p0") & (table["phase"] == "train")
                     & (table["category"] == "L"))]
    with pytest.raises(InputError, match="participant p0: category 'L' has no training"):
        analyze(only_k, feats, learning=False, intervals=False)
    assert len(analyze(only_k, feats, alpha=1, learning=False, intervals=False).subjects) == 3
