"""Rival observer models, and cross-validated comparison of them on each subject's choices.

Each model turns a subject's own exposures (the training images with their feedback
categories) into evidence for every category on each test image; the same
softmax-with-lapse link as :func:`~toolkit.inference.behaviour.fit_link` maps evidence to
choice probabilities, so the models differ only in what they make of what the subject saw:

``fragments``
    The ideal observer: naive Bayes over binary fragment features, evidence the log
    posterior (:func:`~toolkit.inference.bayes.posteriors`, the paper's Section 6).
``prototype``
    Minus the Euclidean distance of the test image's fragment features to each category's
    mean exposure (:func:`~toolkit.inference.behaviour.prototype_evidence`).
``exemplar``
    The generalised context model (Nosofsky 1986) on the same features: evidence for a
    category is the log of the summed similarity ``exp(-c d)`` of the test image to every
    exposure of that category, ``d`` the share of fragments that differ (city-block distance
    over binary features, divided by their number) and ``c`` the specificity, chosen from
    :data:`SPECIFICITIES` on the training folds.
``template``
    Pixels, not fragments: the Pearson correlation of the test image (luminance, downsampled)
    with each category's mean exposure image, a pixel template.

Comparison is by **cross-validated log-likelihood** per subject: the test trials with a
response are dealt into ``folds`` interleaved folds; for each fold the link (and the
exemplar model's specificity) is fitted on the others and the held-out choices are scored.
Fitting on one part and scoring on another charges every free parameter its price without
counting parameters. A held-out choice the fitted model calls impossible (a category with
no exposure, or zero probability and no lapse) scores -inf: that model cannot have made it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import special

from toolkit.errors import InputError
from toolkit.inference.bayes import PriorSpec, likelihoods, posteriors
from toolkit.inference.behaviour import (
    REQUIRED,
    _feature_table,
    _labels,
    choice_probabilities,
    fit_link,
    prototype_evidence,
)

MODELS = ("fragments", "prototype", "exemplar", "template")
"""The observer models :func:`compare_models` sets against each other."""

SPECIFICITIES = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
"""The exemplar model's specificity grid (per unit of the share of fragments that differ)."""

FOLDS = 5


