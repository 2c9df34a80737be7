"""Exact per-subject Bayes: the seed's worked example, Fractions, smoothing, priors, zeros."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.inference.bayes import likelihoods, map_choice, posteriors

# The seed's Section 6.7: feature values of the six L training images, and K's (5 of 6).
L_VALUES = [0, 0, 1, 0, 1, 0]
K_VALUES = [1, 1, 1, 0, 1, 1]


def worked_example():
    features = np.array(K_VALUES + L_VALUES)[:, None]
    return likelihoods(features, ["K"] * 6 + ["L"] * 6)


def test_the_seeds_worked_example_exactly():
    lik = worked_example()
    assert lik.categories == ("K", "L")
    assert lik.p("L") == Fraction(2, 6)
    assert round(float(lik.p("L")), 2) == 0.33
    assert lik.p("L", value=0) == Fraction(4, 6)  # 0.67
    assert lik.p("K") == Fraction(5, 6)  # 0.83
    assert lik.p("K", value=0) == Fraction(1, 6)  # 0.17
    post = posteriors(lik, "flat", [[1]], exact=True)  # a new image with F = 1
    k, l_ = post.exact_unnormalised[0]
    assert (k, l_) == (Fraction(5, 12), Fraction(1, 6))
    assert (round(float(k), 2), round(float(l_), 2)) == (0.42, 0.17)
    np.testing.assert_allclose(post.unnormalised, [[5 / 12, 1 / 6]], rtol=1e-15)
    assert map_choice(post, rng=0).tolist() == ["K"]
    # Normalised: 5/12 / (5/12 + 2/12) = 5/7.
    assert post.exact_normalised[0] == (Fraction(5, 7), Fraction(2, 7))
    np.testing.assert_allclose(post.normalised, [[5 / 7, 2 / 7]], rtol=1e-15)
    # And for F = 0 the seed's numbers give L: 0.5 * 1/6 against 0.5 * 4/6.
    assert map_choice(posteriors(lik, "flat", [[0]]), rng=0).tolist() == ["L"]


def test_likelihoods_stay_exact_fractions():
    lik = likelihoods([[1, 0], [1, 1], [0, 1]], ["A", "A", "A"], category_order=["A"])
    assert lik.present() == ((Fraction(2, 3), Fraction(2, 3)),)
    assert all(type(p) is Fraction for row in lik.present() for p in row)
    np.testing.assert_array_equal(lik.counts, [[2, 2]])
    np.testing.assert_array_equal(lik.totals, [3])
    assert lik.as_float()[0, 0] == float(Fraction(2, 3))
    assert lik.absent_float()[0, 0] == float(Fraction(1, 3))
    table = lik.to_frame()
    assert table.columns.tolist() == ["category", "fragment", "n", "count", "p_present"]
    assert table["count"].tolist() == [2, 2]


def test_add_alpha_smoothing():
    features = np.array(K_VALUES + L_VALUES)[:, None]
    labels = ["K"] * 6 + ["L"] * 6
    assert likelihoods(features, labels, alpha=1).p("L") == Fraction(3, 8)  # (2+1)/(6+2)
    assert likelihoods(features, labels, alpha=0.5).p("L") == Fraction(5, 14)  # 2.5/7
    assert likelihoods(features, labels, alpha=Fraction(1, 3)).p("K") == Fraction(16, 20)
    # With smoothing a category never shown gets 1/2; without, it is an error.
    lik = likelihoods(features, labels, alpha=1, category_order=["K", "L", "M"])
    assert lik.p("M") == Fraction(1, 2)
    with pytest.raises(InputError, match="'M' has no training trials"):
        likelihoods(features, labels, category_order=["K", "L", "M"])
    with pytest.raises(InputError, match="alpha"):
        likelihoods(features, labels, alpha=-1)


def test_exposure_priors_are_category_frequencies():
    features = [[1], [1], [0], [1]]
    lik = likelihoods(features, ["K", "K", "K", "L"])
    assert lik.prior("exposure") == (Fraction(3, 4), Fraction(1, 4))
    assert lik.prior("flat") == (Fraction(1, 2), Fraction(1, 2))
    assert lik.prior({"K": 1, "L": 3}) == (Fraction(1, 4), Fraction(3, 4))
    post = posteriors(lik, "exposure", [[1]], exact=True)
    # p(K) p(F=1|K) = 3/4 * 2/3 = 1/2; p(L) p(F=1|L) = 1/4 * 1 = 1/4.
    assert post.exact_unnormalised[0] == (Fraction(1, 2), Fraction(1, 4))
    with pytest.raises(InputError, match="unknown category 'M'"):
        lik.prior({"K": 1, "L": 1, "M": 1})
    with pytest.raises(InputError, match="no weight for 'L'"):
        lik.prior({"K": 1})
    with pytest.raises(InputError, match="expected one of flat, exposure"):
        lik.prior("uniform")


def test_naive_bayes_over_several_fragments():
    features = [[1, 0], [1, 1], [0, 0], [0, 1], [1, 1], [0, 0]]
    lik = likelihoods(features, ["K", "K", "K", "L", "L", "L"])
    # K: p(F1=1) = 2/3, p(F2=1) = 1/3; L: p(F1=1) = 1/3, p(F2=1) = 2/3.
    post = posteriors(lik, "flat", [[1, 0], [0, 1], [1, 1]], exact=True)
    half = Fraction(1, 2)
    assert post.exact_unnormalised[0] == (half * Fraction(2, 3) * Fraction(2, 3),
                                          half * Fraction(1, 3) * Fraction(1, 3))
    assert post.exact_unnormalised[1] == (half * Fraction(1, 9), half * Fraction(4, 9))
    np.testing.assert_allclose(post.normalised[:2], [[0.8, 0.2], [0.2, 0.8]], rtol=1e-14)
    assert post.normalised[2, 0] == pytest.approx(0.5)  # a tie
    # One fragment at a time, as in the seed.
    single = posteriors(lik, "flat", [[1, 0]], fragments=[1], exact=True)
    assert single.fragments == (1,)
    assert single.exact_unnormalised[0] == (half * Fraction(2, 3), half * Fraction(1, 3))


def test_zero_likelihoods_are_exact_and_all_zero_is_flat():
    # F never present in L, always present in K.
    lik = likelihoods([[1, 0], [1, 1], [0, 0], [0, 1]], ["K", "K", "L", "L"])
    post = posteriors(lik, "flat", [[1, 1], [0, 1], [1, 0]], exact=True)
    assert post.exact_unnormalised[0] == (Fraction(1, 4), Fraction(0))
    assert post.log_unnormalised[0, 1] == -np.inf and post.normalised[0, 1] == 0.0
    assert post.exact_unnormalised[1] == (Fraction(0), Fraction(1, 4))
    assert not post.undefined[:2].any()
    assert map_choice(post, rng=0)[:2].tolist() == ["K", "L"]
    # F1 = 1 rules out L, F2 = 0 rules out nothing... now rule out both categories:
    lik2 = likelihoods([[1, 1], [1, 1], [0, 0], [0, 0]], ["K", "K", "L", "L"])
    both = posteriors(lik2, "flat", [[1, 0]], exact=True)
    assert both.exact_unnormalised[0] == (Fraction(0), Fraction(0))
    assert both.undefined.tolist() == [True]
    np.testing.assert_array_equal(both.normalised, [[0.5, 0.5]])
    assert both.exact_normalised[0] == (Fraction(1, 2), Fraction(1, 2))
    assert both.map_set().tolist() == [[True, True]]


def test_ties_are_broken_at_random_but_reproducibly():
    lik = likelihoods([[1], [0], [1], [0]], ["K", "K", "L", "L"])
    post = posteriors(lik, "flat", np.ones((400, 1), bool))
    assert post.map_set().all()
    picks = map_choice(post, rng=3)
    assert 150 < (picks == "K").sum() < 250
    np.testing.assert_array_equal(map_choice(post, rng=3), picks)


def test_more_than_two_categories():
    features = [[1], [1], [0], [0], [1], [0]]
    lik = likelihoods(features, ["A", "A", "B", "B", "C", "C"])
    post = posteriors(lik, "flat", [[1]], exact=True)
    third = Fraction(1, 3)
    assert post.exact_unnormalised[0] == (third, Fraction(0), third * Fraction(1, 2))
    assert map_choice(post, 0).tolist() == ["A"]


def test_bad_inputs_raise_one_line_errors():
    for call, text in [
        (lambda: likelihoods([[1], [0]], ["K"]), "1 categories for 2 trials"),
        (lambda: likelihoods([[1], [2]], ["K", "L"]), "bool or 0/1"),
        (lambda: likelihoods([[1], [0]], ["K", "X"], category_order=["K", "L"]),
         "unknown category 'X'"),
        (lambda: posteriors(worked_example(), "flat", [[1, 0]]), "2 fragments; expected 1"),
        (lambda: posteriors(worked_example(), "flat", [[1]], fragments=[3]), "fragments"),
        (lambda: worked_example().p("M"), "unknown category 'M'"),
    ]:
        with pytest.raises(InputError) as exc:
            call()
        assert text in str(exc.value) and "\n" not in str(exc.value)
