"""Informative fragments, after Ullman, Vidal-Naquet & Sali (2002, Nat. Neurosci. 5, 682-687).

Candidate fragments are cut at random from training images, inside the object; each is scored
in every training image (:func:`~toolkit.inference.fragments.ncc_max`); its threshold is the one
that maximises the mutual information between the binary feature and the category
(:func:`best_threshold`); fragments are then chosen greedily, each adding the most information
about the category given those already chosen (:func:`select_greedy`). Uninformative controls
of the same sizes (:func:`uninformative`) are fragments whose features say almost nothing about
the category even at their best threshold. A :class:`Selection` is saved as 16-bit PNGs plus
one JSON file with their hashes, and drawn like the seed's Figure 8 (:func:`plot_fragments`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toolkit.errors import InputError
from toolkit.inference.fragments import PIXEL_LEVELS, Fragment, _size
from toolkit.io.atomic import write_bytes, write_text
from toolkit.io.jsonfile import read_json

if TYPE_CHECKING:
    from matplotlib.figure import Figure

KINDS = ("informative", "uninformative")
SELECTION_FILE = "selection.json"
FORMAT = "embryo-fragment-selection"
VERSION = 1


# --------------------------------------------------------------------------- labels & MI


def encode_labels(labels: Sequence[Any] | np.ndarray, n: int | None = None,
                  what: str = "labels") -> tuple[np.ndarray, tuple[str, ...]]:
    """Integer codes (0..n_cat-1, sorted label order) and the category names, as str."""
    lab = np.asarray(labels)
    if lab.ndim != 1:
        raise InputError(f"{what} have shape {lab.shape}; expected one label per image")
    if n is not None and len(lab) != n:
        raise InputError(f"{len(lab)} {what} for {n} images; expected one label per image")
    names, codes = np.unique(lab.astype(str), return_inverse=True)
    return codes.astype(np.int64), tuple(str(x) for x in names)


def _mi_from_counts(counts: np.ndarray) -> np.ndarray:
    """Mutual information (bits) from joint counts of shape (..., n_feature_values, n_cat)."""
    c = counts.astype(np.float64)
    n = c.sum(axis=(-2, -1), keepdims=True)
    pf = c.sum(axis=-1, keepdims=True)
    pc = c.sum(axis=-2, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(c > 0, c * np.log2(c * n / (pf * pc)), 0.0)
    return np.maximum(terms.sum(axis=(-2, -1)) / n[..., 0, 0], 0.0)


def _onehot(codes: np.ndarray, n_cat: int) -> np.ndarray:
    return (codes[:, None] == np.arange(n_cat)[None, :]).astype(np.float64)


def mutual_information(features: np.ndarray | Sequence[bool], labels: Sequence[Any] | np.ndarray
                       ) -> float:
    """I(F; C) in bits between a binary feature and the category, from the exact counts.

    Parameters
    ----------
    features : (n,) bool
    labels : (n,)
        Category labels (any values; compared as strings).
    """
    f = _as_bool(features, "features")
    if f.ndim != 1:
        raise InputError(f"features have shape {f.shape}; expected (n,)")
    codes, names = encode_labels(labels, len(f))
    counts = np.stack([_onehot(codes[~f], len(names)).sum(0), _onehot(codes[f], len(names)).sum(0)])
    return float(_mi_from_counts(counts))


def _as_bool(values: Any, what: str) -> np.ndarray:
    a = np.asarray(values)
    if a.dtype == bool:
        return a
    if np.issubdtype(a.dtype, np.number) and np.isin(a, (0, 1)).all():
        return a.astype(bool)
    raise InputError(f"{what} must be bool or 0/1; got values of type {a.dtype}")


def best_thresholds(scores: np.ndarray, labels: Sequence[Any] | np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`best_threshold` of every column: ((m,) thresholds, (m,) MI in bits)."""
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2 or not np.isfinite(s).all():
        raise InputError(f"scores have shape {s.shape}; expected finite (n_images, n_candidates)")
    n, m = s.shape
    codes, names = encode_labels(labels, n)
    k = len(names)
    thresholds, mi = np.empty(m), np.zeros(m)
    step = max(1, (1 << 20) // max(1, n * k * 2))  # columns per chunk, bounding memory
    onehot = _onehot(codes, k)
    total = onehot.sum(0)
    for lo in range(0, m, step):
        cols = s[:, lo:lo + step]
        order = np.argsort(cols, axis=0, kind="stable")
        sorted_s = np.take_along_axis(cols, order, axis=0)
        # Counts per category among the i lowest scores (F = 0 below a cut between i-1 and i).
        below = np.cumsum(onehot[order], axis=0)[:-1]  # (n-1, c, k)
        joint = np.stack([below, total - below], axis=-2)  # (n-1, c, 2, k)
        value = _mi_from_counts(joint)
        value[sorted_s[1:] <= sorted_s[:-1]] = -1.0  # no cut between equal scores
        best = np.argmax(value, axis=0) if n > 1 else np.zeros(cols.shape[1], dtype=np.int64)
        for c in range(cols.shape[1]):
            i = int(best[c])
            if n < 2 or value[i, c] < 0:  # every score equal: F = 1 everywhere, no information
                thresholds[lo + c], mi[lo + c] = sorted_s[0, c], 0.0
                continue
            a, b = sorted_s[i, c], sorted_s[i + 1, c]
            t = 0.5 * (a + b)
            thresholds[lo + c] = t if a < t <= b else b
            mi[lo + c] = value[i, c]
    return thresholds, mi


def best_threshold(scores: np.ndarray | Sequence[float], labels: Sequence[Any] | np.ndarray
                   ) -> tuple[float, float]:
    """The threshold maximising I(F; C) for ``F = scores >= threshold``, and that MI (bits).

    Every cut between two adjacent distinct scores is tried; the threshold returned is the
    midpoint of the best cut (so it sits between the training scores, not on one). Among equal
    MI the lowest threshold wins. With every score equal the threshold is that score (F = 1
    everywhere) and the MI is 0.

    Parameters
    ----------
    scores : (n,) float
        One fragment's scores in n training images.
    labels : (n,)
        Their categories.
    """
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 1:
        raise InputError(f"scores have shape {s.shape}; expected (n,)")
    t, mi = best_thresholds(s[:, None], labels)
    return float(t[0]), float(mi[0])


# --------------------------------------------------------------------------- selection


@dataclass(frozen=True, eq=False)
class Choice:
    """Chosen candidates: their indices (in order of choice), thresholds and MI.

    Attributes
    ----------
    indices : (k,) int64
    thresholds : (k,) float64
    mi : (k,) float64
        Each one's own I(F; C) in bits at its threshold.
    gain : (k,) float64
        For greedy choices the max-min conditional gain when it was chosen (the first: its MI);
        for controls equal to ``mi``.
    """

    indices: np.ndarray
    thresholds: np.ndarray
    mi: np.ndarray
    gain: np.ndarray


def _joint_mi(a: np.ndarray, b: np.ndarray, onehot: np.ndarray) -> np.ndarray:
    """I(F_a, F_b; C) for every column of ``a`` (n, m) with the single feature ``b`` (n,)."""
    counts = []
    for va in (False, True):
        for vb in (False, True):
            mask = (a == va) & (b == vb)[:, None]
            counts.append(mask.T.astype(np.float64) @ onehot)  # (m, n_cat)
    return _mi_from_counts(np.stack(counts, axis=1))


def select_greedy(scores: np.ndarray, labels: Sequence[Any] | np.ndarray, k: int,
                  thresholds: np.ndarray | None = None) -> Choice:
    """Ullman's greedy max-min choice of ``k`` informative fragments.

    The first is the most informative; each next one maximises, over the candidates, the
    minimum over the fragments already chosen of the conditional gain
    ``I(F_new, F_chosen; C) - I(F_chosen; C)``: the information it adds even given the chosen
    fragment most like it. Each candidate's feature uses its own best threshold.

    Parameters
    ----------
    scores : (n_images, n_candidates) float
        Scores of the candidates in the training images.
    labels : (n_images,)
        Categories of the training images.
    k : int
        How many to choose (at most n_candidates).
    thresholds : (n_candidates,) float, optional
        Use these instead of :func:`best_thresholds`.
    """
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2:
        raise InputError(f"scores have shape {s.shape}; expected (n_images, n_candidates)")
    if not isinstance(k, (int, np.integer)) or not 1 <= k <= s.shape[1]:
        raise InputError(f"k = {k!r}; expected a whole number from 1 to the {s.shape[1]} "
                         "candidates")
    codes, names = encode_labels(labels, s.shape[0])
    if thresholds is None:
        thresholds, mi = best_thresholds(s, labels)
    else:
        thresholds = np.asarray(thresholds, dtype=np.float64)
        if thresholds.shape != (s.shape[1],):
            raise InputError(f"{thresholds.size} thresholds for {s.shape[1]} candidates; "
                             "expected one each")
        mi = _mi_from_counts(_feature_counts(s >= thresholds, codes, len(names)))
    features = s >= thresholds
    onehot = _onehot(codes, len(names))
    chosen = [int(np.argmax(mi))]
    gains = [float(mi[chosen[0]])]
    worst = np.full(s.shape[1], np.inf)
    while len(chosen) < k:
        j = chosen[-1]
        worst = np.minimum(worst, _joint_mi(features, features[:, j], onehot) - mi[j])
        worst[chosen] = -np.inf
        nxt = int(np.argmax(worst))
        chosen.append(nxt)
        gains.append(float(worst[nxt]))
    idx = np.array(chosen, dtype=np.int64)
    return Choice(idx, thresholds[idx], mi[idx], np.array(gains))


def _feature_counts(features: np.ndarray, codes: np.ndarray, n_cat: int) -> np.ndarray:
    """(m, 2, n_cat) counts of F = 0 / 1 per category for each column of ``features``."""
    onehot = _onehot(codes, n_cat)
    ones = features.T.astype(np.float64) @ onehot
    return np.stack([onehot.sum(0)[None, :] - ones, ones], axis=1)


def chance_mi(scores: np.ndarray, labels: Sequence[Any] | np.ndarray, rng: Any = None
              ) -> float:
    """The information (bits) a fragment carries by chance on these images: the median MI
    of the candidates, each at its best threshold, once the labels are shuffled.

    Every thresholded feature carries some information on a finite sample (the threshold is
    chosen to maximise it), the more so with few images and many categories; a control that
    carries no more than this is as uninformative as these images allow.
    """
    order = np.random.default_rng(rng).permutation(len(labels))
    _, mi = best_thresholds(np.asarray(scores, dtype=np.float64), np.asarray(labels)[order])
    return float(np.median(mi))


def uninformative(scores: np.ndarray, labels: Sequence[Any] | np.ndarray, count: int | None = None,
                  *, matched_to: Sequence[int], sizes: Sequence[int | tuple[int, int]],
                  rng: Any = None, max_mi: float = 0.02) -> Choice:
    """Control fragments that carry (almost) no information, matched in size.

    For each fragment in ``matched_to`` in turn (cycling until ``count``), one candidate of the
    same size is drawn at random from those not yet chosen, not in ``matched_to``, whose MI is
    at most ``max_mi`` bits even at its best threshold (which it keeps).

    Parameters
    ----------
    scores : (n_images, n_candidates) float
    labels : (n_images,)
    count : int, optional
        How many (default: as many as ``matched_to``).
    matched_to : sequence of int
        Indices of the informative candidates to match.
    sizes : (n_candidates,) sequence of int or (h, w)
        Every candidate's size.
    rng
        Anything :func:`numpy.random.default_rng` accepts.
    max_mi : float
        The most information (bits) a control may carry.
    """
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2:
        raise InputError(f"scores have shape {s.shape}; expected (n_images, n_candidates)")
    if len(sizes) != s.shape[1]:
        raise InputError(f"{len(sizes)} sizes for {s.shape[1]} candidates; expected one each")
    matched = [int(i) for i in matched_to]
    if not matched or any(not 0 <= i < s.shape[1] for i in matched):
        raise InputError(f"matched_to = {matched_to!r}; expected candidate indices in "
                         f"[0, {s.shape[1]})")
    count = len(matched) if count is None else count
    if count < 1:
        raise InputError(f"count = {count!r}; expected at least 1")
    gen = np.random.default_rng(rng)
    thresholds, mi = best_thresholds(s, labels)
    shape = [_size(z) for z in sizes]
    taken = set(matched)
    picks: list[int] = []
    for n in range(count):
        want = shape[matched[n % len(matched)]]
        pool = [i for i in range(s.shape[1])
                if shape[i] == want and i not in taken and mi[i] <= max_mi]
        if not pool:
            have = sum(1 for i in range(s.shape[1]) if shape[i] == want and mi[i] <= max_mi)
            raise InputError(f"only {have} candidates of size {want[0]}x{want[1]} carry at most "
                             f"{max_mi} bits; expected more (sample more candidates: --candidates, "
                             "let a control carry more bits: --control-mi, or --no-controls)")
        pick = int(pool[gen.integers(len(pool))])
        picks.append(pick)
        taken.add(pick)
    idx = np.array(picks, dtype=np.int64)
    return Choice(idx, thresholds[idx], mi[idx], mi[idx])


def candidates(images: Sequence[np.ndarray], masks: Sequence[np.ndarray],
               sizes: Sequence[int | tuple[int, int]], count: int, rng: Any = None, *,
               sources: Sequence[str] | None = None, inside: float = 1.0,
               min_std: float = 0.02, max_tries: int | None = None) -> list[Fragment]:
    """Random candidate fragments cut from training images, on the object.

    Sizes take turns (``count`` is shared out evenly). For each candidate an image is drawn
    among those with room for that size, then a position uniformly among those where at least
    ``inside`` of the fragment's pixels are in the object mask. Flat patches (standard
    deviation below ``min_std``) and repeats are rejected and drawn again.

    Parameters
    ----------
    images : sequence of (H, W) float
        Training images, luminance in [0, 1].
    masks : sequence of (H, W) bool
        Object masks, one per image.
    sizes : sequence of int or (h, w)
    count : int
    rng
        Anything :func:`numpy.random.default_rng` accepts.
    sources : sequence of str, optional
        Names of the images (stimulus ids); default ``image0``, ``image1``, ...
    inside : float in (0, 1]
        Fraction of the fragment that must lie in the mask (1: wholly inside).
    min_std : float
        Smallest standard deviation of an accepted fragment.
    max_tries : int, optional
        Draws allowed before giving up (default ``50 * count``).

    Returns
    -------
    list of Fragment
        ``count`` distinct fragments.
    """
    if len(masks) != len(images):
        raise InputError(f"{len(masks)} masks for {len(images)} images; expected one mask each")
    if not images:
        raise InputError("no images given; expected training images to cut fragments from")
    if sources is not None and len(sources) != len(images):
        raise InputError(f"{len(sources)} sources for {len(images)} images; expected one each")
    if not 0 < inside <= 1:
        raise InputError(f"inside = {inside!r}; expected a fraction in (0, 1]")
    if not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"count = {count!r}; expected a whole number >= 1")
    if not sizes:
        raise InputError("no sizes given; expected at least one fragment size")
    names = [f"image{i}" for i in range(len(images))] if sources is None else list(sources)
    gen = np.random.default_rng(rng)
    shapes = [_size(z) for z in sizes]
    imgs = [np.asarray(im) for im in images]
    for i, (im, mk) in enumerate(zip(imgs, masks, strict=True)):
        if im.ndim != 2 or np.asarray(mk).shape != im.shape:
            raise InputError(f"image {i} has shape {im.shape} and its mask "
                             f"{np.asarray(mk).shape}; expected equal (H, W) shapes")
    # Valid top-left positions per (size, image), from the mask's integral image.
    allowed: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = {}
    for h, w in set(shapes):
        found = []
        for i, mk in enumerate(masks):
            m = np.asarray(mk, dtype=bool)
            if m.shape[0] < h or m.shape[1] < w:
                continue
            ii = np.zeros((m.shape[0] + 1, m.shape[1] + 1), dtype=np.int64)
            ii[1:, 1:] = m.cumsum(0).cumsum(1)
            on = ii[h:, w:] - ii[:-h, w:] - ii[h:, :-w] + ii[:-h, :-w]
            where = np.flatnonzero(on >= inside * h * w - 1e-9)
            if where.size:
                found.append((i, where))
        if not found:
            raise InputError(f"no {h}x{w} fragment fits inside any object mask (inside = "
                             f"{inside}); expected smaller sizes or larger objects")
        allowed[(h, w)] = found
    tries = 50 * count if max_tries is None else max_tries
    out: list[Fragment] = []
    seen: set[tuple[str, tuple[int, int], str]] = set()
    attempt = 0
    while len(out) < count:
        if attempt >= tries:
            raise InputError(f"found only {len(out)} of {count} distinct candidates with a "
                             f"luminance standard deviation of at least {min_std} in {tries} "
                             "draws; expected more texture, fewer candidates (--candidates) "
                             "or a lower least standard deviation (--min-std)")
        h, w = shapes[len(out) % len(shapes)]
        attempt += 1
        i, where = allowed[(h, w)][gen.integers(len(allowed[(h, w)]))]
        flat = int(where[gen.integers(where.size)])
        r, c = divmod(flat, imgs[i].shape[1] - w + 1)
        patch = imgs[i][r:r + h, c:c + w]
        if float(np.std(patch)) < min_std:
            continue
        frag = Fragment.cut(imgs[i], (r, c), (h, w), names[i])
        key = (frag.id, frag.origin, frag.source)
        if key in seen:
            continue
        seen.add(key)
        out.append(frag)
    return out


