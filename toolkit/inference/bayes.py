"""Per-subject exact Bayes (the seed's Section 6): p(F|C) from exposures, p(C|F) by Bayes' rule.

p(F_j = 1 | C = c) is the fraction of the subject's training exposures of category c in which
fragment j was present, kept as an exact :class:`fractions.Fraction` (optionally smoothed:
``(count + alpha) / (n + 2 alpha)``). A test image's unnormalised posterior is
``p(C) * prod_j p(F_j = f_j | C)`` over the fragments used (one fragment: the seed's example;
several: naive Bayes, features independent given the category).

**Zero likelihoods.** A likelihood of 0 or 1 is kept exactly: an unnormalised posterior may be
0 (log -inf), and then that category cannot be the MAP choice. If *every* category's
unnormalised posterior is 0 (each category is ruled out by some fragment), the evidence
contradicts everything the exposures showed, and the observer is taken to know nothing: the
normalised posterior is flat (1 / n_categories), every category is a MAP choice, and the trial
is flagged ``undefined``. The same rule covers a learner that has not yet seen every category
(:func:`learning_curve`) and an ``exposure`` prior with no exposures.

**Ties.** Categories whose posteriors are equal (exactly, with ``exact=True``; otherwise within
1e-12 in log) are all MAP choices; :func:`map_choice` breaks ties uniformly at random with the
``rng`` it is given, so a tie favours no category.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from numbers import Rational
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

PRIORS = ("flat", "exposure")
TIE_TOLERANCE = 1e-12
"""Log posteriors this close are a tie (floats; exact posteriors tie only when equal)."""

PriorSpec = str | Mapping[str, Any]


def _fraction(value: Any, what: str) -> Fraction:
    """An exact Fraction of an int, Fraction or float (a float by its shortest decimal)."""
    if isinstance(value, bool):
        raise InputError(f"{what} = {value!r}; expected a number")
    if isinstance(value, Rational):
        return Fraction(int(value.numerator), int(value.denominator))
    if isinstance(value, (float, np.floating)) and math.isfinite(value):
        return Fraction(repr(float(value)))
    raise InputError(f"{what} = {value!r}; expected a finite number")


def _features(values: Any, what: str = "features") -> np.ndarray:
    a = np.asarray(values)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise InputError(f"{what} have shape {a.shape}; expected (n_trials, n_fragments)")
    if a.dtype != bool:
        if not np.issubdtype(a.dtype, np.number) or not np.isin(a, (0, 1)).all():
            raise InputError(f"{what} must be bool or 0/1 (feature absent/present); got "
                             f"{a.dtype} values")
        a = a.astype(bool)
    return a


def _codes(labels: Any, n: int, order: Sequence[str] | None, what: str = "categories"
           ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Integer codes of ``labels`` in ``order`` (default: sorted distinct labels)."""
    lab = np.asarray(labels)
    if lab.ndim != 1 or len(lab) != n:
        raise InputError(f"{lab.size} {what} for {n} trials; expected one category label per "
                         "trial")
    lab = lab.astype(str)
    names = tuple(str(c) for c in (np.unique(lab) if order is None else order))
    if len(set(names)) != len(names) or not names:
        raise InputError(f"category order {names!r}; expected distinct labels")
    index = {c: i for i, c in enumerate(names)}
    unknown = sorted(set(lab.tolist()) - set(names))
    if unknown:
        raise InputError(f"unknown category {unknown[0]!r} in {what}; expected one of "
                         f"{', '.join(names)}")
    return np.array([index[c] for c in lab.tolist()], dtype=np.int64), names


def _fragment_list(fragments: Sequence[int] | int | None, k: int) -> tuple[int, ...]:
    if fragments is None:
        return tuple(range(k))
    chosen = (fragments,) if isinstance(fragments, (int, np.integer)) else tuple(fragments)
    if not chosen or any(not isinstance(j, (int, np.integer)) or not 0 <= j < k for j in chosen):
        raise InputError(f"fragments = {fragments!r}; expected indices in [0, {k})")
    return tuple(int(j) for j in chosen)


# --------------------------------------------------------------------------- likelihoods