def exemplar_evidence(train_features: Any, train_codes: Any, n_categories: int,
                      test_features: Any, specificity: float) -> np.ndarray:
    """(m, n_cat) log summed similarity of each test image to each category's exposures.

    Parameters
    ----------
    train_features : (n, k) bool
        The fragment features of each exposure.
    train_codes : (n,) int
        The category (0 .. n_categories - 1) given as feedback on each exposure.
    n_categories : int
    test_features : (m, k) bool
    specificity : float
        ``c`` in ``exp(-c d)``; 0 makes every exposure equally similar.

    Returns
    -------
    numpy.ndarray
        -inf for a category with no exposure.
    """
    x = np.asarray(train_features, dtype=np.float64)
    y = np.asarray(test_features, dtype=np.float64)
    codes = np.asarray(train_codes, dtype=np.int64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or len(codes) != len(x):
        raise InputError(f"exposure features {x.shape}, categories {codes.shape} and test "
                         f"features {y.shape}; expected (n, k), (n,) and (m, k)")
    if not specificity >= 0:
        raise InputError(f"specificity = {specificity!r}; expected a number >= 0")
    k = max(x.shape[1], 1)
    # City-block distance between 0/1 vectors: the count of fragments that differ.
    differ = (y @ (1 - x).T + (1 - y) @ x.T) / k
    log_s = -specificity * differ
    out = np.full((len(y), n_categories), -np.inf)
    for c in range(n_categories):
        mine = codes == c
        if mine.any():
            out[:, c] = special.logsumexp(log_s[:, mine], axis=1)
    return out


def template_evidence(train_pixels: Any, train_codes: Any, n_categories: int,
                      test_pixels: Any) -> np.ndarray:
    """(m, n_cat) Pearson correlation of each test image with each category's mean exposure.

    Parameters
    ----------
    train_pixels : (n, d) float
        Each exposure's image as a vector (e.g. :func:`~toolkit.inference.study.image_pixels`).
    train_codes : (n,) int
    n_categories : int
    test_pixels : (m, d) float

    Returns
    -------
    numpy.ndarray
        -inf for a category with no exposure; 0 where an image or template is flat.
    """
    x = np.asarray(train_pixels, dtype=np.float64)
    y = np.asarray(test_pixels, dtype=np.float64)
    codes = np.asarray(train_codes, dtype=np.int64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or len(codes) != len(x):
        raise InputError(f"exposure pixels {x.shape}, categories {codes.shape} and test "
                         f"pixels {y.shape}; expected (n, d), (n,) and (m, d)")
    out = np.full((len(y), n_categories), -np.inf)
    yc = y - y.mean(axis=1, keepdims=True)
    y_norm = np.linalg.norm(yc, axis=1)
    for c in range(n_categories):
        mine = codes == c
        if not mine.any():
            continue
        t = x[mine].mean(axis=0)
        t = t - t.mean()
        den = y_norm * np.linalg.norm(t)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, c] = np.where(den > 0, (yc @ t) / den, 0.0)
    return out


def model_evidence(model: str, train_features: Any, train_codes: Any, test_features: Any,
                   n_categories: int, *, train_pixels: Any = None, test_pixels: Any = None,
                   alpha: Any = 0, priors: PriorSpec = "exposure", specificity: float = 4.0
                   ) -> np.ndarray:
    """(m, n_cat) evidence of one of :data:`MODELS` for each test image's categories.

    Parameters
    ----------
    model : str
        One of :data:`MODELS`.
    train_features : (n, k) bool
        Fragment features of the exposures.
    train_codes : (n,) int
        The category (0 .. n_categories - 1) given as feedback on each exposure.
    test_features : (m, k) bool
    n_categories : int
    train_pixels, test_pixels : (n, d) and (m, d) float, optional
        Pixel vectors, which the ``template`` model needs.
    alpha, priors
        The ``fragments`` model's smoothing and priors.
    specificity : float
        The ``exemplar`` model's ``c``.

    Returns
    -------
    numpy.ndarray
    """
    codes = np.asarray(train_codes, dtype=np.int64)
    if model in ("fragments", "prototype"):
        order = tuple(str(c) for c in range(n_categories))
        lik = likelihoods(train_features, [str(c) for c in codes], alpha, category_order=order)
        if model == "prototype":
            return prototype_evidence(lik, test_features)
        return posteriors(lik, priors, test_features).log_normalised
    if model == "exemplar":
        return exemplar_evidence(train_features, codes, n_categories, test_features,
                                 specificity)
    if model == "template":
        if train_pixels is None or test_pixels is None:
            raise InputError("the template model needs the pixels of every image; none given")
        return template_evidence(train_pixels, codes, n_categories, test_pixels)
    raise InputError(f"unknown model {model!r}; expected one of {', '.join(MODELS)}")


def diagnostic_items(evidence: Mapping[str, Any], count: int, steepness: float = 3.0
                     ) -> np.ndarray:
    """Indices of the ``count`` candidate test items on which the models disagree most.

    A comparison can only tell models apart on items they predict differently (their
    mimicry elsewhere is real, not a fault of the fit), so labs choose diagnostic transfer
    items. Each model's choice probabilities come from its evidence through the softmax
    at ``steepness`` per unit of that model's evidence spread; items are then taken one at
    a time by the pair of models least separated so far (the summed total variation
    distance between their predictions over the items taken), each time the unpicked item
    that separates that pair most, so the pairs that mimic each other get the most items.

    Parameters
    ----------
    evidence : mapping of model name -> (n, n_cat) float
        Each model's evidence on the same ``n`` candidate items (e.g. from
        :func:`model_evidence` with a reference exposure set).
    count : int
        How many items to choose (at most ``n``).
    steepness : float

    Returns
    -------
    numpy.ndarray
        ``count`` distinct indices into the candidates, in the order chosen.
    """
    names = list(evidence)
    if len(names) < 2:
        raise InputError(f"evidence of {len(names)} model(s); expected at least two to tell "
                         "apart")
    probs = {}
    for name in names:
        e = np.asarray(evidence[name], dtype=np.float64)
        finite = np.where(np.isfinite(e), e, np.nan)
        spread = float(np.nanstd(finite - np.nanmean(finite, axis=1, keepdims=True))) or 1.0
        probs[name] = choice_probabilities(e, steepness / spread, 0.0)
    n = len(next(iter(probs.values())))
    if not 0 < count <= n or any(len(p) != n for p in probs.values()):
        raise InputError(f"{count} items from {n} candidates (models give "
                         f"{sorted({len(p) for p in probs.values()})}); expected 1 <= count "
                         "<= candidates, the same candidates for every model")
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    gaps = [0.5 * np.abs(probs[a] - probs[b]).sum(axis=1) for a, b in pairs]
    order = [np.argsort(-g, kind="stable") for g in gaps]
    taken = np.zeros(n, dtype=bool)
    cursor = [0] * len(pairs)
    separation = np.zeros(len(pairs))
    picked: list[int] = []
    while len(picked) < count:
        # Maximin: the pair least separated so far takes its most telling item left.
        p = int(np.argmin(separation))
        while taken[order[p][cursor[p]]]:
            cursor[p] += 1
        item = int(order[p][cursor[p]])
        taken[item] = True
        picked.append(item)
        separation += [g[item] for g in gaps]
    return np.array(picked, dtype=np.int64)


def _folds(m: int, folds: int) -> list[np.ndarray]:
    """Interleaved folds over ``m`` trials: trial i goes to fold i mod ``folds``."""
    return [np.arange(f, m, folds) for f in range(min(folds, m))]


def _held_out(candidates: Sequence[np.ndarray], choices: np.ndarray, folds: int
              ) -> tuple[float, list[int]]:
    """Cross-validated log-likelihood of ``choices`` under the best of several evidences.

    For each fold, every candidate evidence (one per value of a model's own parameter) gets
    its link fitted on the other folds; the one that fits best there scores the fold.
    Returns the summed held-out log-likelihood and each fold's chosen candidate.
    """
    m = len(choices)
    total, chosen = 0.0, []
    for hold in _folds(m, folds):
        keep = np.ones(m, dtype=bool)
        keep[hold] = False
        best, best_ll = 0, -math.inf
        fits = []
        for i, evidence in enumerate(candidates):
            fit = fit_link(evidence[keep], choices[keep], intervals=False)
            fits.append(fit)
            if fit.loglik > best_ll:
                best, best_ll = i, fit.loglik
        p = choice_probabilities(candidates[best][hold], fits[best].beta, fits[best].lapse)
        with np.errstate(divide="ignore"):
            total += float(np.log(p[np.arange(len(hold)), choices[hold]]).sum())
        chosen.append(best)
    return total, chosen


def _vectors(values: Mapping[str, Any] | pd.DataFrame, what: str) -> tuple[pd.Index, np.ndarray]:
    if isinstance(values, pd.DataFrame):
        index, table = values.index.astype(str), values.to_numpy(dtype=np.float64)
    else:
        index = pd.Index([str(k) for k in values])
        table = np.array([np.asarray(v, dtype=np.float64).reshape(-1)
                          for v in values.values()])
    if table.ndim != 2 or not len(table) or not np.isfinite(table).all():
        raise InputError(f"image {what} must be equal-length finite vectors, one per "
                         "image_sha256")
    return index, table


def compare_models(trials: pd.DataFrame, features: Mapping[str, Any] | pd.DataFrame,
                   pixels: Mapping[str, Any] | pd.DataFrame | None = None, *,
                   priors: PriorSpec = "exposure", alpha: Any = 0, folds: int = FOLDS,
                   train_phase: str = "train", test_phase: str = "test") -> pd.DataFrame:
    """Cross-validated log-likelihood of each subject's test choices under every model.

    Parameters
    ----------
    trials : pandas.DataFrame
        The experiment's rows (:data:`~toolkit.inference.behaviour.REQUIRED` columns), in
        the order shown.
    features : mapping of image_sha256 -> (k,) bool, or DataFrame indexed by image_sha256
        Binary fragment features of every image shown.
    pixels : mapping of image_sha256 -> (d,) float, or DataFrame, optional
        Every image shown as a pixel vector, for the ``template`` model (left out without).
    priors, alpha
        The ``fragments`` model's priors and smoothing, as in
        :func:`~toolkit.inference.behaviour.analyze`.
    folds : int
        Cross-validation folds over each subject's test trials (at least 2).
    train_phase, test_phase : str

    Returns
    -------
    pandas.DataFrame
        One row per participant: ``n_test`` (trials with a response), ``cv_loglik_<model>``
        (natural log; NaN for a model left out, and for every model where a participant has
        no training trial or fewer responses than folds), ``specificity`` (the exemplar
        model's most chosen), ``best`` (the model of highest held-out log-likelihood; '' when
        none was scored) and ``margin`` (its lead over the runner-up, in log-likelihood
        units).
    """
    missing = [c for c in REQUIRED if c not in trials.columns]
    if missing:
        raise InputError(f"trial table lacks column {missing[0]!r}; expected columns "
                         f"{', '.join(REQUIRED)}")
    if not isinstance(folds, int) or folds < 2:
        raise InputError(f"folds = {folds!r}; expected an integer >= 2")
    f_index, f_table = _feature_table(features)
    p_index, p_table = _vectors(pixels, "pixels") if pixels is not None else (None, None)
    phase = trials["phase"].astype(str).to_numpy()
    data = trials[(phase == train_phase) | (phase == test_phase)].reset_index(drop=True)
    truth, choice = _labels(data["category"]), _labels(data["choice"])
    cats = tuple(sorted(set(truth.tolist())))
    if len(cats) < 2 or "" in cats:
        raise InputError(f"categories {cats!r}; expected at least two, on every trial")
    code = {c: i for i, c in enumerate(cats)}
    sha = data["image_sha256"].astype(str).to_numpy(dtype=object)
    where = f_index.get_indexer(sha)
    if (where < 0).any():
        raise InputError(f"no features for image {sha[int(np.flatnonzero(where < 0)[0])]}; "
                         "expected features for every image shown")
    feats = f_table[where]
    pix = None
    if p_index is not None and p_table is not None:
        at = p_index.get_indexer(sha)
        if (at < 0).any():
            raise InputError(f"no pixels for image {sha[int(np.flatnonzero(at < 0)[0])]}; "
                             "expected pixels for every image shown")
        pix = p_table[at]
    truth_code = np.array([code[c] for c in truth.tolist()])
    choice_code = np.array([code.get(c, -1) for c in choice.tolist()])
    is_train = data["phase"].astype(str).to_numpy() == train_phase
    rows = []
    for who, mine in data.groupby(data["participant"].astype(str), sort=False).indices.items():
        tr = mine[is_train[mine]]
        te = mine[~is_train[mine] & (choice_code[mine] >= 0)]
        row: dict[str, Any] = {"participant": who, "n_test": int(te.size), "best": ""}
        if not tr.size or te.size < folds:
            rows.append(row)  # too little to cross-validate: NaN throughout
            continue
        chosen = choice_code[te]
        given = {"train_features": feats[tr], "train_codes": truth_code[tr],
                 "test_features": feats[te], "n_categories": len(cats)}
        if pix is not None:
            given.update(train_pixels=pix[tr], test_pixels=pix[te])
        try:
            for model in MODELS:
                if model == "template" and pix is None:
                    row["cv_loglik_template"] = math.nan
                    continue
                values = SPECIFICITIES if model == "exemplar" else (4.0,)
                candidates = [model_evidence(model, **given, alpha=alpha, priors=priors,
                                             specificity=c) for c in values]
                row[f"cv_loglik_{model}"], picked = _held_out(candidates, chosen, folds)
                if model == "exemplar":
                    row["specificity"] = values[max(set(picked), key=picked.count)]
        except InputError as exc:
            raise InputError(f"participant {who}: {exc}") from None
        scores = {m: row[f"cv_loglik_{m}"] for m in MODELS
                  if not math.isnan(row[f"cv_loglik_{m}"])}
        ranked = sorted(scores, key=lambda m: -scores[m])
        row["best"] = ranked[0]
        row["margin"] = scores[ranked[0]] - scores[ranked[1]]
        rows.append(row)
    return pd.DataFrame(rows, columns=["participant", "n_test",
                                       *(f"cv_loglik_{m}" for m in MODELS), "specificity",
                                       "best", "margin"])