# --------------------------------------------------------------------------- Selection


@dataclass(frozen=True)
class Selection:
    """Chosen fragments with their thresholds and information, saved as PNGs plus JSON.

    Attributes
    ----------
    fragments : tuple of Fragment
    thresholds : tuple of float
        F = 1 when a score reaches it.
    mi : tuple of float
        Each fragment's I(F; C) in bits on the training images.
    kind : {"informative", "uninformative"}
    meta : dict
        JSON-ready provenance (seed, categories, window, ...), saved with the selection.
    """

    fragments: tuple[Fragment, ...]
    thresholds: tuple[float, ...]
    mi: tuple[float, ...]
    kind: str = "informative"
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "fragments", tuple(self.fragments))
        object.__setattr__(self, "thresholds", tuple(float(t) for t in self.thresholds))
        object.__setattr__(self, "mi", tuple(float(v) for v in self.mi))
        if not len(self.fragments) == len(self.thresholds) == len(self.mi):
            raise InputError(f"{len(self.fragments)} fragments, {len(self.thresholds)} thresholds "
                             f"and {len(self.mi)} MI values; expected one of each per fragment")
        if not all(isinstance(f, Fragment) for f in self.fragments):
            raise InputError("selection fragments must be Fragment objects")
        if self.kind not in KINDS:
            raise InputError(f"selection kind {self.kind!r}; expected one of {', '.join(KINDS)}")

    @classmethod
    def from_choice(cls, fragments: Sequence[Fragment], choice: Choice, kind: str = "informative",
                    meta: Mapping[str, Any] | None = None) -> Selection:
        """The candidates ``choice`` picked out of ``fragments``."""
        if len(choice.indices) and int(np.max(choice.indices)) >= len(fragments):
            raise InputError(f"choice refers to candidate {int(np.max(choice.indices))} of "
                             f"{len(fragments)}; expected the candidates it was made from")
        return cls(tuple(fragments[int(i)] for i in choice.indices),
                   tuple(choice.thresholds.tolist()), tuple(choice.mi.tolist()), kind,
                   dict(meta or {}))

    def __len__(self) -> int:
        return len(self.fragments)

    def save(self, folder: str | os.PathLike[str]) -> Path:
        """Write one 16-bit grayscale PNG per fragment and ``selection.json``; returns the JSON.

        The JSON is written last, so a folder with a JSON is complete.
        """
        root = Path(folder)
        root.mkdir(parents=True, exist_ok=True)
        entries = []
        for i, (f, t, mi) in enumerate(zip(self.fragments, self.thresholds, self.mi, strict=True)):
            name = f"fragment-{i:02d}-{f.id}.png"
            data = _png16(f.pixels)
            write_bytes(root / name, data)
            entries.append({"id": f.id, "file": name, "sha256": hashlib.sha256(data).hexdigest(),
                            "origin": list(f.origin), "source": f.source, "size": list(f.size),
                            "threshold": t, "mi": mi})
        record = {"format": FORMAT, "version": VERSION, "kind": self.kind,
                  "meta": dict(self.meta), "fragments": entries}
        return write_text(root / SELECTION_FILE, json.dumps(record, indent=2) + "\n")