@dataclass(frozen=True, eq=False)
class Likelihoods:
    """p(F_j = 1 | C = c) of every category and fragment, from counts over the exposures.

    Attributes
    ----------
    categories : tuple of str
        Category order of every array.
    counts : (n_cat, k) int64
        Exposures of each category in which each fragment was present.
    totals : (n_cat,) int64
        Exposures of each category.
    alpha : Fraction
        Add-alpha smoothing (0: none, as in the seed).
    """

    categories: tuple[str, ...]
    counts: np.ndarray
    totals: np.ndarray
    alpha: Fraction = Fraction(0)

    @property
    def k(self) -> int:
        """Number of fragments."""
        return int(self.counts.shape[1])

    def present(self) -> tuple[tuple[Fraction, ...], ...]:
        """Exact p(F_j = 1 | C = c), indexed [category][fragment]."""
        a = self.alpha
        return tuple(tuple((int(n1) + a) / (int(n) + 2 * a) for n1 in row)
                     for row, n in zip(self.counts, self.totals, strict=True))

    def p(self, category: str, fragment: int = 0, value: int | bool = 1) -> Fraction:
        """Exact p(F_fragment = value | C = category)."""
        if category not in self.categories:
            raise InputError(f"unknown category {category!r}; expected one of "
                             f"{', '.join(self.categories)}")
        j = _fragment_list(fragment, self.k)[0]
        c = self.categories.index(category)
        one = (int(self.counts[c, j]) + self.alpha) / (int(self.totals[c]) + 2 * self.alpha)
        return one if value else 1 - one

    def as_float(self) -> np.ndarray:
        """(n_cat, k) float64 p(F = 1 | C), each the float nearest its exact value."""
        return np.array([[float(p) for p in row] for row in self.present()], dtype=np.float64)

    def absent_float(self) -> np.ndarray:
        """(n_cat, k) float64 p(F = 0 | C), each the float nearest its exact value."""
        return np.array([[float(1 - p) for p in row] for row in self.present()],
                        dtype=np.float64)

    def prior(self, kind: PriorSpec) -> tuple[Fraction, ...]:
        """Exact prior per category: 'flat', 'exposure' (frequency among the exposures), or a
        mapping category -> weight (normalised)."""
        n = len(self.categories)
        if isinstance(kind, str):
            if kind == "flat":
                return tuple(Fraction(1, n) for _ in range(n))
            if kind == "exposure":
                total = int(self.totals.sum())
                if total == 0:
                    raise InputError("exposure prior with no exposures; expected training "
                                     "trials or a 'flat' prior")
                return tuple(Fraction(int(t), total) for t in self.totals)
            raise InputError(f"prior {kind!r}; expected one of {', '.join(PRIORS)} or a "
                             "mapping of category to weight")
        unknown = sorted(set(map(str, kind)) - set(self.categories))
        missing = [c for c in self.categories if c not in kind]
        if unknown or missing:
            bad = f"unknown category {unknown[0]!r}" if unknown else f"no weight for {missing[0]!r}"
            raise InputError(f"prior: {bad}; expected one weight for each of "
                             f"{', '.join(self.categories)}")
        weights = [_fraction(kind[c], f"prior of {c!r}") for c in self.categories]
        weight_sum = sum(weights, Fraction(0))
        if any(w < 0 for w in weights) or weight_sum == 0:
            raise InputError(f"prior weights {[float(w) for w in weights]}; expected weights "
                             ">= 0 with a positive sum")
        return tuple(w / weight_sum for w in weights)

    def to_frame(self) -> pd.DataFrame:
        """Tidy table: one row per category and fragment (floats; counts exact)."""
        import pandas as pd

        p = self.as_float()
        rows = [{"category": c, "fragment": j, "n": int(self.totals[i]),
                 "count": int(self.counts[i, j]), "p_present": p[i, j]}
                for i, c in enumerate(self.categories) for j in range(self.k)]
        return pd.DataFrame(rows, columns=["category", "fragment", "n", "count", "p_present"])


