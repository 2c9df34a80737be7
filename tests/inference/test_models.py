"""Rival observer models and their cross-validated comparison (toolkit.inference.models)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "analysis"))

import model_recovery

from toolkit.errors import InputError
from toolkit.inference.models import (
    MODELS,
    compare_models,
    diagnostic_items,
    exemplar_evidence,
    model_evidence,
    template_evidence,
)


def test_exemplar_evidence_is_the_log_summed_similarity():
    train = np.array([[1, 0], [1, 0], [0, 1]], dtype=bool)
    e = exemplar_evidence(train, [0, 0, 1], 3, np.array([[1, 0], [1, 1]], dtype=bool), 2.0)
    # [1, 0] is identical to both A exposures and differs from B's in both fragments.
    assert e[0, 0] == pytest.approx(math.log(2.0))
    assert e[0, 1] == pytest.approx(-2.0)
    # [1, 1] differs from every exposure in one fragment of two.
    assert e[1, 0] == pytest.approx(math.log(2.0) - 1.0)
    assert e[1, 1] == pytest.approx(-1.0)
    assert np.isneginf(e[:, 2]).all()  # a category never shown


def test_template_evidence_is_the_correlation_with_each_category_mean_image():
    rng = np.random.default_rng(3)
    train, test = rng.normal(size=(6, 20)), rng.normal(size=(4, 20))
    codes = np.array([0, 1, 0, 1, 1, 0])
    e = template_evidence(train, codes, 2, test)
    for c in range(2):
        mean = train[codes == c].mean(axis=0)
        expected = [np.corrcoef(t, mean)[0, 1] for t in test]
        np.testing.assert_allclose(e[:, c], expected, rtol=1e-12)


def test_model_evidence_names_what_is_wrong():
    f = np.zeros((2, 3), dtype=bool)
    with pytest.raises(InputError, match="unknown model 'gcm'; expected one of fragments"):
        model_evidence("gcm", f, [0, 1], f, 2)
    with pytest.raises(InputError, match="template model needs the pixels"):
        model_evidence("template", f, [0, 1], f, 2)


def test_diagnostic_items_take_the_items_the_models_disagree_on():
    agree = np.array([[3.0, 0.0], [0.0, 3.0], [1.0, 0.0], [0.0, 2.0]])
    other = agree.copy()
    other[1] = [3.0, 0.0]  # the only item on which the two models part
    picked = diagnostic_items({"a": agree, "b": other}, 3)
    assert picked[0] == 1
    assert len(set(picked.tolist())) == 3
    with pytest.raises(InputError, match="at least two"):
        diagnostic_items({"a": agree}, 1)
    with pytest.raises(InputError, match="5 items from 4 candidates"):
        diagnostic_items({"a": agree, "b": other}, 5)


def test_each_kind_of_simulated_observer_is_recognised():
    w = model_recovery.world(1, 2, 12, 3, 1.0)
    picked = {}
    for model in MODELS:
        best = []
        for p in range(5):
            trials, features, pixels, truth = model_recovery.simulate(
                model, p, w, 1, 40, 200, 1.0, diagnostic=True)
            assert truth["model"] == model
            best.append(compare_models(trials, features, pixels, priors="flat",
                                       alpha=1.0).loc[0, "best"])
        picked[model] = best.count(model)
    assert all(n >= 4 for n in picked.values()), picked


def test_a_choice_a_model_calls_impossible_scores_minus_infinity():
    rows = [{"participant": "P1", "phase": "train", "category": c, "choice": c,
             "image_sha256": c.lower()} for c in "ABAB"]
    # Image a always showed fragment 0 in A and never in B: exact p(F|C) calls B impossible.
    rows += [{"participant": "P1", "phase": "test", "category": "A",
              "choice": "B" if i == 7 else "A", "image_sha256": "a"} for i in range(10)]
    table = compare_models(pd.DataFrame(rows), {"a": [1, 0], "b": [0, 1]}, folds=5)
    assert table.loc[0, "n_test"] == 10
    # The fold holding the B choice was fitted on A choices only: no lapse, so p(B) = 0.
    assert np.isneginf(table.loc[0, "cv_loglik_fragments"])
    assert np.isfinite(table.loc[0, "cv_loglik_prototype"])
    assert table.loc[0, "best"] != "fragments"
    assert math.isnan(table.loc[0, "cv_loglik_template"])  # no pixels given


def test_too_few_responses_leave_a_participant_unscored():
    rows = [{"participant": "P1", "phase": "train", "category": c, "choice": c,
             "image_sha256": c} for c in "AB"]
    rows += [{"participant": "P1", "phase": "test", "category": "A", "choice": "A",
              "image_sha256": "A"}] * 3
    table = compare_models(pd.DataFrame(rows), {"A": [1], "B": [0]}, folds=5)
    assert table.loc[0, "best"] == "" and math.isnan(table.loc[0, "cv_loglik_fragments"])
    with pytest.raises(InputError, match="folds = 1; expected an integer >= 2"):
        compare_models(pd.DataFrame(rows), {"A": [1], "B": [0]}, folds=1)
    with pytest.raises(InputError, match="no features for image B"):
        compare_models(pd.DataFrame(rows), {"A": [1]})
