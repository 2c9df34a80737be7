"""Selecting the members of a category so that a feature follows a target distribution.

Protocol 2.2 of Hauffen et al. (2012): "The objects within a given category can be further
selected so as to achieve a given distribution of features. For instance, one can selectively
eliminate mid-sized objects from a given category in order to generate a bimodal distribution
of object size." Given the feature values of a pool of candidates (see
:mod:`toolkit.phylogenesis.features`), :func:`select` picks ``n`` distinct candidates whose
values follow a :class:`Target`, without randomness: the ``n`` quantiles of the target at
``(i + 0.5) / n`` are matched, in sorted order, to a sorted subset of the candidates so that
the summed squared differences are smallest (dynamic programming; for 1-D values an optimal
assignment never crosses, so nothing is lost by keeping the order). The result's
Kolmogorov-Smirnov distance to the target says how well it worked, and :func:`shortfall` tells
a caller when the pool cannot do it, so that it grows more candidates.

Four targets as a recipe (TOML) gives them, one per paragraph::

    kind = "bimodal"                      # the paper's example: no mid-sized objects

    kind = "normal"                       # mean and sd in feature units
    mean = 2.5
    sd = 0.2

    kind = "uniform"                      # low/high; each defaults to the pool's min/max
    low = 2.0

    kind = "histogram"                    # share of the selection in each bin
    edges = [1.0, 2.0, 3.0, 4.0]
    weights = [1.0, 0.0, 1.0]

Settings left out are *unset* (NaN, or an empty list): those a kind needs are then derived
from the candidate pool by :func:`resolve`, whose result records the values actually used.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields, replace
from itertools import pairwise
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike
from scipy.special import ndtr, ndtri

from toolkit.errors import InputError
from toolkit.params import Params, choice

KINDS: tuple[str, ...] = ("uniform", "normal", "bimodal", "histogram")
"""The shapes a :class:`Target` can have."""

USES: dict[str, tuple[str, ...]] = {
    "uniform": ("low", "high"),
    "normal": ("mean", "sd", "low", "high"),
    "bimodal": ("modes", "sd", "low", "high"),
    "histogram": ("edges", "weights"),
}
"""The settings each kind reads; setting any other one is an error (it would be ignored)."""

MODE_QUANTILES: tuple[float, float] = (0.15, 0.85)
"""Where a bimodal target's modes default to: these quantiles of the candidate pool."""

MODE_SD_FRACTION = 1.0 / 6.0
"""A bimodal target's default ``sd``: this fraction of the distance between its modes (the
density between the modes then falls to about 2 % of the peaks)."""

EXACT_CELLS = 20_000_000
"""Largest ``n * (pool - n + 1)`` matched by exact dynamic programming (8 bytes a cell);
larger problems use a greedy order-keeping match, which is as good when the pool is dense."""

_FLOAT_SETTINGS = ("low", "high", "mean", "sd")
_TUPLE_SETTINGS = ("modes", "edges", "weights")


class TargetError(InputError):
    """A target distribution that is malformed, inconsistent, or cannot be derived."""


def _is_unset(value: Any) -> bool:
    if isinstance(value, (tuple, list)):
        return len(value) == 0
    return isinstance(value, float) and math.isnan(value)


