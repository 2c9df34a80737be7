"""Fragment features (the seed's Protocol 6.3): max |normalised cross-correlation| per image.

A fragment is a small grayscale patch cut from a training image. Its feature value in an image
is the maximum, over every position where the fragment lies wholly inside the image, of the
absolute zero-mean normalised cross-correlation (OpenCV's ``TM_CCOEFF_NORMED``), optionally
searched only within ``±window`` pixels of where the fragment was cut; the binary feature is
whether that maximum reaches the fragment's threshold (:func:`binary`).

:func:`ncc_max` scores many images against many fragments at once: each image is transformed
once (``scipy.fft.rfft2`` at a fast size), multiplied by every fragment's precomputed spectrum
and transformed back; the denominators come from float64 integral images shared by every
fragment of one size. :class:`FeatureCache` keeps scores on disk per image sha256 and fragment,
so a rerun computes only what is new.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import threading
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.fft as sfft

from toolkit.errors import InputError
from toolkit.io.atomic import write_bytes
from toolkit.progress import Progress

PIXEL_LEVELS = 65535
"""Fragment pixels are stored at 16-bit precision (``k / 65535``): they survive a 16-bit PNG
exactly, so a fragment's id is the same after :meth:`Selection.save` and loading back."""

FLAT_STD = 1e-5
"""A window is flat (its NCC is 0, as in OpenCV) when its standard deviation is at most this
fraction of the image's largest deviation from its mean: below that the variance is rounding
noise of the integral images, and the correlation is undefined."""

ID_LENGTH = 16
"""Hex digits of sha256 kept in a fragment id."""

_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def fragment_id(pixels: np.ndarray) -> str:
    """The short sha256 of a fragment's shape and float32 pixels (little-endian, row-major)."""
    px = np.ascontiguousarray(pixels, dtype="<f4")
    digest = hashlib.sha256(f"{px.shape[0]}x{px.shape[1]}:".encode())
    digest.update(px.tobytes())
    return digest.hexdigest()[:ID_LENGTH]


def quantise(pixels: np.ndarray) -> np.ndarray:
    """``pixels`` rounded to the 16-bit levels fragments are stored at, as float32."""
    levels = np.round(np.asarray(pixels, dtype=np.float64) * PIXEL_LEVELS)
    return (levels / PIXEL_LEVELS).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Fragment:
    """A grayscale image fragment, cut at ``origin`` from the image named ``source``.

    Attributes
    ----------
    pixels : (h, w) float32
        Luminance in [0, 1], rounded to 16-bit levels (:data:`PIXEL_LEVELS`); read-only.
    origin : (int, int)
        (row, col) of the fragment's top-left pixel in its source image.
    source : str
        What it was cut from, such as the stimulus id.
    id : str
        Short sha256 of the pixels and shape (:func:`fragment_id`): equal pixels, equal id.
    """

    pixels: np.ndarray
    origin: tuple[int, int] = (0, 0)
    source: str = ""
    id: str = field(init=False)

    def __post_init__(self) -> None:
        px = np.asarray(self.pixels)
        if px.ndim != 2 or min(px.shape) < 2:
            raise InputError(f"fragment pixels have shape {px.shape}; expected (h, w) with "
                             "h, w >= 2")
        if not np.issubdtype(px.dtype, np.number) or np.issubdtype(px.dtype, np.complexfloating):
            raise InputError(f"fragment pixels are {px.dtype}; expected real numbers in [0, 1]")
        if not np.isfinite(px).all() or px.min() < 0 or px.max() > 1:
            raise InputError("fragment pixels must be finite and in [0, 1] (luminance); got "
                             f"values in [{np.nanmin(px):g}, {np.nanmax(px):g}]")
        q = quantise(px)
        q.setflags(write=False)
        origin = tuple(self.origin)
        if (len(origin) != 2 or not all(isinstance(v, (int, np.integer)) for v in origin)
                or min(origin) < 0):
            raise InputError(f"fragment origin {self.origin!r}; expected (row, col), two "
                             "integers >= 0")
        object.__setattr__(self, "pixels", q)
        object.__setattr__(self, "origin", (int(origin[0]), int(origin[1])))
        object.__setattr__(self, "source", str(self.source))
        object.__setattr__(self, "id", fragment_id(q))

    @property
    def size(self) -> tuple[int, int]:
        """(h, w) in pixels."""
        return (int(self.pixels.shape[0]), int(self.pixels.shape[1]))

    @classmethod
    def cut(cls, image: np.ndarray, origin: tuple[int, int], size: int | tuple[int, int],
            source: str = "") -> Fragment:
        """The fragment of ``image`` ((H, W) luminance in [0, 1]) at ``origin`` of ``size``."""
        h, w = _size(size)
        r, c = int(origin[0]), int(origin[1])
        image = np.asarray(image)
        if image.ndim != 2 or r < 0 or c < 0 or r + h > image.shape[0] or c + w > image.shape[1]:
            raise InputError(f"a {h}x{w} fragment at {(r, c)} does not fit in an image of shape "
                             f"{image.shape}; expected a 2-D image containing it")
        return cls(image[r:r + h, c:c + w], (r, c), source)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Fragment):
            return NotImplemented
        return (self.id, self.origin, self.source) == (other.id, other.origin, other.source)

    def __hash__(self) -> int:
        return hash((self.id, self.origin, self.source))

    def __repr__(self) -> str:
        h, w = self.size
        return (f"Fragment(id={self.id!r}, size={h}x{w}, origin={self.origin}, "
                f"source={self.source!r})")