def _png16(pixels: np.ndarray) -> bytes:
    from PIL import Image

    levels = np.round(np.asarray(pixels, dtype=np.float64) * PIXEL_LEVELS).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(levels).save(buf, format="PNG")
    return buf.getvalue()


_ENTRY: dict[str, type | tuple[type, ...]] = {
    "id": str, "file": str, "sha256": str, "origin": list, "source": str, "size": list,
    "threshold": (int, float), "mi": (int, float)}


def load_selection(path: str | os.PathLike[str]) -> Selection:
    """Read a :meth:`Selection.save` folder (or its ``selection.json``), checking every PNG.

    Raises
    ------
    InputError
        Naming the file and what was expected: missing files, malformed JSON, a PNG whose
        sha256 or pixels do not match the JSON.
    """
    p = Path(path)
    file = p / SELECTION_FILE if p.is_dir() else p
    record = read_json(file, "fragment selection", FORMAT)
    if record.get("version") != VERSION:
        raise InputError(f"{file}: selection version {record.get('version')!r}; expected "
                         f"{VERSION}")
    entries = record.get("fragments")
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{file}: \"fragments\" must be a non-empty list")
    meta = record.get("meta", {})
    if not isinstance(meta, dict):
        raise InputError(f"{file}: \"meta\" must be an object")
    frags, thresholds, mis = [], [], []
    for i, e in enumerate(entries):
        if not isinstance(e, dict):
            raise InputError(f"{file}: fragment {i} is {type(e).__name__}; expected an object")
        for key, kind in _ENTRY.items():
            if key not in e:
                raise InputError(f"{file}: fragment {i} lacks \"{key}\"")
            if not isinstance(e[key], kind) or isinstance(e[key], bool):
                raise InputError(f"{file}: fragment {i} \"{key}\" = {e[key]!r}; expected "
                                 f"{_kind_name(kind)}")
        if (len(e["origin"]) != 2 or len(e["size"]) != 2
                or not all(isinstance(v, int) and v >= 0 for v in e["origin"] + e["size"])):
            raise InputError(f"{file}: fragment {i} origin/size {e['origin']!r}/{e['size']!r}; "
                             "expected two whole numbers >= 0 each")
        png = file.parent / e["file"]
        if Path(e["file"]).name != e["file"] or not png.is_file():
            raise InputError(f"{file}: fragment {i} PNG not found: {png}")
        data = png.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        if digest != e["sha256"]:
            raise InputError(f"{png}: sha256 is {digest}; expected {e['sha256']} (from {file})")
        pixels = _read_png16(png, data)
        if list(pixels.shape) != e["size"]:
            raise InputError(f"{png}: size {pixels.shape[0]}x{pixels.shape[1]}; expected "
                             f"{e['size'][0]}x{e['size'][1]} (from {file})")
        frag = Fragment(pixels, (e["origin"][0], e["origin"][1]), e["source"])
        if frag.id != e["id"]:
            raise InputError(f"{png}: pixels give id {frag.id}; expected {e['id']} (from {file})")
        frags.append(frag)
        thresholds.append(float(e["threshold"]))
        mis.append(float(e["mi"]))
    try:
        return Selection(tuple(frags), tuple(thresholds), tuple(mis), record.get("kind", ""), meta)
    except InputError as exc:
        raise InputError(f"{file}: {exc}") from None


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", list: "a list", int: "a number", float: "a number"}
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return names[kinds[0]]