@dataclass(frozen=True)
class Target(Params):
    """The distribution a feature should follow in the selected objects.

    ``uniform``
        Flat on ``[low, high]``; each bound defaults to the pool's minimum or maximum.
    ``normal``
        Gaussian with ``mean`` and ``sd`` (feature units; default: the pool's mean and sample
        standard deviation), truncated to ``[low, high]``.
    ``bimodal``
        Equal mixture of two Gaussians at ``modes`` (default: the pool's 15th and 85th
        percentiles), each with standard deviation ``sd`` (default: a sixth of the distance
        between the modes), truncated to ``[low, high]``. With no settings at all this is the
        paper's example: the mid-sized objects are left out.
    ``histogram``
        Piecewise flat: bin ``k`` spans ``edges[k]`` to ``edges[k + 1]`` and holds a share of
        the selection proportional to ``weights[k]``.

    Unset bounds of a normal or bimodal target are the pool's minimum and maximum when its
    shape (mean and sd; modes and sd) is wholly derived from the pool, so that a larger pool
    can always reach it; once any of those is given they are unbounded, so that a pool too
    narrow for the target shows as a large distance instead of being silently cut to fit.

    Unset settings are NaN (floats) or empty (lists): leave them out of a recipe. Setting one
    a kind does not use is an error, so a misplaced setting is never silently ignored.
    """

    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = TargetError

    kind: str = choice("bimodal", KINDS, "shape of the target distribution")
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    sd: float = math.nan
    modes: tuple[float, ...] = ()
    edges: tuple[float, ...] = ()
    weights: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in _FLOAT_SETTINGS:
            object.__setattr__(self, name, _setting_number(name, getattr(self, name)))
        for name in _TUPLE_SETTINGS:
            value = getattr(self, name)
            if not isinstance(value, (tuple, list)):
                raise TargetError(f"setting '{name}' = {value!r}; expected a list of numbers")
            numbers = tuple(_setting_number(f"{name}[{i}]", v) for i, v in enumerate(value))
            if any(math.isnan(v) for v in numbers):
                raise TargetError(f"setting '{name}' = {list(numbers)!r}; expected finite "
                                  "numbers")
            object.__setattr__(self, name, numbers)
        uses = USES[self.kind]
        for name in (*_FLOAT_SETTINGS, *_TUPLE_SETTINGS):
            if name not in uses and not _is_unset(getattr(self, name)):
                raise TargetError(f"setting '{name}' does not apply to kind '{self.kind}'; it "
                                  f"uses {', '.join(uses)}")
        self._check_consistent()

    def _check_consistent(self) -> None:
        if not math.isnan(self.sd) and self.sd <= 0:
            raise TargetError(f"setting 'sd' = {self.sd!r}; expected a standard deviation > 0")
        if not (math.isnan(self.low) or math.isnan(self.high)) and self.high <= self.low:
            raise TargetError(f"setting 'high' = {self.high!r} is not above 'low' = "
                              f"{self.low!r}; expected low < high")
        if self.modes and (len(self.modes) != 2 or self.modes[1] <= self.modes[0]):
            raise TargetError(f"setting 'modes' = {list(self.modes)!r}; expected two "
                              "increasing values (or none: the pool's 15th and 85th "
                              "percentiles)")
        if self.kind == "histogram":
            _check_histogram(self.edges, self.weights)

    @property
    def unset(self) -> tuple[str, ...]:
        """Settings this kind derives from the pool that are still unset (none once the
        target has been through :func:`resolve`)."""
        derived = {"uniform": ("low", "high"), "normal": ("mean", "sd"),
                   "bimodal": ("modes", "sd"), "histogram": ()}[self.kind]
        return tuple(name for name in derived if _is_unset(getattr(self, name)))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the settings that are set (unset ones are left out, so the dict is
        valid JSON and :meth:`from_dict` gives the same target back)."""
        return {name: value for name, value in super().to_dict().items()
                if not _is_unset(value)}

    def _key(self) -> tuple[Any, ...]:
        # NaN marks "unset", and NaN != NaN: compare with None in its place.
        return tuple(None if _is_unset(getattr(self, f.name)) else getattr(self, f.name)
                     for f in fields(self))

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Target) and type(other) is type(self)
                and self._key() == other._key())

    def __hash__(self) -> int:
        return hash(self._key())


def _setting_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TargetError(f"setting '{name}' = {value!r}; expected a number")
    if math.isinf(value):
        raise TargetError(f"setting '{name}' = {value!r}; expected a finite number (leave a "
                          "setting out to leave it unset)")
    return float(value)


def _check_histogram(edges: tuple[float, ...], weights: tuple[float, ...]) -> None:
    if len(edges) < 2:
        raise TargetError(f"setting 'edges' has {len(edges)} entries; kind 'histogram' needs "
                          "at least 2 bin edges")
    if any(b <= a for a, b in pairwise(edges)):
        raise TargetError(f"setting 'edges' = {list(edges)!r}; expected strictly increasing "
                          "bin edges")
    if len(weights) != len(edges) - 1:
        raise TargetError(f"setting 'weights' has {len(weights)} entries; expected one per bin "
                          f"({len(edges) - 1} for {len(edges)} edges)")
    if any(w < 0 for w in weights) or not sum(weights) > 0:
        raise TargetError(f"setting 'weights' = {list(weights)!r}; expected non-negative "
                          "weights, not all zero")


# -- the target distribution ------------------------------------------------------------------


def resolve(target: Target, pool: ArrayLike) -> Target:
    """The target with every setting its kind derives from the pool filled in.

    Parameters
    ----------
    target : Target
        The target as given (some settings may be unset).
    pool : (m,) array_like of float
        Feature values of the candidate pool.

    Returns
    -------
    Target
        A target with empty :attr:`Target.unset`.

    Raises
    ------
    TargetError
        A derived setting cannot be had: the pool is too small or has no spread, or a bound
        taken from the pool is not beyond the one given.
    """
    values = _values(pool, "pool")
    changes: dict[str, Any] = {}
    unset = target.unset
    if target.kind == "normal":
        if "mean" in unset:
            changes["mean"] = float(values.mean())
        if "sd" in unset:
            sd = float(values.std(ddof=1)) if len(values) > 1 else 0.0
            if not sd > 0:
                raise TargetError(f"setting 'sd' is unset and the pool of {len(values)} has no "
                                  "spread to take it from; give sd")
            changes["sd"] = sd
    elif target.kind == "bimodal":
        modes = target.modes
        if not modes:
            modes = tuple(float(q) for q in np.quantile(values, MODE_QUANTILES))
            if modes[1] <= modes[0]:
                raise TargetError("setting 'modes' is unset and the pool has no spread between "
                                  "its 15th and 85th percentiles to place them; give modes")
            changes["modes"] = modes
        if "sd" in unset:
            changes["sd"] = (modes[1] - modes[0]) * MODE_SD_FRACTION
    # A shape taken wholly from the pool is kept within the pool's range, so that a larger
    # pool can always reach it; a shape that was given is not cut to fit the pool.
    shape = {"uniform": (), "normal": ("mean", "sd"), "bimodal": ("modes", "sd"),
             "histogram": None}[target.kind]
    if shape is not None and all(name in unset for name in shape):
        low = float(values.min()) if math.isnan(target.low) else target.low
        high = float(values.max()) if math.isnan(target.high) else target.high
        if high <= low:
            raise TargetError(f"setting 'high' = {high!r} is not above 'low' = {low!r} (unset "
                              "bounds are the pool's minimum and maximum); expected low < high")
        changes.update(low=low, high=high)
    resolved = replace(target, **changes) if changes else target
    if resolved.kind in ("normal", "bimodal") and not _mass(resolved) > 1e-9:
        raise TargetError(f"target '{resolved.kind}' has no probability between 'low' = "
                          f"{resolved.low!r} and 'high' = {resolved.high!r}")
    return resolved


def _require_resolved(target: Target) -> None:
    if target.unset:
        raise TargetError(f"target settings {', '.join(target.unset)} are unset; call "
                          "resolve(target, pool) first")


def _bounds(target: Target) -> tuple[float, float]:
    """Support of a resolved normal or bimodal target (infinite where no bound is set)."""
    low = -math.inf if math.isnan(target.low) else target.low
    high = math.inf if math.isnan(target.high) else target.high
    return low, high


def _base_cdf(target: Target, x: np.ndarray) -> np.ndarray:
    """Untruncated CDF of a resolved normal or bimodal target."""
    if target.kind == "normal":
        return ndtr((x - target.mean) / target.sd)
    return 0.5 * (ndtr((x - target.modes[0]) / target.sd)
                  + ndtr((x - target.modes[1]) / target.sd))


def _mass(target: Target) -> float:
    low, high = _bounds(target)
    ends = _base_cdf(target, np.array([low, high]))
    return float(ends[1] - ends[0])


def cdf(target: Target, x: ArrayLike) -> np.ndarray:
    """Cumulative distribution function of a resolved target.

    Parameters
    ----------
    target : Target
        A target with no unset settings (see :func:`resolve`).
    x : (k,) array_like of float
        Feature values.

    Returns
    -------
    (k,) float64 array
        ``P(X <= x)``, in [0, 1].
    """
    _require_resolved(target)
    x = np.asarray(x, dtype=np.float64)
    if target.kind == "uniform":
        return np.clip((x - target.low) / (target.high - target.low), 0.0, 1.0)
    if target.kind == "histogram":
        return np.interp(x, target.edges, _cumulative(target.weights))
    low, _ = _bounds(target)
    start = _base_cdf(target, np.array(low))
    return np.clip((_base_cdf(target, x) - start) / _mass(target), 0.0, 1.0)


def density(target: Target, x: ArrayLike) -> np.ndarray:
    """Probability density of a resolved target.

    Parameters
    ----------
    target : Target
        A target with no unset settings (see :func:`resolve`).
    x : (k,) array_like of float
        Feature values.

    Returns
    -------
    (k,) float64 array
        Density per feature unit (0 outside the support).
    """
    _require_resolved(target)
    x = np.asarray(x, dtype=np.float64)
    if target.kind == "uniform":
        inside = (x >= target.low) & (x <= target.high)
        return np.where(inside, 1.0 / (target.high - target.low), 0.0)
    if target.kind == "histogram":
        edges = np.asarray(target.edges)
        heights = np.asarray(target.weights) / np.sum(target.weights) / np.diff(edges)
        k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(heights) - 1)
        return np.where((x >= edges[0]) & (x <= edges[-1]), heights[k], 0.0)
    centres = (target.mean,) if target.kind == "normal" else target.modes
    z = (x[..., None] - np.asarray(centres)) / target.sd
    base = np.exp(-0.5 * z**2).mean(axis=-1) / (target.sd * math.sqrt(2.0 * math.pi))
    low, high = _bounds(target)
    return np.where((x >= low) & (x <= high), base / _mass(target), 0.0)


def quantile(target: Target, q: ArrayLike) -> np.ndarray:
    """Quantile function (inverse CDF) of a resolved target.

    Parameters
    ----------
    target : Target
        A target with no unset settings (see :func:`resolve`).
    q : (k,) array_like of float
        Probabilities in (0, 1).

    Returns
    -------
    (k,) float64 array
        Feature values, non-decreasing in ``q``.
    """
    _require_resolved(target)
    q = np.asarray(q, dtype=np.float64)
    if target.kind == "uniform":
        return target.low + q * (target.high - target.low)
    if target.kind == "histogram":
        return _histogram_quantile(target, q)
    low, high = _bounds(target)
    start = float(_base_cdf(target, np.array(low)))
    p = start + q * _mass(target)
    if target.kind == "normal":
        return np.clip(target.mean + target.sd * ndtri(p), low, high)
    # No closed form for the mixture: bisect its (monotone) CDF, all quantiles at once.
    lo = np.full_like(q, max(low, target.modes[0] - 40.0 * target.sd))
    hi = np.full_like(q, min(high, target.modes[1] + 40.0 * target.sd))
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        below = _base_cdf(target, mid) < p
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _cumulative(weights: tuple[float, ...]) -> np.ndarray:
    w = np.asarray(weights, dtype=np.float64)
    return np.concatenate([[0.0], np.cumsum(w) / w.sum()])


def _histogram_quantile(target: Target, q: np.ndarray) -> np.ndarray:
    edges = np.asarray(target.edges)
    cum = _cumulative(target.weights)
    # side="right" puts q in a bin with cum[k] <= q < cum[k + 1]: never an empty bin.
    k = np.clip(np.searchsorted(cum, q, side="right") - 1, 0, len(edges) - 2)
    share = cum[k + 1] - cum[k]
    frac = np.divide(q - cum[k], share, out=np.zeros_like(q), where=share > 0)
    return edges[k] + np.clip(frac, 0.0, 1.0) * (edges[k + 1] - edges[k])


def target_quantiles(target: Target, pool: ArrayLike, n: int) -> np.ndarray:
    """The ``n`` values a perfect selection would have: target quantiles at ``(i + 0.5) / n``.

    Parameters
    ----------
    target : Target
        The target; unset settings are derived from ``pool``.
    pool : (m,) array_like of float
        Feature values of the candidate pool.
    n : int
        How many values.

    Returns
    -------
    (n,) float64 array
        Non-decreasing.
    """
    n = _count(n)
    return quantile(resolve(target, pool), (np.arange(n) + 0.5) / n)


def ks_distance(values: ArrayLike, target: Target) -> float:
    """Kolmogorov-Smirnov distance between the empirical distribution of ``values`` and a
    resolved target: the largest gap between the two CDFs.

    Parameters
    ----------
    values : (k,) array_like of float
        Sample, k >= 1.
    target : Target
        A target with no unset settings (see :func:`resolve`).

    Returns
    -------
    float
        In [0, 1]; at least ``0.5 / k`` for any continuous target.
    """
    x = np.sort(_values(values, "values"))
    f = cdf(target, x)
    k = len(x)
    above = np.arange(1, k + 1) / k - f
    below = f - np.arange(k) / k
    return float(max(above.max(), below.max()))


# -- selection --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Selection:
    """Which candidates were selected, and how close they came to the target.

    Attributes
    ----------
    indices : (n,) int64 array
        Distinct positions in the candidate array, sorted ascending (read-only).
    distance : float
        Kolmogorov-Smirnov distance between the selected values and ``target``.
    target : Target
        The target with the settings derived from the pool filled in (see :func:`resolve`).
    """

    indices: np.ndarray
    distance: float
    target: Target

    def ok(self, tolerance: float) -> bool:
        """Whether the selection is within ``tolerance`` (a KS distance) of the target."""
        return self.distance <= tolerance


def select(values: ArrayLike, n: int, target: Target) -> Selection:
    """Pick ``n`` distinct candidates whose values follow ``target``; deterministic.

    The target's quantiles at ``(i + 0.5) / n`` are matched, in order, to a sorted subset of
    the candidates with the smallest summed squared difference (exact dynamic programming up
    to :data:`EXACT_CELLS` cells, else a greedy order-keeping match). Ties go to the candidate
    that comes first in sorted order (stable sort, so: first in ``values``).

    Parameters
    ----------
    values : (m,) array_like of float
        Feature value of each candidate.
    n : int
        How many to select, 1 <= n <= m.
    target : Target
        The distribution to follow; unset settings are derived from ``values``.

    Returns
    -------
    Selection

    Raises
    ------
    InputError
        ``n`` is out of range, ``values`` are not finite, or the target cannot be resolved.
    """
    pool = _values(values, "values")
    n = _count(n)
    if n > len(pool):
        raise InputError(f"cannot select {n} of {len(pool)} candidates; grow more candidates")
    resolved = resolve(target, pool)
    wanted = quantile(resolved, (np.arange(n) + 0.5) / n)
    order = np.argsort(pool, kind="stable")
    ranked = pool[order]
    if n * (len(pool) - n + 1) <= EXACT_CELLS:
        chosen = match_exact(wanted, ranked)
    else:
        chosen = match_greedy(wanted, ranked)
    indices = np.sort(order[chosen]).astype(np.int64)
    indices.setflags(write=False)
    return Selection(indices, ks_distance(pool[indices], resolved), resolved)


def shortfall(values: ArrayLike, n: int, target: Target, tolerance: float) -> bool:
    """Whether the pool cannot give ``n`` objects within ``tolerance`` of the target.

    True also when the pool has fewer than ``n`` candidates: either way the caller should
    grow more. A tolerance of ``1.36 / sqrt(n)`` is the 5 % critical value of a one-sample KS
    test; no selection gets below ``0.5 / n``.

    Parameters
    ----------
    values : (m,) array_like of float
        Feature value of each candidate.
    n : int
        How many are wanted.
    target : Target
        The distribution to follow; unset settings are derived from ``values``.
    tolerance : float
        Largest acceptable KS distance, in (0, 1].

    Returns
    -------
    bool
    """
    if not (isinstance(tolerance, (int, float)) and 0 < tolerance <= 1):
        raise InputError(f"tolerance = {tolerance!r}; expected a KS distance in (0, 1]")
    pool = _values(values, "values")
    if _count(n) > len(pool):
        return True
    return not select(pool, n, target).ok(tolerance)


def match_exact(wanted: np.ndarray, ranked: np.ndarray) -> np.ndarray:
    """Increasing positions in ``ranked`` closest to ``wanted`` in summed squared difference.

    Dynamic programming over the band of feasible positions: target ``i`` can only take
    candidate ``i + k`` with ``0 <= k <= m - n`` and ``k`` non-decreasing in ``i``.

    Parameters
    ----------
    wanted : (n,) float64 array
        Sorted target values.
    ranked : (m,) float64 array
        Sorted candidate values, m >= n.

    Returns
    -------
    (n,) int64 array
        Strictly increasing positions in ``ranked``.
    """
    n, m = len(wanted), len(ranked)
    width = m - n + 1
    cost = (sliding_window_view(ranked, width)[:n] - wanted[:, None]) ** 2     # (n, width)
    best = np.empty_like(cost)
    best[0] = cost[0]
    for i in range(1, n):
        best[i] = cost[i] + np.minimum.accumulate(best[i - 1])
    offsets = np.empty(n, dtype=np.int64)
    offsets[-1] = int(np.argmin(best[-1]))
    for i in range(n - 2, -1, -1):
        offsets[i] = int(np.argmin(best[i, : offsets[i + 1] + 1]))
    return np.arange(n, dtype=np.int64) + offsets


def match_greedy(wanted: np.ndarray, ranked: np.ndarray) -> np.ndarray:
    """Increasing positions in ``ranked`` near ``wanted``: each target's nearest candidate,
    pushed right where an earlier target took it. O(n log m); as good as :func:`match_exact`
    where candidates are dense, worse where they are scarce.

    Parameters
    ----------
    wanted : (n,) float64 array
        Sorted target values.
    ranked : (m,) float64 array
        Sorted candidate values, m >= n.

    Returns
    -------
    (n,) int64 array
        Strictly increasing positions in ``ranked``.
    """
    n, m = len(wanted), len(ranked)
    right = np.clip(np.searchsorted(ranked, wanted), 0, m - 1)
    left = np.clip(right - 1, 0, m - 1)
    nearest = np.where(np.abs(ranked[left] - wanted) <= np.abs(ranked[right] - wanted),
                       left, right)
    offsets = np.maximum.accumulate(np.clip(nearest - np.arange(n), 0, m - n))
    return np.arange(n, dtype=np.int64) + offsets


# -- describing a distribution ----------------------------------------------------------------


def bimodality_coefficient(values: ArrayLike) -> float:
    """Sarle's bimodality coefficient ``(g1^2 + 1) / (g2 + 3 (k-1)^2 / ((k-2)(k-3)))``.

    ``g1`` and ``g2`` are the bias-corrected sample skewness and excess kurtosis. A uniform
    distribution gives 5/9; more suggests bimodality (or strong skew), a normal gives 1/3.

    Parameters
    ----------
    values : (k,) array_like of float
        Sample, k >= 4, not all equal.

    Returns
    -------
    float
    """
    x = _values(values, "values")
    k = len(x)
    if k < 4:
        raise InputError(f"bimodality coefficient needs at least 4 values; got {k}")
    d = x - x.mean()
    m2, m3, m4 = (d**2).mean(), (d**3).mean(), (d**4).mean()
    if not m2 > 0:
        raise InputError("values have no spread; the bimodality coefficient is undefined")
    g1 = m3 / m2**1.5 * math.sqrt(k * (k - 1)) / (k - 2)
    g2 = ((k + 1) * (m4 / m2**2 - 3.0) + 6.0) * (k - 1) / ((k - 2) * (k - 3))
    return float((g1**2 + 1.0) / (g2 + 3.0 * (k - 1) ** 2 / ((k - 2) * (k - 3))))


def mid_dip(values: ArrayLike) -> float:
    """Density in the middle third of the range over the mean density of the outer thirds.

    1 for a uniform sample, well below 1 where the middle values are missing (the paper's
    "eliminate mid-sized objects"), above 1 for a peaked one.

    Parameters
    ----------
    values : (k,) array_like of float
        Sample, k >= 2, not all equal.

    Returns
    -------
    float
    """
    x = _values(values, "values")
    low, high = float(x.min()), float(x.max())
    if not high > low:
        raise InputError("values have no spread; the mid dip is undefined")
    counts, _ = np.histogram(x, bins=3, range=(low, high))
    return float(counts[1] / (0.5 * (counts[0] + counts[2])))


def plot_distribution(before: ArrayLike, after: ArrayLike, feature: str,
                      path: str | os.PathLike[str], target: Target | None = None) -> Path:
    """Draw the pool's and the selection's distributions of a feature to a PNG.

    Both are histograms on the same bins, scaled to densities so that a pool ten times the
    size of the selection is still comparable; the target's density (resolved against the
    pool) is drawn as a line, and the legend gives the selection's KS distance to it.

    Parameters
    ----------
    before : (m,) array_like of float
        Feature values of the candidate pool.
    after : (n,) array_like of float
        Feature values of the selected objects.
    feature : str
        Name of the feature, for the title and the x axis.
    path : path-like
        The PNG to write (atomically).
    target : Target, optional
        The target of the selection.

    Returns
    -------
    Path
        ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from toolkit.io.atomic import atomic_path

    pool = _values(before, "before")
    chosen = _values(after, "after")
    both = np.concatenate([pool, chosen])
    bins = int(np.clip(np.ceil(2.0 * len(pool) ** (1 / 3)), 10, 60))  # Rice's rule
    lo, hi = float(both.min()), float(both.max())
    if not hi > lo:
        lo, hi = lo - 0.5, hi + 0.5
    edges = np.linspace(lo, hi, bins + 1)

    # A figure of its own on an Agg canvas: no pyplot, so no global backend switch that
    # would close a user's open figures.
    fig = Figure(figsize=(7.0, 4.5), dpi=150)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # The pool filled and the selection as an outline, so that neither hides the other.
    pool_heights, _, _ = ax.hist(pool, bins=edges.tolist(), density=True, histtype="stepfilled",
                                 color="0.82", label=f"candidate pool (n = {len(pool)})")
    label = f"selected (n = {len(chosen)})"
    if target is not None:
        resolved = resolve(target, pool)
        label += f", KS distance to target {ks_distance(chosen, resolved):.3f}"
    chosen_heights, _, _ = ax.hist(chosen, bins=edges.tolist(), density=True, histtype="step",
                                   color="tab:blue", linewidth=2.0, label=label)
    top = max(float(np.max(pool_heights)), float(np.max(chosen_heights)))
    if target is not None:
        x = np.linspace(lo, hi, 600)
        curve = density(resolved, x)
        top = max(top, float(curve.max()))
        ax.plot(x, curve, color="tab:red", linewidth=1.8, linestyle="--",
                label=f"target density ({resolved.kind})")
    ax.set_title(f"Distribution of {feature}: candidate pool and selection")
    ax.set_xlabel(feature)
    ax.set_ylabel("probability density")
    ax.set_ylim(0.0, 1.3 * top)  # headroom for the legend
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.legend(frameon=False, fontsize=8, loc="upper center", ncol=1)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return Path(path)


# -- input checks -----------------------------------------------------------------------------


def _values(values: Any, what: str) -> np.ndarray:
    try:
        x = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} are not numbers") from None
    if x.ndim != 1 or len(x) == 0:
        raise InputError(f"{what} have shape {x.shape}; expected a non-empty 1-D array")
    if not np.all(np.isfinite(x)):
        raise InputError(f"{what} contain NaN or infinite values")
    return x


def _count(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"n = {n!r}; expected a whole number of objects >= 1")
    return int(n)