def _size(size: int | Sequence[int]) -> tuple[int, int]:
    """(h, w) from an int (a square) or a pair."""
    if isinstance(size, (int, np.integer)):
        h = w = int(size)
    else:
        if len(size) != 2:
            raise InputError(f"fragment size {size!r}; expected an int or (h, w)")
        h, w = int(size[0]), int(size[1])
    if h < 2 or w < 2:
        raise InputError(f"fragment size {size!r}; expected at least 2 pixels each way")
    return h, w


# --------------------------------------------------------------------------- luminance


LUMA = np.array([0.2126, 0.7152, 0.0722])
"""Rec. 709 weights applied to the (gamma-encoded) sRGB values: luma, as displayed."""


def luminance(image: np.ndarray, background: float = 0.5) -> np.ndarray:
    """Float32 luminance in [0, 1] of an image array, as ``np.asarray(PIL.Image.open(...))``.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) or (H, W, 4) uint8 or uint16, or float in [0, 1]
        Grayscale, RGB or RGBA (straight, not premultiplied, alpha: what PNGs hold).
    background : float
        The gray level in [0, 1] that transparent pixels are composited over (the window
        colour they were shown on; 0.5 is PsychoPy's default gray).

    Returns
    -------
    (H, W) float32
        Rec. 709 luma (:data:`LUMA`) of the gamma-encoded values, in [0, 1].
    """
    a = np.asarray(image)
    if a.dtype == np.uint8:
        x = a.astype(np.float64) / 255.0
    elif a.dtype == np.uint16:
        x = a.astype(np.float64) / 65535.0
    elif np.issubdtype(a.dtype, np.floating):
        x = a.astype(np.float64)
        if not np.isfinite(x).all() or x.min() < 0 or x.max() > 1:
            raise InputError("a float image must be finite and in [0, 1]")
    else:
        raise InputError(f"image of type {a.dtype}; expected uint8, uint16 or float in [0, 1]")
    if not 0.0 <= background <= 1.0:
        raise InputError(f"background = {background!r}; expected a gray level in [0, 1]")
    if x.ndim == 2:
        return x.astype(np.float32)
    if x.ndim != 3 or x.shape[2] not in (3, 4):
        raise InputError(f"image of shape {a.shape}; expected (H, W), (H, W, 3) or (H, W, 4)")
    y = x[..., :3] @ LUMA
    if x.shape[2] == 4:
        alpha = x[..., 3]
        y = alpha * y + (1.0 - alpha) * background
    return np.clip(y, 0.0, 1.0).astype(np.float32)


def load_luminance(path: str | os.PathLike[str], background: float = 0.5) -> np.ndarray:
    """:func:`luminance` of an image file (PNG); a missing or unreadable file is an InputError."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise InputError(f"image file not found: {path}")
    try:
        with Image.open(path) as im:
            array = np.asarray(im)
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"{path}: not a readable image ({exc})") from None
    return luminance(array, background)


def object_mask(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of an RGBA image with alpha >= 128 (the object, when transparent).

    With an opaque background use the renderer's coverage mask instead (``Rendering.mask``).
    """
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 4:
        raise InputError(f"image of shape {a.shape}; expected (H, W, 4) RGBA")
    top = np.iinfo(a.dtype).max if np.issubdtype(a.dtype, np.integer) else 1.0
    return np.asarray(a[..., 3] >= top / 2)