def likelihoods(features: Any, categories: Any, alpha: Any = 0, *,
                category_order: Sequence[str] | None = None) -> Likelihoods:
    """p(F = 1 | C) per category and fragment from training exposures.

    Parameters
    ----------
    features : (n_trials, k) bool (or 0/1), or (n_trials,) for one fragment
        Feature values of the images the subject was trained on.
    categories : (n_trials,) labels
        Their categories (the feedback given).
    alpha : number >= 0
        Add-alpha smoothing: ``p = (count + alpha) / (n + 2 alpha)``. 0 (default) is the
        seed's plain fraction. Floats are taken by their decimal (0.5 -> 1/2).
    category_order : sequence of str, optional
        Categories in output order; may include categories absent from ``categories`` (only
        with ``alpha > 0``). Default: sorted distinct labels.

    Returns
    -------
    Likelihoods
    """
    f = _features(features)
    codes, names = _codes(categories, f.shape[0], category_order)
    a = _fraction(alpha, "alpha")
    if a < 0:
        raise InputError(f"alpha = {alpha!r}; expected a number >= 0")
    onehot = codes[:, None] == np.arange(len(names))[None, :]
    totals = onehot.sum(axis=0).astype(np.int64)
    if a == 0 and (totals == 0).any():
        c = names[int(np.flatnonzero(totals == 0)[0])]
        raise InputError(f"category {c!r} has no training trials, so p(F|C) is undefined; "
                         "expected exposures of every category (or alpha > 0)")
    counts = (onehot.T.astype(np.int64) @ f.astype(np.int64)).astype(np.int64)
    counts.setflags(write=False)
    totals.setflags(write=False)
    return Likelihoods(names, counts, totals, a)


# --------------------------------------------------------------------------- posteriors


@dataclass(frozen=True, eq=False)
class Posterior:
    """Posteriors of test images over the categories.

    Attributes
    ----------
    categories : tuple of str
    fragments : tuple of int
        The fragments used (one: the seed's single-feature case; several: naive Bayes).
    log_unnormalised : (m, n_cat) float64
        log p(C) + sum_j log p(f_j | C); -inf where a likelihood or the prior is 0.
    normalised : (m, n_cat) float64
        p(C | F); flat on ``undefined`` trials.
    undefined : (m,) bool
        Every category's unnormalised posterior was 0 (see the module's zero rule).
    exact_unnormalised, exact_normalised : tuple of tuple of Fraction, or None
        The same, exactly (with ``exact=True``).
    """

    categories: tuple[str, ...]
    fragments: tuple[int, ...]
    log_unnormalised: np.ndarray
    normalised: np.ndarray
    undefined: np.ndarray
    exact_unnormalised: tuple[tuple[Fraction, ...], ...] | None = None
    exact_normalised: tuple[tuple[Fraction, ...], ...] | None = None

    @property
    def unnormalised(self) -> np.ndarray:
        """(m, n_cat) p(C) * prod_j p(f_j | C) as floats (may underflow; prefer the log)."""
        return np.exp(self.log_unnormalised)

    @property
    def log_normalised(self) -> np.ndarray:
        """(m, n_cat) log p(C | F); -inf where 0; log(1/n_cat) on undefined trials."""
        with np.errstate(divide="ignore"):
            return np.log(self.normalised)

    def map_set(self) -> np.ndarray:
        """(m, n_cat) bool: the categories of largest posterior (ties all True)."""
        if self.exact_normalised is not None:
            return np.array([[v == max(row) for v in row] for row in self.exact_normalised],
                            dtype=bool).reshape(self.normalised.shape)
        return _map_set(self.log_unnormalised, self.undefined)

    def map(self, rng: Any = None) -> np.ndarray:
        """:func:`map_choice` of these posteriors."""
        return map_choice(self, rng)

    def to_frame(self) -> pd.DataFrame:
        """One row per test image: ``posterior_<c>`` (normalised), ``undefined``."""
        import pandas as pd

        data: dict[str, Any] = {f"posterior_{c}": self.normalised[:, i]
                                for i, c in enumerate(self.categories)}
        data["undefined"] = self.undefined
        return pd.DataFrame(data)


def _map_set(logu: np.ndarray, undefined: np.ndarray) -> np.ndarray:
    top = logu.max(axis=1, keepdims=True)
    with np.errstate(invalid="ignore"):
        best = logu >= top - TIE_TOLERANCE
    best[undefined] = True
    return best