def _read_png16(path: Path, data: bytes) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            mode, array = im.mode, np.asarray(im)
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"{path}: not a readable PNG ({exc})") from None
    if mode not in ("I;16", "I") or array.ndim != 2:
        raise InputError(f"{path}: PNG mode {mode}; expected 16-bit grayscale")
    return (array.astype(np.float64) / PIXEL_LEVELS).astype(np.float32)


# --------------------------------------------------------------------------- figure


def plot_fragments(selection: Selection, images: Mapping[str, np.ndarray],
                   path: str | os.PathLike[str] | None = None, columns: int = 2) -> Figure:
    """Each fragment beside its source image with its location outlined (the seed's Figure 8).

    Parameters
    ----------
    selection : Selection
    images : mapping of source -> (H, W) luminance or (H, W, 3|4) uint8 image
        The images the fragments were cut from, by :attr:`Fragment.source`; a missing one
        leaves its panel with a note.
    path : path-like, optional
        Write the figure there as PNG (atomically).
    columns : int
        Fragment/source pairs per row.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.patches import Rectangle

    from toolkit.inference.report import new_figure, save_figure

    k = len(selection)
    cols = max(1, min(columns, k))
    rows = -(-k // cols)
    fig = new_figure((4.2 * cols, 2.4 * rows))
    grid = fig.add_gridspec(rows, 2 * cols, width_ratios=[1, 1.6] * cols)
    for n, (f, t, mi) in enumerate(zip(selection.fragments, selection.thresholds, selection.mi,
                                       strict=True)):
        r, c = divmod(n, cols)
        ax_f = fig.add_subplot(grid[r, 2 * c])
        ax_s = fig.add_subplot(grid[r, 2 * c + 1])
        ax_f.imshow(f.pixels, cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        ax_f.set_title(f"MI {mi:.3f} bits\nthreshold {t:.2f}", fontsize=8)
        src = images.get(f.source)
        if src is None:
            ax_s.text(0.5, 0.5, f"{f.source}\n(image not given)", ha="center", va="center",
                      fontsize=7, transform=ax_s.transAxes)
        else:
            arr = np.asarray(src)
            ax_s.imshow(arr, cmap="gray" if arr.ndim == 2 else None, vmin=0,
                        vmax=1 if arr.ndim == 2 and arr.dtype != np.uint8 else None)
            h, w = f.size
            ax_s.add_patch(Rectangle((f.origin[1] - 0.5, f.origin[0] - 0.5), w, h, fill=False,
                                     edgecolor="red", linewidth=1.2))
            ax_s.set_title(f"{f.source}", fontsize=7)
        for ax in (ax_f, ax_s):
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"{selection.kind} fragments", fontsize=10)
    if path is not None:
        save_figure(fig, path)
    return fig