# --------------------------------------------------------------------------- NCC


def binary(scores: np.ndarray, thresholds: np.ndarray | Sequence[float] | float) -> np.ndarray:
    """Binary features: ``F = 1`` where a score reaches its fragment's threshold.

    Parameters
    ----------
    scores : (n_images, k) float
        :func:`ncc_max` scores.
    thresholds : (k,) float or float
        One threshold per fragment (column).

    Returns
    -------
    (n_images, k) bool
        ``scores >= thresholds``.
    """
    s = np.asarray(scores, dtype=np.float64)
    t = np.asarray(thresholds, dtype=np.float64)
    if t.ndim > 1 or (t.ndim == 1 and (s.ndim == 0 or t.shape[0] != s.shape[-1])):
        raise InputError(f"{t.size} thresholds for scores of shape {s.shape}; expected one "
                         "threshold per fragment (column)")
    return s >= t


@dataclass(frozen=True)
class _Template:
    """A fragment prepared for correlation: zero-mean pixels and their norm."""

    centred: np.ndarray  # (h, w) float64
    norm: float
    origin: tuple[int, int] | None

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.centred.shape[0]), int(self.centred.shape[1]))


def _templates(fragments: Sequence[Fragment | np.ndarray]) -> list[_Template]:
    out = []
    for i, f in enumerate(fragments):
        if isinstance(f, Fragment):
            px, origin = f.pixels.astype(np.float64), f.origin
        else:
            px, origin = np.asarray(f, dtype=np.float64), None
            if px.ndim != 2 or min(px.shape) < 1 or not np.isfinite(px).all():
                raise InputError(f"fragment {i} has shape {px.shape}; expected a finite 2-D "
                                 "array or a Fragment")
        centred = px - px.mean()
        out.append(_Template(centred, float(np.sqrt((centred * centred).sum())), origin))
    return out


