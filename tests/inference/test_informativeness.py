"""Mutual information, MI-maximising thresholds, greedy max-min selection, controls, candidates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.inference.informativeness import (
    best_threshold,
    best_thresholds,
    candidates,
    mutual_information,
    select_greedy,
    uninformative,
)


def h2(p: float) -> float:
    """Binary entropy in bits."""
    return 0.0 if p in (0, 1) else -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


def test_mutual_information_hand_computed():
    kkll = ["K", "K", "L", "L"]
    assert mutual_information([1, 1, 0, 0], kkll) == pytest.approx(1.0, abs=1e-15)
    assert mutual_information([1, 0, 1, 0], kkll) == pytest.approx(0.0, abs=1e-15)
    assert mutual_information([1, 1, 1, 1], kkll) == pytest.approx(0.0, abs=1e-15)
    # F = 1 in both K and one L: I = H(F) - H(F|C) = H(3/4) - (1/2) H(1/2).
    assert mutual_information([True, True, True, False], kkll) == pytest.approx(
        h2(0.75) - 0.5, abs=1e-12)
    # Three categories: H(2/3) - (1/3 + 1/3) * 1 bit.
    assert mutual_information([1, 0, 0, 1, 1, 1], list("AABBCC")) == pytest.approx(
        h2(2 / 3) - 2 / 3, abs=1e-12)


def test_best_threshold_is_the_mi_maximising_cut():
    t, mi = best_threshold([0.1, 0.2, 0.8, 0.9], ["L", "L", "K", "K"])
    assert t == pytest.approx(0.5) and mi == pytest.approx(1.0)
    # The cut between 0.3 and 0.6 separates all but one: best is there, not elsewhere.
    scores = [0.1, 0.3, 0.6, 0.7, 0.8, 0.2]
    labels = ["L", "L", "K", "K", "K", "K"]
    t, mi = best_threshold(scores, labels)
    assert t == pytest.approx(0.45)
    features = np.array(scores) >= t
    assert mi == pytest.approx(mutual_information(features, labels), abs=1e-12)
    # Brute force over every cut agrees.
    cuts = sorted(set(scores))
    assert mi == pytest.approx(max(mutual_information(np.array(scores) >= c, labels)
                                   for c in cuts), abs=1e-12)
    # All scores equal: nothing to cut.
    assert best_threshold([0.4, 0.4, 0.4], ["K", "L", "K"]) == (0.4, 0.0)


def planted(n: int = 80, m: int = 40, seed: int = 0):
    """Scores of m noise candidates, with candidate 17 planted to separate K from L."""
    rng = np.random.default_rng(seed)
    labels = np.array(["K", "L"] * (n // 2))
    scores = rng.uniform(0, 1, (n, m))
    scores[:, 17] = np.where(labels == "K", 0.7, 0.3) + rng.normal(0, 0.08, n)
    return scores, labels


def test_threshold_and_greedy_recover_a_planted_feature():
    scores, labels = planted()
    t, mi = best_thresholds(scores, labels)
    assert int(np.argmax(mi)) == 17
    assert 0.4 < t[17] < 0.6 and mi[17] > 0.8
    assert np.delete(mi, 17).max() < 0.35
    choice = select_greedy(scores, labels, 3)
    assert choice.indices[0] == 17
    assert choice.thresholds[0] == t[17] and choice.mi[0] == mi[17]
    assert len(set(choice.indices.tolist())) == 3


def test_greedy_prefers_complementary_over_redundant_fragments():
    n = 40
    labels = np.array(["K"] * n + ["L"] * n)
    a = np.zeros(2 * n, bool)
    a[:20] = True  # half the K images
    a_copy = a.copy()
    a_copy[19] = False  # nearly the same fragment
    a_copy[n] = True
    b = np.zeros(2 * n, bool)
    b[20:34] = True  # K images that A misses
    rng = np.random.default_rng(1)
    noise = rng.random((2 * n, 5)) < 0.5
    feats = np.column_stack([a, a_copy, b, noise])
    scores = np.where(feats, 0.9, 0.1) + rng.uniform(0, 0.01, feats.shape)
    _, mi = best_thresholds(scores, labels)
    assert mi[0] > mi[1] > mi[2]  # the copy alone is worth more than B alone...
    choice = select_greedy(scores, labels, 2)
    assert choice.indices.tolist() == [0, 2]  # ...but adds almost nothing given A
    # The gain it was chosen on is Ullman's: I(A, B; C) - I(A; C), counted by hand here.
    assert choice.gain[1] == pytest.approx(discrete_mi(a * 2 + b, labels) - mi[0], abs=1e-12)
    assert choice.gain[1] > 0.1


def discrete_mi(x: np.ndarray, labels: np.ndarray) -> float:
    """I(X; C) in bits for any discrete X, from the counts."""
    total = 0.0
    n = len(x)
    for v in set(x.tolist()):
        for c in set(labels.tolist()):
            joint = np.sum((x == v) & (labels == c)) / n
            if joint:
                total += joint * math.log2(joint / (np.mean(x == v) * np.mean(labels == c)))
    return total


def test_uninformative_controls_carry_no_information_and_match_sizes():
    scores, labels = planted(n=200, m=60, seed=3)
    sizes = [(12, 12) if j % 2 else (20, 20) for j in range(60)]
    sizes[17] = (12, 12)
    controls = uninformative(scores, labels, 4, matched_to=[17], sizes=sizes, rng=0,
                             max_mi=0.02)
    assert len(set(controls.indices.tolist())) == 4 and 17 not in controls.indices
    assert all(sizes[j] == (12, 12) for j in controls.indices)
    assert (controls.mi <= 0.02).all()
    for j, t, mi in zip(controls.indices, controls.thresholds, controls.mi, strict=True):
        assert mutual_information(scores[:, j] >= t, labels) == pytest.approx(mi, abs=1e-12)
    again = uninformative(scores, labels, 4, matched_to=[17], sizes=sizes, rng=0, max_mi=0.02)
    assert again.indices.tolist() == controls.indices.tolist()
    with pytest.raises(InputError, match="carry at most"):
        uninformative(scores, labels, 40, matched_to=[17], sizes=sizes, rng=0, max_mi=0.02)
    with pytest.raises(InputError, match="sizes"):
        uninformative(scores, labels, 1, matched_to=[17], sizes=sizes[:-1])


def blobs(n: int, seed: int):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:64, :64]
    images, masks = [], []
    for _ in range(n):
        mask = ((yy - 32) / 24.0) ** 2 + ((xx - 32) / 18.0) ** 2 < 1
        image = np.where(mask, rng.random((64, 64)), 0.5)
        image[5:15, 5:15] = 0.5  # flat
        images.append(image)
        masks.append(mask)
    return images, masks


def test_candidates_lie_inside_the_object_and_are_not_flat():
    images, masks = blobs(4, 0)
    images[0] = np.where(masks[0], 0.3, 0.5)  # one object with no texture at all
    frags = candidates(images, masks, [8, (6, 10)], 12, rng=7, sources=list("abcd"))
    assert len(frags) == 12 and len({(f.id, f.origin) for f in frags}) == 12
    assert [f.size for f in frags[:4]] == [(8, 8), (6, 10), (8, 8), (6, 10)]
    for f in frags:
        i = "abcd".index(f.source)
        (r, c), (h, w) = f.origin, f.size
        assert masks[i][r:r + h, c:c + w].all()
        assert f.pixels.std() >= 0.02
        assert i != 0  # the flat object gives no candidates
    again = candidates(images, masks, [8, (6, 10)], 12, rng=7, sources=list("abcd"))
    assert [f.id for f in again] == [f.id for f in frags]
    with pytest.raises(InputError, match="fits inside any object mask"):
        candidates(images, masks, [60], 1, rng=0)
    with pytest.raises(InputError, match="masks"):
        candidates(images, masks[:2], [8], 1, rng=0)