def _normalise(logu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised posteriors from log unnormalised ones, and the all-zero (undefined) rows."""
    top = logu.max(axis=1, keepdims=True)
    undefined = ~np.isfinite(top[:, 0])
    safe = np.where(undefined[:, None], 0.0, top)
    with np.errstate(invalid="ignore"):
        e = np.exp(np.where(undefined[:, None], 0.0, logu - safe))
    return e / e.sum(axis=1, keepdims=True), undefined


def posteriors(lik: Likelihoods, priors: PriorSpec, test_features: Any,
               fragments: Sequence[int] | int | None = None, *, exact: bool = False
               ) -> Posterior:
    """Posterior over the categories of each test image.

    Parameters
    ----------
    lik : Likelihoods
    priors : 'flat', 'exposure' or mapping category -> weight
    test_features : (m, k) bool, or (k,) for one image
        Feature values of the test images (all k fragments of ``lik``).
    fragments : int or sequence of int, optional
        Which fragments to use (default all: naive Bayes; one: the seed's example).
    exact : bool
        Also compute the posteriors as Fractions (slower; for reports and checks).

    Returns
    -------
    Posterior
    """
    f = np.asarray(test_features)
    f = _features(f[None, :] if f.ndim == 1 else f, "test features")
    if f.shape[1] != lik.k:
        raise InputError(f"test features have {f.shape[1]} fragments; expected {lik.k} (as in "
                         "the likelihoods)")
    use = _fragment_list(fragments, lik.k)
    prior = lik.prior(priors)
    p1, p0 = lik.as_float()[:, use], lik.absent_float()[:, use]
    x = f[:, use]
    with np.errstate(divide="ignore"):
        lp1, lp0, lprior = np.log(p1), np.log(p0), np.log(np.array([float(p) for p in prior]))
    # Sum the logs by matrix products with the zeros set aside, then mark impossible entries:
    # a product of -inf with a 0 feature count would otherwise give NaN.
    finite = (x @ np.where(p1 > 0, lp1, 0.0).T) + (~x @ np.where(p0 > 0, lp0, 0.0).T)
    impossible = ((x.astype(np.int64) @ (p1 == 0).T.astype(np.int64))
                  + ((~x).astype(np.int64) @ (p0 == 0).T.astype(np.int64))) > 0
    logu = np.where(impossible, -np.inf, finite + lprior[None, :])
    norm, undefined = _normalise(logu)
    exact_u = exact_n = None
    if exact:
        present = lik.present()
        rows, inverse = np.unique(x, axis=0, return_inverse=True)
        by_row = []
        for row in rows:
            u = []
            for c, pc in enumerate(prior):
                value = pc
                for col, j in enumerate(use):
                    p = present[c][j]
                    value *= p if row[col] else 1 - p
                u.append(value)
            by_row.append(tuple(u))
        n_cat = len(prior)
        exact_u = tuple(by_row[int(i)] for i in inverse.reshape(-1))
        exact_n = tuple(tuple(v / sum(u, Fraction(0)) for v in u) if sum(u) > 0
                        else tuple(Fraction(1, n_cat) for _ in u) for u in exact_u)
    return Posterior(lik.categories, use, logu, norm, undefined, exact_u, exact_n)


def map_choice(posterior: Posterior, rng: Any = None) -> np.ndarray:
    """The maximum a posteriori category of each test image, ties broken at random.

    Parameters
    ----------
    posterior : Posterior
    rng
        Anything :func:`numpy.random.default_rng` accepts; used only to break ties (pass a
        seed for reproducible choices).

    Returns
    -------
    (m,) str array
    """
    best = posterior.map_set()
    return np.array(posterior.categories, dtype=str)[_break_ties(best, rng)]


def _break_ties(best: np.ndarray, rng: Any) -> np.ndarray:
    """Index of one True per row of ``best``, uniformly among the Trues."""
    gen = np.random.default_rng(rng)
    keys = np.where(best, gen.random(best.shape), -1.0)
    return np.argmax(keys, axis=1)


# --------------------------------------------------------------------------- learning curve


def learning_curve(features: Any, categories: Any, test: Any = None, *, priors: PriorSpec = "flat",
                   alpha: Any = 0, fragments: Sequence[int] | int | None = None,
                   category_order: Sequence[str] | None = None, rng: Any = None
                   ) -> pd.DataFrame:
    """The ideal learner, trial by trial: each trial predicted from the exposures before it.

    Trial t's prediction uses p(F|C) (and an 'exposure' prior) counted over the exposures
    among trials 0..t-1 only, as :func:`likelihoods` and :func:`posteriors` would; then trial t
    (unless it is a test trial) becomes an exposure. Until every category has been seen
    (with ``alpha = 0``) the learner's posterior is flat (the module's zero rule).

    Parameters
    ----------
    features : (n, k) bool
        Feature values of the images in the order shown.
    categories : (n,) labels
        Their categories (the feedback).
    test : (n,) bool, optional
        Trials without feedback: predicted, but not learned from.
    priors : 'flat', 'exposure' or mapping category -> weight
    alpha, fragments, category_order
        As in :func:`likelihoods` and :func:`posteriors`.
    rng
        Breaks ties in the learner's choice.

    Returns
    -------
    pandas.DataFrame
        One row per trial: ``trial`` (position), ``category``, ``test``, ``exposures``
        (before it), ``defined`` (False while the flat rule applies), ``p_true`` (posterior of
        the true category), ``choice`` (MAP, ties at random), ``correct`` (0/1) and
        ``expected_correct`` (the chance a random tie-break is right: 1/|MAP set| or 0).
    """
    import pandas as pd

    return pd.DataFrame(_learning(features, categories, test, priors, alpha, fragments,
                                  category_order, rng))


def _learning(features: Any, categories: Any, test: Any, priors: PriorSpec, alpha: Any,
              fragments: Sequence[int] | int | None, category_order: Sequence[str] | None,
              rng: Any) -> dict[str, np.ndarray]:
    """The columns of :func:`learning_curve`, as arrays."""
    f = _features(features)
    n = f.shape[0]
    codes, names = _codes(categories, n, category_order)
    shown = np.zeros(n, dtype=bool) if test is None else _features(test, "test mask")[:, 0]
    if shown.shape != (n,):
        raise InputError(f"test mask has {shown.size} values for {n} trials; expected one each")
    fixed = None
    if not isinstance(priors, str):
        # A fixed prior does not depend on the exposures: take it from a stand-in table.
        stand_in = Likelihoods(names, np.zeros((len(names), 1), dtype=np.int64),
                               np.ones(len(names), dtype=np.int64))
        fixed = np.array([float(p) for p in stand_in.prior(priors)])
    elif priors not in PRIORS:
        raise InputError(f"prior {priors!r}; expected one of {', '.join(PRIORS)} or a "
                         "mapping of category to weight")
    a = float(_fraction(alpha, "alpha"))
    if a < 0:
        raise InputError(f"alpha = {alpha!r}; expected a number >= 0")
    use = list(_fragment_list(fragments, f.shape[1]))
    x = f[:, use]
    ncat = len(names)
    onehot = (codes[:, None] == np.arange(ncat)[None, :]) & ~shown[:, None]
    # Exclusive cumulative sums: the counts each trial's prediction may use.
    totals = np.zeros((n, ncat), dtype=np.int64)
    totals[1:] = np.cumsum(onehot, axis=0)[:-1]
    ones = np.zeros((n, ncat, len(use)), dtype=np.int64)
    ones[1:] = np.cumsum(onehot[:, :, None] & x[:, None, :], axis=0)[:-1]
    denom = (totals + 2 * a)[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        p_present = (ones + a) / denom
        p_absent = (totals[:, :, None] - ones + a) / denom
        like = np.where(x[:, None, :], p_present, p_absent)
        loglik = np.log(like).sum(axis=2)
        if fixed is not None:
            lprior = np.broadcast_to(np.log(fixed), (n, ncat))
        elif priors == "flat":
            lprior = np.full((n, ncat), -math.log(ncat))
        else:
            lprior = np.log(totals / totals.sum(axis=1, keepdims=True))
    flat_rule = (totals == 0).any(axis=1) if a == 0 else np.zeros(n, dtype=bool)
    if priors == "exposure":
        flat_rule |= totals.sum(axis=1) == 0
    logu = np.where(flat_rule[:, None], -np.inf, loglik + lprior)
    norm, undefined = _normalise(logu)
    best = _map_set(logu, undefined)
    pick = _break_ties(best, rng)
    true_best = best[np.arange(n), codes]
    return {
        "trial": np.arange(n),
        "category": np.array(names, dtype=str)[codes],
        "test": shown,
        "exposures": totals.sum(axis=1),
        "defined": ~flat_rule & ~undefined,
        "p_true": norm[np.arange(n), codes],
        "choice": np.array(names, dtype=str)[pick],
        "correct": (pick == codes).astype(np.int64),
        "expected_correct": np.where(true_best, 1.0 / best.sum(axis=1), 0.0),
    }