def _as_images(images: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    if isinstance(images, np.ndarray) and images.ndim == 2:
        raise InputError("images has shape (H, W); expected a sequence of images or "
                         "(n, H, W) (wrap a single image in a list)")
    out = []
    for i, im in enumerate(images):
        a = np.asarray(im)
        if a.ndim != 2 or not np.issubdtype(a.dtype, np.number):
            raise InputError(f"image {i} has shape {a.shape}; expected (H, W) grayscale "
                             "(see luminance())")
        out.append(a)
    return out


class _Scratch:
    """Reusable work arrays for one thread, by name, shape and type.

    Scoring allocates the same few megabyte-sized arrays for every image; fresh allocations
    of that size are returned to the system and faulted in again each time, which costs as
    much as the integral images themselves. Reusing them per thread avoids that.
    """

    def __init__(self) -> None:
        self._arrays: dict[tuple[str, tuple[int, ...], str], np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: Any = np.float64) -> np.ndarray:
        key = (name, tuple(shape), np.dtype(dtype).str)
        if key not in self._arrays:
            self._arrays[key] = np.zeros(shape, dtype=dtype)
        return self._arrays[key]


class _ScratchPool:
    """One :class:`_Scratch` per thread, for the length of one :func:`ncc_max` call."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_thread: dict[int, _Scratch] = {}

    def mine(self) -> _Scratch:
        with self._lock:
            return self._by_thread.setdefault(threading.get_ident(), _Scratch())


def _integral_transposed(x: np.ndarray, scratch: _Scratch, name: str) -> np.ndarray:
    """The float64 integral image of ``x``, transposed and zero-padded: (W + 1, H + 1).

    ``out[c, r]`` is the sum of ``x[:r, :c]``. Both running sums go along the contiguous axis
    (a transposed view in between), several times faster in numpy than summing down columns.
    The padding row and column stay 0 (only ``out[1:, 1:]`` is ever written).
    """
    rows = scratch.get("rows", x.shape)
    np.cumsum(x, axis=1, out=rows)
    out = scratch.get(name, (x.shape[1] + 1, x.shape[0] + 1))
    np.cumsum(rows.T, axis=1, out=out[1:, 1:])
    return out


def _window_sums(ii_t: np.ndarray, shape: tuple[int, int], out: np.ndarray) -> np.ndarray:
    """Sum over every (h, w) window from a transposed integral image, also transposed."""
    h, w = shape
    np.subtract(ii_t[w:, h:], ii_t[:-w, h:], out=out)
    out -= ii_t[w:, :-h]
    out += ii_t[:-w, :-h]
    return out


def _peak(values: np.ndarray, norm: float) -> float:
    """Max |NCC| from numerator / window-std products, OpenCV's guard for rounding applied."""
    if norm == 0.0 or values.size == 0:
        return 0.0  # a flat fragment is evidence of nothing (OpenCV would say 1)
    peak = max(float(values.max()), -float(values.min())) / norm
    if peak <= 1.0:
        return peak
    # Rounding can push |r| past 1. Like OpenCV: up to 1.125 it is 1, beyond it the window
    # is numerically meaningless (near-flat) and counts as 0.
    r = np.abs(values) / norm
    r[r >= 1.125] = 0.0
    return float(np.minimum(r, 1.0).max())


class _ImageScorer:
    """Scores one image against prepared templates; shares its integral images per size."""

    def __init__(self, image: np.ndarray, ftype: type[np.floating[Any]], fft_workers: int,
                 scratch: _Scratch) -> None:
        # Subtracting the image mean changes no NCC value (the template is zero-mean) but keeps
        # the float32 transforms and the variance from integral images accurate.
        x = scratch.get("x", image.shape)
        np.subtract(image, image.mean(dtype=np.float64), out=x, casting="unsafe")
        self.x, self.ftype, self.fft_workers, self.scratch = x, ftype, fft_workers, scratch
        self.flat = (FLAT_STD * max(float(x.max()), -float(x.min()))) ** 2
        self._integrals: tuple[np.ndarray, np.ndarray] | None = None
        self._inv: dict[tuple[int, int], np.ndarray] = {}
        self._spectrum: dict[tuple[int, int], np.ndarray] = {}

    def inverse_std(self, shape: tuple[int, int]) -> np.ndarray:
        """1 / sqrt(window sum of squared deviations) per position; 0 for flat windows."""
        if shape not in self._inv:
            sc = self.scratch
            if self._integrals is None:
                squares = sc.get("squares", self.x.shape)
                np.multiply(self.x, self.x, out=squares)
                self._integrals = (_integral_transposed(self.x, sc, "ii"),
                                   _integral_transposed(squares, sc, "ii2"))
            n = shape[0] * shape[1]
            valid_t = (self.x.shape[1] - shape[1] + 1, self.x.shape[0] - shape[0] + 1)
            s = _window_sums(self._integrals[0], shape, sc.get("s", valid_t))
            var = _window_sums(self._integrals[1], shape, sc.get("var", valid_t))
            s *= s
            s /= n
            var -= s  # sum of squared deviations, transposed: (W - w + 1, H - h + 1)
            flat = var <= n * self.flat
            np.maximum(var, max(n * self.flat, 1e-300), out=var)
            np.sqrt(var, out=var)
            np.divide(1.0, var, out=var)
            var[flat] = 0.0
            inv = sc.get(f"inv{shape}", valid_t[::-1], self.ftype)
            inv[...] = var.T
            self._inv[shape] = inv
        return self._inv[shape]

    def spectrum(self, fast: tuple[int, int]) -> np.ndarray:
        if fast not in self._spectrum:
            x = self.scratch.get("x_fft", self.x.shape, self.ftype)
            x[...] = self.x
            self._spectrum[fast] = sfft.rfft2(x, s=fast, workers=self.fft_workers)
        return self._spectrum[fast]

    def full(self, spectrum: np.ndarray, fast: tuple[int, int], t: _Template,
             rows: tuple[int, int], cols: tuple[int, int]) -> float:
        """Peak over positions rows x cols (inclusive ranges) from the whole-image transform."""
        spec = self.spectrum(fast)
        product = self.scratch.get("product", spec.shape, spec.dtype)
        np.multiply(spec, spectrum, out=product)
        # The inverse transform in its two passes, the second only over the rows searched
        # (a 512-row image and a 40-row fragment skip 39 rows of it).
        half = sfft.ifft(product, axis=0, workers=self.fft_workers, overwrite_x=True)
        corr = sfft.irfft(half[:rows[1] + 1], n=fast[1], axis=1, workers=self.fft_workers,
                          overwrite_x=True)
        region = corr[rows[0]:rows[1] + 1, cols[0]:cols[1] + 1]
        inv = self.inverse_std(t.shape)[rows[0]:rows[1] + 1, cols[0]:cols[1] + 1]
        np.multiply(region, inv, out=region)
        return _peak(region, t.norm)

    def cropped(self, t: _Template, rows: tuple[int, int], cols: tuple[int, int]) -> float:
        """Peak over a small search window: correlate only the part of the image it covers."""
        h, w = t.shape
        sub = self.x[rows[0]:rows[1] + h, cols[0]:cols[1] + w]
        fast = (sfft.next_fast_len(sub.shape[0], real=True),
                sfft.next_fast_len(sub.shape[1], real=True))
        spec = np.conj(sfft.rfft2(t.centred.astype(self.ftype), s=fast))
        corr = sfft.irfft2(sfft.rfft2(sub.astype(self.ftype), s=fast) * spec, s=fast,
                           overwrite_x=True)
        region = corr[:rows[1] - rows[0] + 1, :cols[1] - cols[0] + 1]
        inv = self.inverse_std(t.shape)[rows[0]:rows[1] + 1, cols[0]:cols[1] + 1]
        return _peak(region * inv, t.norm)


def _search_ranges(t: _Template, image_shape: tuple[int, int], window: int | None, j: int
                   ) -> tuple[tuple[int, int], tuple[int, int]]:
    """Inclusive row and column ranges of the positions searched for template ``j``."""
    (h, w), (H, W) = t.shape, image_shape
    if h > H or w > W:
        raise InputError(f"fragment {j} ({h}x{w}) is larger than an image ({H}x{W}); expected "
                         "fragments no larger than the images")
    if window is None:
        return (0, H - h), (0, W - w)
    if t.origin is None:
        raise InputError(f"fragment {j} is a plain array; a search window needs Fragment "
                         "objects (their origin)")
    r0, c0 = t.origin
    rows = (max(0, r0 - window), min(H - h, r0 + window))
    cols = (max(0, c0 - window), min(W - w, c0 + window))
    if rows[0] > rows[1] or cols[0] > cols[1]:
        raise InputError(f"fragment {j}: no position within ±{window} px of its origin "
                         f"{t.origin} fits in a {H}x{W} image")
    return rows, cols


@dataclass(frozen=True)
class _Job:
    """Scores of one image against the fragments ``todo``, written into ``out`` (one row)."""

    imgs: list[np.ndarray]
    temps: list[_Template]
    todo: list[int]
    spectra: dict[int, np.ndarray]
    fast: tuple[int, int]
    ranges: list[tuple[tuple[int, int], tuple[int, int]]]
    crop: list[bool]
    ftype: type[np.floating[Any]]
    fft_workers: int
    out: np.ndarray
    scratch: _ScratchPool

    def __call__(self, i: int) -> None:
        scorer = _ImageScorer(self.imgs[i], self.ftype, self.fft_workers, self.scratch.mine())
        for j in self.todo:
            rows, cols = self.ranges[j]
            self.out[i, j] = (scorer.cropped(self.temps[j], rows, cols) if self.crop[j] else
                              scorer.full(self.spectra[j], self.fast, self.temps[j], rows, cols))


def ncc_max(images: np.ndarray | Sequence[np.ndarray],
            fragments: Sequence[Fragment | np.ndarray], window: int | None = None, *,
            workers: int | None = None, precision: Literal["single", "double"] = "single",
            memory: int = 256 << 20, progress: str | None = None) -> np.ndarray:
    """Maximum absolute normalised cross-correlation of every fragment in every image.

    The correlation at a position is OpenCV's ``TM_CCOEFF_NORMED``: fragment and window both
    made zero-mean, their dot product divided by the product of their norms. Positions are
    those where the fragment lies wholly inside the image, or, with ``window``, those within
    ``±window`` rows and columns of the fragment's origin. A flat window (zero variance) has
    correlation 0, not NaN, as in OpenCV; so has a flat fragment (OpenCV returns 1 for a flat
    template; 0 here, because a flat fragment is evidence of nothing).

    Parameters
    ----------
    images : sequence of (H, W) arrays, or (n, H, W)
        Grayscale images (sizes may differ); float32 luminance is typical.
    fragments : sequence of Fragment or (h, w) arrays
        Plain arrays are allowed without ``window``.
    window : int, optional
        Search only within this many pixels of each fragment's origin.
    workers : int, optional
        Threads used (default: every core this process may run on). Images are shared out
        among threads; a lone image uses them inside its transforms instead.
    precision : {"single", "double"}
        Transforms in complex64 (default; within about 1e-5 of float64 on [0, 1] images) or
        complex128 (about twice as slow). Window statistics are always float64.
    memory : int
        Bytes of fragment spectra held at once; fragments are processed in chunks within it.
    progress : str, optional
        Label of a progress bar (shown on a terminal only); none by default.

    Returns
    -------
    (n_images, n_fragments) float64
        Scores in [0, 1].
    """
    imgs = _as_images(images)
    temps = _templates(fragments)
    if window is not None and (not isinstance(window, (int, np.integer)) or window < 0):
        raise InputError(f"window = {window!r}; expected a whole number of pixels >= 0")
    if precision not in ("single", "double"):
        raise InputError(f"precision = {precision!r}; expected 'single' or 'double'")
    ftype: type[np.floating[Any]] = np.float32 if precision == "single" else np.float64
    ctype = np.complex64 if precision == "single" else np.complex128
    cores = workers if workers is not None else len(os.sched_getaffinity(0))
    if cores < 1:
        raise InputError(f"workers = {workers!r}; expected at least 1")
    out = np.zeros((len(imgs), len(temps)))
    if not imgs or not temps:
        return out

    scratch = _ScratchPool()
    bar = _NoProgress() if progress is None else Progress(len(imgs) * len(temps), progress)
    bar.__enter__()
    by_shape: dict[tuple[int, int], list[int]] = {}
    for i, im in enumerate(imgs):
        by_shape.setdefault((int(im.shape[0]), int(im.shape[1])), []).append(i)
    for shape, members in by_shape.items():
        ranges = [_search_ranges(t, shape, window, j) for j, t in enumerate(temps)]
        fast = (sfft.next_fast_len(shape[0], real=True), sfft.next_fast_len(shape[1], real=True))
        # A small search window is cheaper to correlate on its own crop of the image than to
        # pick out of the whole-image correlation.
        crop = [(r[1] - r[0] + t.shape[0]) * (c[1] - c[0] + t.shape[1]) < 0.5 * shape[0] * shape[1]
                for t, (r, c) in zip(temps, ranges, strict=True)]
        full = [j for j in range(len(temps)) if not crop[j]]
        per = fast[0] * (fast[1] // 2 + 1) * np.dtype(ctype).itemsize
        chunk = max(1, memory // per)
        chunks = [full[s:s + chunk] for s in range(0, len(full), chunk)] or [[]]
        threads = min(cores, len(members))
        fft_workers = max(1, cores // threads)
        for ci, part in enumerate(chunks):
            spectra = {j: np.conj(sfft.rfft2(temps[j].centred.astype(ftype), s=fast,
                                             workers=cores)) for j in part}
            todo = part + ([j for j in range(len(temps)) if crop[j]] if ci == 0 else [])
            job = _Job(imgs, temps, todo, spectra, fast, ranges, crop, ftype, fft_workers, out,
                       scratch)
            if threads == 1:
                for i in members:
                    job(i)
                    bar.advance(len(todo))
            else:
                with ThreadPoolExecutor(threads) as pool:
                    for _ in pool.map(job, members):
                        bar.advance(len(todo))
    bar.__exit__()
    return out


class _NoProgress:
    def __enter__(self) -> _NoProgress:
        return self

    def advance(self, n: int = 1) -> None:
        pass

    def __exit__(self, *exc: object) -> None:
        pass


# --------------------------------------------------------------------------- cache


def _cache_key(fragment: Fragment, window: int | None, background: float = 0.5) -> str:
    """What a score depends on: the pixels, with a window also the origin, and the grey a
    transparent image is composited over (when it is not the default)."""
    key = fragment.id
    if window is not None:
        key += f"@{fragment.origin[0]},{fragment.origin[1]}w{window}"
    if background != 0.5:
        key += f"bg{background!r}"
    return key


class FeatureCache:
    """Scores on disk: one ``<image sha256>.npz`` per image, keyed by fragment (and window).

    Files are written atomically; a score once computed is read back, never recomputed.
    Several processes may share a folder: each writes whole files, and at worst one
    recomputes what another was writing.
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def path(self, sha256: str) -> Path:
        """The file holding the scores of the image with this sha256."""
        if not isinstance(sha256, str) or not _SHA256.match(sha256):
            raise InputError(f"image sha256 {sha256!r}; expected 64 lowercase hex digits")
        return self.folder / f"{sha256}.npz"

    def read(self, sha256: str) -> dict[str, float]:
        """Every cached score of one image, by key (empty when none)."""
        path = self.path(sha256)
        if not path.is_file():
            return {}
        try:
            with np.load(path, allow_pickle=False) as data:
                keys, values = data["keys"], data["scores"]
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"{path}: not a feature-cache file (expected arrays 'keys' and "
                             f"'scores'; delete it to recompute): {exc}") from None
        return dict(zip(keys.tolist(), values.tolist(), strict=True))

    def _write(self, sha256: str, scores: Mapping[str, float]) -> None:
        keys = sorted(scores)
        buf = io.BytesIO()
        np.savez(buf, keys=np.array(keys, dtype=str),
                 scores=np.array([scores[k] for k in keys], dtype=np.float64))
        write_bytes(self.path(sha256), buf.getvalue())

    def scores(self, images: Mapping[str, np.ndarray | str | os.PathLike[str]],
               fragments: Sequence[Fragment], window: int | None = None, *,
               workers: int | None = None, background: float = 0.5,
               progress: str | None = "scoring fragments") -> np.ndarray:
        """Scores of every image against every fragment, computing only those not cached.

        Parameters
        ----------
        images : mapping of sha256 -> (H, W) luminance array, or image file path
            Keyed by the sha256 of the image file (the data file's ``image_sha256``). A path
            is read only when some score is missing, and its hash is then checked.
        fragments : sequence of Fragment
        window : int, optional
            As in :func:`ncc_max`.
        workers, background, progress
            Passed on to :func:`ncc_max` and :func:`load_luminance`.

        Returns
        -------
        (n_images, n_fragments) float64
            Rows in the order of ``images``.
        """
        shas = list(images)
        keys = [_cache_key(f, window, background) for f in fragments]
        known = [self.read(s) for s in shas]
        out = np.zeros((len(shas), len(keys)))
        groups: dict[tuple[int, ...], list[int]] = {}
        for i, cached in enumerate(known):
            missing = tuple(j for j, k in enumerate(keys) if k not in cached)
            for j, k in enumerate(keys):
                if k in cached:
                    out[i, j] = cached[k]
            if missing:
                groups.setdefault(missing, []).append(i)
        for missing, rows in groups.items():
            arrays = [_image_for(shas[i], images[shas[i]], background) for i in rows]
            new = ncc_max(arrays, [fragments[j] for j in missing], window, workers=workers,
                          progress=progress)
            for a, i in enumerate(rows):
                record = dict(known[i])
                for b, j in enumerate(missing):
                    out[i, j] = record[keys[j]] = float(new[a, b])
                self._write(shas[i], record)
        return out


def _image_for(sha256: str, image: np.ndarray | str | os.PathLike[str], background: float
               ) -> np.ndarray:
    if isinstance(image, (str, os.PathLike)):
        path = Path(image)
        if not path.is_file():
            raise InputError(f"image file not found: {path}")
        actual = hashlib.sha256(path.read_bytes()).hexdigest()
        if actual != sha256:
            raise InputError(f"{path}: sha256 is {actual}; expected {sha256} (the image "
                             "changed since it was shown)")
        return load_luminance(path, background)
    return np.asarray(image)


def images_by_sha256(paths: Iterable[str | os.PathLike[str]]) -> dict[str, Path]:
    """``{sha256: path}`` of image files, for :meth:`FeatureCache.scores`."""
    out: dict[str, Path] = {}
    for p in paths:
        path = Path(p)
        if not path.is_file():
            raise InputError(f"image file not found: {path}")
        out[hashlib.sha256(path.read_bytes()).hexdigest()] = path
    return out
