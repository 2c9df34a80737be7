"""The trial-by-trial ideal learner predicts each trial from the exposures before it only."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.inference.bayes import learning_curve, likelihoods, posteriors


def sequence(n: int = 60, seed: int = 0):
    rng = np.random.default_rng(seed)
    labels = np.where(rng.random(n) < 0.5, "K", "L")
    p = np.where((labels == "K")[:, None], [0.8, 0.3, 0.6], [0.2, 0.6, 0.5])
    return rng.random((n, 3)) < p, labels


def test_each_prediction_equals_bayes_on_the_earlier_trials():
    feats, labels = sequence()
    curve = learning_curve(feats, labels, priors="exposure", alpha=1, rng=0)
    assert len(curve) == len(labels)
    for t in range(len(labels)):
        if t == 0:
            assert curve["p_true"][0] == pytest.approx(0.5)
            continue
        lik = likelihoods(feats[:t], labels[:t], alpha=1, category_order=["K", "L"])
        if lik.totals.min() == 0:
            continue  # the exposure prior is 0 for an unseen category; checked below
        post = posteriors(lik, "exposure", feats[t])
        true = ["K", "L"].index(labels[t])
        assert curve["p_true"][t] == pytest.approx(post.normalised[0, true], abs=1e-12)
    np.testing.assert_array_equal(curve["exposures"], np.arange(len(labels)))


def test_later_trials_cannot_change_earlier_predictions():
    feats, labels = sequence(40, 1)
    curve = learning_curve(feats, labels, rng=0)
    changed = feats.copy()
    changed[26:] = ~changed[26:]
    other = labels.copy()
    other[26:] = np.where(other[26:] == "K", "L", "K")
    later = learning_curve(changed, other, rng=0)
    assert curve[:26].equals(later[:26])
    assert not curve["p_true"][26:].equals(later["p_true"][26:])
    # A trial's own label is not used to predict it: its choice stays, p_true flips.
    relabelled = labels.copy()
    relabelled[26] = "K" if labels[26] == "L" else "L"
    own = learning_curve(feats, relabelled, rng=0)
    assert own["choice"][26] == curve["choice"][26]
    assert own["p_true"][26] == pytest.approx(1 - curve["p_true"][26], abs=1e-12)


def test_the_learner_knows_nothing_before_seeing_every_category():
    feats = np.array([[1], [1], [0], [1], [0]])
    labels = ["K", "K", "L", "K", "L"]
    curve = learning_curve(feats, labels, rng=0)
    assert curve["defined"].tolist() == [False, False, False, True, True]
    assert curve["expected_correct"][:3].tolist() == [0.5, 0.5, 0.5]
    # Trial 3: K seen with F=1 twice, L with F=0 once; F=1 -> p(F=1|L) = 0: K surely.
    assert curve["p_true"][3] == 1.0 and curve["choice"][3] == "K"
    assert curve["correct"][3] == 1


def test_test_trials_are_predicted_but_not_learned_from():
    feats = np.array([[1], [0], [1], [1], [1]])
    labels = ["K", "L", "L", "L", "K"]
    test = [False, False, True, True, False]
    curve = learning_curve(feats, labels, test, rng=0)
    assert curve["exposures"].tolist() == [0, 1, 2, 2, 2]
    assert curve["test"].tolist() == test
    # Only trials 0 and 1 taught anything: F=1 means K on trials 2-4 alike.
    assert curve["choice"][2:].tolist() == ["K", "K", "K"]
    assert curve["correct"].tolist()[2:] == [0, 0, 1]
    with pytest.raises(InputError, match="test mask"):
        learning_curve(feats, labels, [True, False])


def test_accuracy_rises_with_exposure():
    feats, labels = sequence(600, 2)
    curve = learning_curve(feats, labels, rng=0)
    early = curve["expected_correct"][:20].mean()
    late = curve["expected_correct"][300:].mean()
    assert late > 0.75 and late > early
