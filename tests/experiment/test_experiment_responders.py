"""Simulated observers: the Bayesian learner on the paper's worked example, softmax and
lapses, deterministic decisions, and the image features."""

from __future__ import annotations

import numpy as np
import pytest
from experiment_helpers import stimulus_set

from toolkit.experiment.config import Simulate
from toolkit.experiment.responders import (
    BayesianObserver,
    RandomObserver,
    image_features,
    make_observer,
    observer_features,
    xkeysym,
)
from toolkit.stimset.manifest import load_set


def trial(stimulus: str, category: str, block: int = 1, number: int = 1,
          phase: str = "training") -> dict:
    return {"stimulus": stimulus, "category": category, "block": block, "trial": number,
            "phase": phase}


def test_the_papers_worked_example():
    # Section 6.7: F over the six training images of L is [0, 0, 1, 0, 1, 0]
    # (p(F=1|L) = 0.33), and p(F=1|K) = 0.83; a new image has F = 1.
    features = {f"L{i}": np.array([v]) for i, v in enumerate([0, 0, 1, 0, 1, 0])}
    features.update({f"K{i}": np.array([v]) for i, v in enumerate([1, 1, 1, 0, 1, 1])})
    features["new"] = np.array([1])
    observer = BayesianObserver(("K", "L"), features, 0, Simulate(prior=0.0))
    for name in features:
        if name != "new":
            observer.learn(trial(name, name[0]))
    p1 = observer.likelihood()[:, 0]
    assert p1 == pytest.approx([5 / 6, 2 / 6])
    unnormalised = 0.5 * p1  # flat prior: 0.42 and 0.17 as in Section 6.8.2
    assert np.round(unnormalised, 2).tolist() == [0.42, 0.17]
    assert observer.posterior("new") == pytest.approx(unnormalised / unnormalised.sum())
    # test trials and unknown stimuli teach nothing
    observer.learn(trial("new", "L", phase="test"))
    assert observer.likelihood()[:, 0] == pytest.approx([5 / 6, 2 / 6])


def test_softmax_and_lapse():
    features = {"a": np.array([1, 0]), "b": np.array([0, 1])}
    learner = BayesianObserver(("K", "L"), features, 0, Simulate(beta=50.0, lapse=0.2))
    assert learner.probabilities(trial("a", "K")) == pytest.approx([0.5, 0.5])
    for _ in range(5):
        learner.learn(trial("a", "K"))
        learner.learn(trial("b", "L"))
    p = learner.probabilities(trial("a", "K"))
    assert p == pytest.approx([0.9, 0.1], abs=1e-6)  # lapse / 2 goes to each category
    flat = BayesianObserver(("K", "L"), features, 0, Simulate(beta=0.0, lapse=0.0))
    flat.present, flat.seen = learner.present, learner.seen
    assert flat.probabilities(trial("a", "K")) == pytest.approx([0.5, 0.5])
    assert learner.probabilities(trial("fragment:x", "")) == pytest.approx([0.5, 0.5])


def test_decisions_are_deterministic_per_trial():
    settings = Simulate(rt_s=0.5, rt_sd=0.3)
    one, two = RandomObserver(("K", "L"), 7, settings), RandomObserver(("K", "L"), 7, settings)
    trials = [trial(f"s{i}", "K", block=1 + i // 10, number=1 + i % 10) for i in range(200)]
    first = [one.decide(t) for t in trials]
    assert [two.decide(t) for t in reversed(trials)] == first[::-1]
    choices = [c for c, _ in first]
    assert 70 < choices.count("K") < 130
    rts = np.array([rt for _, rt in first])
    assert np.median(rts) == pytest.approx(0.5, rel=0.15) and rts.min() > 0
    other = RandomObserver(("K", "L"), 8, settings)
    assert [other.decide(t) for t in trials] != first


def test_observer_features_of_a_rendered_set(tmp_path_factory, tmp_path):
    stimset = load_set(stimulus_set(tmp_path_factory, tmp_path / "set"))
    features = observer_features(stimset, grid=4)
    assert set(features) == {s.id for s in stimset.stimuli}
    assert {v.shape for v in features.values()} == {(32,)}
    assert all(v.dtype == bool for v in features.values())
    # K objects are on the left of the picture and L on the right: coverage tells them apart
    left = [4 * r + c for r in range(4) for c in (0, 1)]
    for s in stimset.stimuli:
        on_left = features[s.id][left].sum()
        on_right = features[s.id][[i + 2 for i in left]].sum()
        assert (on_left > on_right) == (s.category == "K"), s.id
    observer = make_observer("bayes", stimset, 0, Simulate(beta=20.0, lapse=0.0))
    for s in stimset.select(role="train"):
        observer.learn(trial(s.id, s.category))
    for s in stimset.select(role="test"):
        post = observer.posterior(s.id)
        assert post[stimset.categories.index(s.category)] > 0.99


def test_image_features_on_a_drawn_image():
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[:4, :4] = 255
    coverage = np.zeros((8, 8), np.uint8)
    coverage[4:, 4:] = 255
    values = image_features(rgb, coverage, grid=2)
    assert values.tolist() == pytest.approx([0, 0, 0, 1, 1, 0, 0, 0])


def test_key_names_for_xdotool():
    assert [xkeysym(k) for k in ("f", "escape", "space", "left", "num_4", "7")] == [
        "f", "Escape", "space", "Left", "KP_4", "7"]
    with pytest.raises(ValueError, match="expected one of random, bayes"):
        make_observer("oracle", None, 0, Simulate())  # type: ignore[arg-type]
