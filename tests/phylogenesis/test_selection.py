"""Selecting objects so that a feature follows a target distribution (protocol 2.2)."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from scipy import stats

from toolkit.errors import InputError
from toolkit.phylogenesis.selection import (
    Selection,
    Target,
    bimodality_coefficient,
    cdf,
    density,
    ks_distance,
    match_exact,
    match_greedy,
    mid_dip,
    plot_distribution,
    quantile,
    resolve,
    select,
    shortfall,
    target_quantiles,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


@pytest.fixture
def pool() -> np.ndarray:
    return np.random.default_rng(20120).uniform(10.0, 20.0, 2000)


def _picked(pool: np.ndarray, n: int, target: Target) -> tuple[Selection, np.ndarray]:
    chosen = select(pool, n, target)
    return chosen, pool[chosen.indices]


def test_default_target_is_the_papers_bimodal_example(pool):
    chosen, x = _picked(pool, 200, Target.from_dict(tomllib.loads('kind = "bimodal"')))
    assert mid_dip(pool) == pytest.approx(1.0, abs=0.1)
    assert bimodality_coefficient(pool) == pytest.approx(5 / 9, abs=0.03)
    assert mid_dip(x) < 0.35
    assert bimodality_coefficient(x) > 5 / 9
    lo, hi = np.quantile(pool, [0.15, 0.85])
    assert chosen.target.modes == pytest.approx((lo, hi))
    # The two halves of the selection centre on the two modes.
    assert np.median(x[x < 15.0]) == pytest.approx(lo, abs=0.3)
    assert np.median(x[x > 15.0]) == pytest.approx(hi, abs=0.3)
    assert chosen.ok(0.03) and chosen.distance == pytest.approx(ks_distance(x, chosen.target))
    assert Target() == Target.from_dict({"kind": "bimodal"})


def test_normal_target_mean_and_sd_are_recovered(pool):
    target = Target.from_dict(tomllib.loads('kind = "normal"\nmean = 14.0\nsd = 1.5'))
    chosen, x = _picked(pool, 200, target)
    assert x.mean() == pytest.approx(14.0, rel=0.1)
    assert x.std(ddof=1) == pytest.approx(1.5, rel=0.1)
    assert stats.kstest(x, stats.norm(14.0, 1.5).cdf).pvalue > 0.5
    assert chosen.distance == pytest.approx(stats.kstest(x, stats.norm(14.0, 1.5).cdf).statistic)
    assert mid_dip(x) > 1.5  # peaked, not flat


def test_uniform_target_defaults_to_the_pool_range_and_honours_bounds(pool):
    chosen, x = _picked(pool, 300, Target(kind="uniform", low=12.0))
    assert chosen.target.low == 12.0 and chosen.target.high == pytest.approx(pool.max())
    assert x.min() >= 11.99
    assert stats.kstest(x, stats.uniform(12.0, pool.max() - 12.0).cdf).statistic < 0.02
    assert mid_dip(x) == pytest.approx(1.0, abs=0.15)
    whole = select(pool, 300, Target(kind="uniform")).target
    assert (whole.low, whole.high) == (pool.min(), pool.max())


def test_histogram_target_fills_each_bin_by_its_weight(pool):
    target = Target(kind="histogram", edges=(10.0, 12.0, 15.0, 20.0), weights=(1.0, 0.0, 3.0))
    _, x = _picked(pool, 200, target)
    counts, _ = np.histogram(x, bins=[10.0, 12.0, 15.0, 20.0])
    assert counts.tolist() == [50, 0, 150]
    inside = x[x > 15.0]
    assert stats.kstest(inside, stats.uniform(15.0, 5.0).cdf).statistic < 0.05


def test_indices_are_distinct_sorted_read_only_and_deterministic(pool):
    a = select(pool, 200, Target())
    b = select(pool.copy(), 200, Target())
    assert a.indices.dtype == np.int64 and a.indices.shape == (200,)
    assert np.all(np.diff(a.indices) > 0)
    assert np.array_equal(a.indices, b.indices) and a.distance == b.distance
    with pytest.raises(ValueError):
        a.indices[0] = 0


def test_ties_are_broken_by_position():
    values = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
    chosen = select(values, 2, Target(kind="histogram", edges=(0.5, 1.5, 2.5), weights=(1, 1)))
    assert chosen.indices.tolist() == [0, 3]


def test_a_pool_barely_larger_than_n_still_gives_distinct_best_picks():
    from itertools import combinations

    values = np.arange(12, dtype=np.float64)[::-1].copy()
    target = Target(kind="uniform", low=0.0, high=12.0)
    chosen = select(values, 10, target)
    wanted = target_quantiles(target, values, 10)  # 0.6, 1.8, ..., 11.4

    def cost(idx: tuple[int, ...]) -> float:
        return float(((np.sort(values[list(idx)]) - wanted) ** 2).sum())

    best = min(combinations(range(12), 10), key=cost)
    assert chosen.indices.tolist() == sorted(best)
    assert sorted(values[chosen.indices].tolist()) == [1, 2, 3, 4, 5, 7, 8, 9, 10, 11]
    everything = select(values, 12, Target())
    assert everything.indices.tolist() == list(range(12))


def test_exact_match_beats_greedy_where_candidates_are_scarce():
    ranked = np.array([0.0, 1.0, 1.1, 1.2, 5.0])
    wanted = np.array([1.0, 1.1, 1.2, 1.3])
    exact, greedy = match_exact(wanted, ranked), match_greedy(wanted, ranked)
    for picks in (exact, greedy):
        assert np.all(np.diff(picks) > 0) and picks.min() >= 0 and picks.max() < len(ranked)
    cost = {name: float(((ranked[p] - wanted) ** 2).sum())
            for name, p in (("exact", exact), ("greedy", greedy))}
    assert exact.tolist() == [0, 1, 2, 3]  # 0.0 for 1.0 costs less than 5.0 for 1.3
    assert cost["exact"] < cost["greedy"]


def test_select_matches_exactly_where_candidates_are_scarce():
    values = np.array([5.0, 1.2, 0.0, 1.1, 1.0])
    # Quantiles of uniform(0.95, 1.35) at (i + 0.5) / 4 are 1.0, 1.1, 1.2 and 1.3.
    chosen = select(values, 4, Target(kind="uniform", low=0.95, high=1.35))
    assert sorted(values[chosen.indices].tolist()) == [0.0, 1.0, 1.1, 1.2]


def test_large_problems_fall_back_to_the_greedy_match(pool, monkeypatch):
    import toolkit.phylogenesis.selection as selection

    exact = select(pool, 200, Target())
    monkeypatch.setattr(selection, "EXACT_CELLS", 0)
    greedy = select(pool, 200, Target())
    assert len(set(greedy.indices.tolist())) == 200 and np.all(np.diff(greedy.indices) > 0)
    assert greedy.distance == pytest.approx(exact.distance, abs=0.005)
    values = np.array([5.0, 1.2, 0.0, 1.1, 1.0])
    chosen = select(values, 4, Target(kind="uniform", low=0.95, high=1.35))
    assert sorted(values[chosen.indices].tolist()) == [1.0, 1.1, 1.2, 5.0]  # greedy's pick


def test_ks_distance_is_scipys_one_sample_statistic():
    rng = np.random.default_rng(11)
    t = Target(kind="normal", mean=0.0, sd=1.0)
    samples = (rng.normal(size=30), rng.normal(0.5, 1.0, 100), np.array([0.9]),
               rng.normal(-1, 2, 7))
    for x in samples:
        assert ks_distance(x, t) == pytest.approx(stats.kstest(x, "norm").statistic, abs=1e-12)
    u = Target(kind="uniform", low=0.0, high=1.0)
    assert ks_distance([0.9], u) == pytest.approx(0.9)
    assert ks_distance([0.1], u) == pytest.approx(0.9)


def test_exact_match_is_optimal_against_brute_force():
    from itertools import combinations

    rng = np.random.default_rng(3)
    for _ in range(20):
        ranked = np.sort(rng.normal(size=9))
        wanted = np.sort(rng.normal(size=4))
        best = min(((ranked[list(c)] - wanted) ** 2).sum() for c in combinations(range(9), 4))
        assert ((ranked[match_exact(wanted, ranked)] - wanted) ** 2).sum() == pytest.approx(best)


def test_greedy_match_is_as_good_on_a_dense_pool(pool):
    ranked = np.sort(pool)
    wanted = target_quantiles(Target(), pool, 200)
    exact, greedy = match_exact(wanted, ranked), match_greedy(wanted, ranked)
    assert len(set(greedy.tolist())) == 200
    t = resolve(Target(), pool)
    assert ks_distance(ranked[greedy], t) == pytest.approx(ks_distance(ranked[exact], t),
                                                           abs=0.005)


def test_shortfall_says_when_to_grow_more_candidates(pool):
    normal = Target(kind="normal", mean=15.0, sd=2.0)
    assert not shortfall(pool, 200, normal, tolerance=0.05)
    narrow = np.random.default_rng(1).uniform(14.5, 15.5, 2000)
    assert shortfall(narrow, 200, normal, tolerance=0.05)      # far too narrow
    assert shortfall(pool[:20], 200, normal, tolerance=0.05)   # far too small
    off = Target(kind="uniform", low=5.0, high=25.0)
    assert shortfall(pool, 200, off, tolerance=0.1)            # half the range is missing
    assert not shortfall(pool, 200, Target(), tolerance=0.05)  # the pool-derived default
    sparse = np.random.default_rng(2).uniform(10.0, 20.0, 210)
    assert select(sparse, 200, Target()).distance > select(pool, 200, Target()).distance
    assert shortfall(sparse, 200, Target(), tolerance=0.05)


def test_target_quantiles_follow_the_target(pool):
    q = target_quantiles(Target(kind="normal", mean=3.0, sd=2.0), pool, 4)
    assert q == pytest.approx(stats.norm(3.0, 2.0).ppf([0.125, 0.375, 0.625, 0.875]))
    q = target_quantiles(Target(kind="uniform", low=0.0, high=1.0), pool, 5)
    assert q == pytest.approx([0.1, 0.3, 0.5, 0.7, 0.9])
    q = target_quantiles(Target(), pool, 1000)
    assert np.all(np.diff(q) >= 0) and q.min() >= pool.min() and q.max() <= pool.max()


@pytest.mark.parametrize(
    "target",
    [
        Target(kind="normal", mean=1.0, sd=0.5, low=0.0, high=2.5),
        Target(kind="bimodal", modes=(-1.0, 2.0), sd=0.7),
        Target(kind="bimodal", modes=(-1.0, 2.0), sd=0.7, low=-1.5),
        Target(kind="histogram", edges=(0.0, 1.0, 3.0, 4.0), weights=(2.0, 0.0, 1.0)),
        Target(kind="uniform", low=-2.0, high=3.0),
    ],
)
def test_cdf_density_and_quantile_agree(target):
    p = np.linspace(0.005, 0.995, 199)
    x = quantile(target, p)
    assert cdf(target, x) == pytest.approx(p, abs=1e-9)
    grid = np.linspace(x[0] - 3, x[-1] + 3, 20001)
    integral = np.concatenate([[0.0], np.cumsum(np.diff(grid) * density(target, grid)[1:])])
    assert integral == pytest.approx(cdf(target, grid), abs=2e-3)


def test_truncated_normal_matches_scipy():
    t = Target(kind="normal", mean=1.0, sd=0.5, low=0.0, high=2.5)
    ref = stats.truncnorm((0.0 - 1.0) / 0.5, (2.5 - 1.0) / 0.5, loc=1.0, scale=0.5)
    x = np.linspace(-0.5, 3.0, 50)
    assert cdf(t, x) == pytest.approx(ref.cdf(x), abs=1e-12)
    assert density(t, x) == pytest.approx(ref.pdf(x), abs=1e-12)


def test_pool_derived_settings_are_recorded_and_round_trip(pool):
    resolved = resolve(Target(kind="normal"), pool)
    assert resolved.unset == ()
    assert resolved.mean == pytest.approx(pool.mean())
    assert resolved.sd == pytest.approx(pool.std(ddof=1))
    assert (resolved.low, resolved.high) == (pool.min(), pool.max())  # a pool-derived shape
    assert Target.from_dict(resolved.to_dict()) == resolved
    given = resolve(Target(kind="normal", mean=15.0), pool)
    assert math.isnan(given.low) and math.isnan(given.high)  # a given shape is not cut
    assert Target().to_dict() == {"kind": "bimodal"}
    assert Target.from_dict({"kind": "bimodal", "low": float("nan")}) == Target()
    assert len({Target(), Target.from_dict({}), Target(kind="uniform")}) == 2


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"kind": "trimodal"}, r"setting 'kind' = 'trimodal'; expected one of"),
        ({"kind": "histogram", "edges": [0.0, 2.0, 1.0], "weights": [1.0, 1.0]},
         r"setting 'edges' = \[0.0, 2.0, 1.0\]; expected strictly increasing"),
        ({"kind": "histogram", "edges": [0.0]}, r"setting 'edges' has 1 entries"),
        ({"kind": "histogram", "edges": [0.0, 1.0, 2.0], "weights": [1.0]},
         r"setting 'weights' has 1 entries; expected one per bin \(2 for 3 edges\)"),
        ({"kind": "histogram", "edges": [0.0, 1.0, 2.0], "weights": [1.0, -1.0]},
         r"setting 'weights' = \[1.0, -1.0\]; expected non-negative"),
        ({"kind": "histogram", "edges": [0.0, 1.0], "weights": [0.0]},
         r"setting 'weights' = \[0.0\]; expected non-negative weights, not all zero"),
        ({"kind": "uniform", "low": 2.0, "high": 1.0}, r"setting 'high' = 1.0 is not above"),
        ({"kind": "normal", "sd": 0.0}, r"setting 'sd' = 0.0; expected a standard deviation"),
        ({"kind": "normal", "mean": float("inf")}, r"setting 'mean' = inf; expected a finite"),
        ({"kind": "normal", "mean": "big"}, r"setting 'mean' = 'big'; expected a number"),
        ({"kind": "bimodal", "modes": [3.0, 1.0]}, r"setting 'modes' = \[3.0, 1.0\]; expected"),
        ({"kind": "bimodal", "modes": [1.0]}, r"setting 'modes' = \[1.0\]; expected two"),
        ({"kind": "uniform", "mean": 1.0}, r"setting 'mean' does not apply to kind 'uniform'"),
        ({"kind": "bimodal", "edges": [1.0, 2.0]}, r"setting 'edges' does not apply"),
        ({"kind": "normal", "spread": 1.0}, r"unknown setting 'spread'"),
    ],
)
def test_bad_targets_name_the_setting(data, message):
    with pytest.raises(InputError, match=message) as info:
        Target.from_dict(data)
    assert "\n" not in str(info.value)


def test_targets_built_in_python_are_checked_and_normalised():
    t = Target(kind="histogram", edges=[0, 1, 2], weights=[1, 3])  # type: ignore[arg-type]
    assert t.edges == (0.0, 1.0, 2.0) and t.weights == (1.0, 3.0)
    assert all(isinstance(v, float) for v in (*t.edges, *t.weights))
    assert hash(t) == hash(Target(kind="histogram", edges=(0.0, 1.0, 2.0), weights=(1.0, 3.0)))
    with pytest.raises(InputError, match=r"setting 'edges' = 3\.0; expected a list of numbers"):
        Target(kind="histogram", edges=3.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"setting 'modes\[1\]' = True; expected a number"):
        Target(modes=(1.0, True))
    with pytest.raises(InputError, match="setting 'low' = True; expected a number"):
        Target(low=True)


def test_targets_the_pool_cannot_resolve(pool):
    with pytest.raises(InputError, match=r"setting 'high' = 12\.0 is not above 'low' = 25\.0"):
        resolve(Target(kind="uniform", low=25.0), pool.clip(max=12.0))  # high: the pool's max
    with pytest.raises(InputError, match="setting 'sd' is unset"):
        resolve(Target(kind="normal"), np.array([3.0]))
    with pytest.raises(InputError, match="setting 'modes' is unset"):
        resolve(Target(), np.ones(50))
    with pytest.raises(InputError, match="no probability between"):
        resolve(Target(kind="normal", mean=0.0, sd=1.0, low=50.0), pool)
    with pytest.raises(InputError, match="are unset; call resolve"):
        cdf(Target(), np.zeros(3))


def test_bad_selection_requests(pool):
    with pytest.raises(InputError, match="cannot select 2001 of 2000 candidates"):
        select(pool, 2001, Target())
    with pytest.raises(InputError, match="n = 0; expected"):
        select(pool, 0, Target())
    with pytest.raises(InputError, match="contain NaN"):
        select(np.array([1.0, np.nan, 2.0]), 1, Target())
    with pytest.raises(InputError, match="expected a non-empty 1-D array"):
        select(pool.reshape(2, -1), 1, Target())
    with pytest.raises(InputError, match="tolerance = 0"):
        shortfall(pool, 10, Target(), tolerance=0)


def test_bimodality_coefficient_matches_its_definition():
    rng = np.random.default_rng(5)
    for x in (rng.normal(size=40), rng.exponential(size=200), rng.uniform(size=1000)):
        k = len(x)
        g1, g2 = stats.skew(x, bias=False), stats.kurtosis(x, bias=False)
        sarle = (g1**2 + 1) / (g2 + 3 * (k - 1) ** 2 / ((k - 2) * (k - 3)))
        assert bimodality_coefficient(x) == pytest.approx(sarle, rel=1e-10)
    assert bimodality_coefficient(rng.normal(size=20000)) == pytest.approx(1 / 3, abs=0.02)
    two_peaks = np.concatenate([rng.normal(-3, 1, 500), rng.normal(3, 1, 500)])
    assert bimodality_coefficient(two_peaks) > 0.7
    with pytest.raises(InputError, match="at least 4 values"):
        bimodality_coefficient([1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="no spread"):
        bimodality_coefficient(np.full(10, 2.0))


def test_mid_dip_compares_the_middle_third_with_the_outer_thirds():
    assert mid_dip([0.0, 0.5, 1.0]) == pytest.approx(1.0)
    assert mid_dip([0.0, 0.1, 0.9, 1.0]) == 0.0
    assert mid_dip([0.0, 0.4, 0.5, 0.6, 1.0]) == pytest.approx(3.0)
    with pytest.raises(InputError, match="no spread"):
        mid_dip([1.0, 1.0])


def test_plot_distribution_writes_a_png(pool, tmp_path):
    chosen = select(pool, 200, Target())
    out = plot_distribution(pool, pool[chosen.indices], "size", tmp_path / "size.png",
                            target=Target())
    assert out == tmp_path / "size.png"
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 10_000
    bare = plot_distribution(pool, pool[:10], "volume", tmp_path / "bare.png")
    assert bare.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare.png", "size.png"]  # no temp
    with pytest.raises(InputError, match="does not exist"):
        plot_distribution(pool, pool, "size", tmp_path / "missing" / "x.png")
