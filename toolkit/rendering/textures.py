"""Textures for the renderer: seamless procedural textures, image files, and sRGB conversions.

The renderer maps textures onto meshes without UV coordinates (triplanar mapping) and tiles them
as scene backgrounds (the camouflage scenes of Hauffen et al. 2012, Figure 2, give object and
background the same texture). So every procedural texture here is exactly periodic: pixel
column ``size`` would equal column ``0`` and likewise for rows, and the tiles join without a seam.

Periodicity comes from construction, not from blending edges: noise lattices wrap around, sine
waves have a whole number of periods across the tile, and leaves are drawn with wrap-around.
Features are laid out in texture units, so one seed gives the same pattern at any ``size`` (as
long as leaves are several pixels long).
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageOps

from toolkit.errors import InputError

KINDS: tuple[str, ...] = ("noise", "marble", "leafy")
"""Names of the procedural textures, the ``kind`` argument of :func:`procedural`."""

MIN_SIZE, MAX_SIZE = 8, 8192
"""Allowed texture widths, pixels."""

Color = tuple[int, int, int]

DEFAULT_COLORS: dict[str, tuple[Color, Color]] = {
    "noise": ((52, 74, 120), (236, 240, 246)),  # blue-grey sky to white cloud
    "marble": ((70, 66, 72), (234, 229, 218)),  # dark grey vein to cream stone
    "leafy": ((44, 36, 14), (142, 180, 60)),  # shadowed brown to sunlit green
}
"""Palette of each kind: the colours at the low and the high end of its scalar field."""

_OCTAVES = 5
_NOISE_PERIOD = 6  # lattice cells across the tile in the coarsest octave, at scale 1
_MARBLE_VEINS = 3  # vein bands across the tile at scale 1
_MARBLE_PERIOD = 3  # coarsest turbulence lattice, at scale 1
_LEAF_HALF_LENGTH = 0.055  # mean half-length of a leaf, in tile widths, at scale 1
_LEAF_COVERAGE = 2.6  # leaf area / tile area: a few gaps remain where the background shows
_MAX_PERIOD = 256  # finest noise lattice, cells across the tile


# --- sRGB -------------------------------------------------------------------------------------

def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """Linear-light values of sRGB-encoded ones (IEC 61966-2-1).

    Parameters
    ----------
    values : array_like of float
        sRGB values in [0, 1], any shape; values outside are clipped first.

    Returns
    -------
    ndarray of float, same shape
        Linear values in [0, 1]; float32 input stays float32, anything else becomes float64.
    """
    v = np.clip(_as_float(values), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(v.dtype)


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """sRGB-encoded values of linear-light ones, the inverse of :func:`srgb_to_linear`.

    Parameters
    ----------
    values : array_like of float
        Linear values in [0, 1], any shape; values outside are clipped first (so lit colours
        brighter than white saturate instead of turning into NaN).

    Returns
    -------
    ndarray of float, same shape
        sRGB values in [0, 1]; float32 input stays float32, anything else becomes float64.
    """
    v = np.clip(_as_float(values), 0.0, 1.0)
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * v ** (1 / 2.4) - 0.055).astype(v.dtype)


def _as_float(values: Any) -> np.ndarray:
    a = np.asarray(values)
    return a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)


def to_float(image: np.ndarray) -> np.ndarray:
    """An 8-bit image as floats, for uploading to the GPU or for arithmetic.

    Parameters
    ----------
    image : (..., 3) uint8 array
        Pixels, e.g. from :func:`procedural` or :func:`load_image`.

    Returns
    -------
    ndarray of float32, same shape
        ``image / 255``, in [0, 1]; still sRGB-encoded (see :func:`srgb_to_linear`).
    """
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise InputError(f"image has dtype {image.dtype}; expected uint8")
    return image.astype(np.float32) / np.float32(255)


# --- image files ------------------------------------------------------------------------------

def load_image(path: str | Path) -> np.ndarray:
    """The pixels of an image file (PNG, JPEG, TIFF, ... anything Pillow reads).

    Parameters
    ----------
    path : str or Path
        The image file. EXIF orientation is applied, as image viewers do.

    Returns
    -------
    (h, w, 3) uint8 array
        sRGB pixels, rows top to bottom; alpha is dropped and grey is repeated into RGB.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"texture file not found: {path}")
    try:
        with Image.open(path) as image:
            image.load()
            pixels = _rgb_pixels(ImageOps.exif_transpose(image))
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{path}: not a readable image ({reason})") from None
    if pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise InputError(f"{path}: image has zero size")
    return pixels


def _rgb_pixels(image: Image.Image) -> np.ndarray:
    if image.mode in ("I", "I;16", "I;16B", "I;16L", "I;16N"):
        # 16-bit grey: Pillow's own conversion would clip at 255 instead of rescaling.
        grey = np.asarray(image, dtype=np.float64) / 257.0
        grey8 = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
        return np.repeat(grey8[:, :, None], 3, axis=2)
    if image.mode != "RGB":
        # Through RGBA so palette transparency is read properly before alpha is dropped.
        image = image.convert("RGBA").convert("RGB")
    return np.array(image, dtype=np.uint8).reshape(image.height, image.width, 3)


# --- procedural textures ----------------------------------------------------------------------

def procedural(kind: str, size: int = 512, rng: Any = None, scale: float = 1.0,
               colors: tuple[Color, Color] | None = None) -> np.ndarray:
    """A seamlessly tiling procedural texture.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`: ``"noise"`` (fractal value noise, soft clouds), ``"marble"``
        (light stone with thin, turbulent dark veins) or ``"leafy"`` (overlapping leaves,
        a green and brown canopy).
    size : int
        Width and height, pixels, 8 to 8192.
    rng : seed or numpy.random.Generator, optional
        Anything :func:`numpy.random.default_rng` accepts; the same seed gives the same bytes.
    scale : float
        Feature size relative to the default: 2.0 makes clouds, veins and leaves twice as
        large. Feature sizes are rounded so the texture still tiles.
    colors : ((r, g, b), (r, g, b)), optional
        sRGB colours (ints 0..255) at the low and the high end of the texture's scalar field
        (for leafy: the darkest shadow and the brightest leaf); :data:`DEFAULT_COLORS` if None.

    Returns
    -------
    (size, size, 3) uint8 array
        sRGB pixels.
    """
    if kind not in KINDS:
        raise InputError(f"unknown texture {_shown(kind)}; expected one of {', '.join(KINDS)}")
    pixels = _checked_size(size)
    feature_scale = _checked_scale(scale)
    palette = DEFAULT_COLORS[kind] if colors is None else _checked_colors(colors)
    generator = np.random.default_rng(rng)
    return _blend(_FIELDS[kind](generator, pixels, feature_scale), palette)


def _shown(value: Any) -> str:
    # One line and short, whatever was passed (an array's repr spans lines).
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _checked_size(size: Any) -> int:
    allowed = f"expected {MIN_SIZE}..{MAX_SIZE}"
    if isinstance(size, bool) or not isinstance(size, Integral):
        raise InputError(f"texture size {_shown(size)} is not an integer; {allowed}")
    if not MIN_SIZE <= int(size) <= MAX_SIZE:
        raise InputError(f"texture size {int(size)} is out of range; {allowed}")
    return int(size)


def _checked_scale(scale: Any) -> float:
    if isinstance(scale, bool) or not isinstance(scale, Real) or not math.isfinite(scale):
        raise InputError(f"texture scale {_shown(scale)} is not a finite number; expected > 0")
    if scale <= 0:
        raise InputError(f"texture scale {float(scale)} is out of range; expected > 0")
    return float(scale)


def _checked_colors(colors: Any) -> tuple[Color, Color]:
    message = (f"texture colors {_shown(colors)} are invalid; "
               "expected two (r, g, b) triples of ints 0..255")
    try:
        pair = tuple(tuple(c) for c in colors)
    except TypeError:
        raise InputError(message) from None
    if len(pair) != 2 or any(len(c) != 3 for c in pair):
        raise InputError(message)
    for value in (v for c in pair for v in c):
        if isinstance(value, bool) or not isinstance(value, Integral) or not 0 <= int(value) <= 255:
            raise InputError(message)
    low, high = ((int(r), int(g), int(b)) for r, g, b in pair)
    return low, high


def _blend(field: np.ndarray, colors: tuple[Color, Color]) -> np.ndarray:
    # Blending the sRGB codes (not linear light) keeps the ramp perceptually even.
    t = np.clip(field, 0.0, 1.0).astype(np.float32)
    image = np.empty((*field.shape, 3), dtype=np.uint8)
    for channel, (low, high) in enumerate(zip(*colors, strict=True)):
        image[:, :, channel] = np.rint(low + t * np.float32(high - low))
    return image


def _period(base: float, scale: float) -> int:
    # A whole number of cells across the tile keeps it periodic.
    return _capped(round(base / scale))


def _capped(period: int) -> int:
    # Bounds the cost at tiny scales. The cap is not tied to the size, so that the random
    # numbers drawn, and with them the pattern, are the same at every size.
    return int(min(_MAX_PERIOD, max(1, period)))


def _bspline_matrix(size: int, period: int, phase: float) -> np.ndarray:
    """(size, period) weights that resample a periodic lattice onto ``size`` pixels.

    Uniform cubic B-spline: smooth (C2), so octaves show no lattice creases.
    """
    t = np.arange(size) * (period / size) + phase
    base = np.floor(t).astype(np.int64)
    f = t - base
    weights = np.stack([(1 - f) ** 3, 3 * f**3 - 6 * f**2 + 4, -3 * f**3 + 3 * f**2 + 3 * f + 1,
                        f**3], axis=1) / 6.0
    rows = np.repeat(np.arange(size), 4)
    cols = ((base[:, None] + np.arange(-1, 3)) % period).ravel()
    matrix = np.zeros((size, period))
    np.add.at(matrix, (rows, cols), weights.ravel())  # a lattice of < 4 cells wraps onto itself
    return matrix


def _value_noise(rng: np.random.Generator, size: int, period: int) -> np.ndarray:
    """(size, size) float64: one octave of periodic value noise, ``period`` cells across."""
    lattice = rng.standard_normal((period, period))
    # A random sub-cell offset per octave keeps the octaves' lattices from lining up.
    rows = _bspline_matrix(size, period, rng.random())
    cols = _bspline_matrix(size, period, rng.random())
    # Dense products beat sparse ones here: periods stay small next to the size.
    return rows @ lattice @ cols.T


def _fbm(rng: np.random.Generator, size: int, period: int, octaves: int = _OCTAVES,
         gain: float = 0.5) -> np.ndarray:
    """(size, size) float64 fractal noise, zero mean and unit standard deviation."""
    total = np.zeros((size, size))
    for octave in range(octaves):
        total += gain**octave * _value_noise(rng, size, _capped(period * 2**octave))
    total -= total.mean()
    std = _std(total)
    if std > 1e-12:
        total /= std
    return total


def _std(field: np.ndarray) -> float:
    # Through a dot product: several times faster than ndarray.std on large fields.
    flat = field.ravel()
    mean = flat.mean()
    return math.sqrt(max(float(flat @ flat) / flat.size - mean * mean, 0.0))


def _noise_field(rng: np.random.Generator, size: int, scale: float) -> np.ndarray:
    field = _fbm(rng, size, _period(_NOISE_PERIOD, scale))
    # Three standard deviations span the palette: soft clouds, rare saturation.
    return 0.5 + field / 6.0


def _marble_field(rng: np.random.Generator, size: int, scale: float) -> np.ndarray:
    bands = _period(_MARBLE_VEINS, scale)
    # Whole numbers of waves along x and y keep the sine periodic; the slant varies by seed.
    slant = round(bands * math.tan(rng.uniform(0.3, 0.9))) * rng.choice([-1, 1])
    x = (np.arange(size) / size)[None, :]
    y = (np.arange(size) / size)[:, None]
    coarse = _period(_MARBLE_PERIOD, scale)
    turbulence = _fbm(rng, size, coarse, octaves=6, gain=0.55)
    # Veins are where the sine crosses zero; a high power of |sin| keeps them thin.
    veins = _vein(2 * np.pi * (bands * x + slant * y) + 1.4 * turbulence, 9)
    # Fainter, finer veins branch off at another angle and show only in patches.
    cross = _fbm(rng, size, 2 * coarse, octaves=5, gain=0.6)
    hairlines = _vein(2 * np.pi * (2 * bands * x - slant * y) + 2.0 * cross + turbulence, 16)
    patches = np.clip(_fbm(rng, size, coarse, octaves=3), 0.0, 1.0)
    # Real veins fade in and out along their length, and the stone itself is faintly clouded.
    strength = np.clip(0.65 + 0.45 * _fbm(rng, size, coarse, octaves=3), 0.15, 1.0)
    clouds = _fbm(rng, size, coarse, octaves=4)
    return 0.94 + 0.035 * clouds - 0.85 * strength * veins - 0.45 * patches * hairlines


def _vein(phase: np.ndarray, sharpness: float) -> np.ndarray:
    """1 on the zero crossings of ``sin(phase)``, falling to 0 between them."""
    return (1.0 - np.abs(np.sin(phase))) ** sharpness


def _leafy_field(rng: np.random.Generator, size: int, scale: float) -> np.ndarray:
    # Leaves of at least 3 px and 1/128 of the tile keep the count (the cost) bounded. The
    # largest leaf's box (under 2.91 half-lengths + 5 px) must fit in the tile, or the leaf
    # would wrap onto itself.
    smallest = max(3.0, size / 128)
    half_length = min(max(_LEAF_HALF_LENGTH * scale * size, smallest), (size - 5) / 3)
    leaf_area = 8 / 3 * 0.4 * half_length**2 * 1.05  # lens of half-width 0.4 L, mean size spread
    count = max(1, round(_LEAF_COVERAGE * size**2 / leaf_area))
    field = np.zeros((size, size))
    centers = rng.random((count, 2)) * size
    angles = rng.uniform(0, 2 * np.pi, count)
    lengths = half_length * rng.uniform(0.7, 1.3, count)
    widths = lengths * rng.uniform(0.3, 0.5, count)
    # Leaves drawn later lie on top and get more light: the canopy gains depth.
    shades = 0.35 + 0.45 * np.arange(count) / count + rng.uniform(-0.12, 0.12, count)
    for k in range(count):
        _draw_leaf(field, centers[k], angles[k], lengths[k], widths[k], shades[k])
    # Broad patches of sun and shade over the canopy.
    light = 0.85 + 0.15 * np.clip(_fbm(rng, size, _period(3, scale), octaves=3), -2, 2) / 2
    return field * light


def _draw_leaf(field: np.ndarray, center: np.ndarray, angle: float, half_length: float,
               half_width: float, shade: float) -> None:
    """Paint one pointed leaf over ``field`` in place, wrapping around its edges."""
    size = field.shape[0]
    cos, sin = math.cos(angle), math.sin(angle)
    extent_x = half_length * abs(cos) + half_width * abs(sin) + 1
    extent_y = half_length * abs(sin) + half_width * abs(cos) + 1
    cy, cx = center
    ys = np.arange(math.floor(cy - extent_y), math.ceil(cy + extent_y) + 1)
    xs = np.arange(math.floor(cx - extent_x), math.ceil(cx + extent_x) + 1)
    dy = (ys + 0.5 - cy)[:, None]
    dx = (xs + 0.5 - cx)[None, :]
    u = dx * (cos / half_length) + dy * (sin / half_length)  # -1 at the stalk, +1 at the tip
    v = dy * cos - dx * sin
    # Lens-shaped outline, pointed at both ends and widest nearer the stalk.
    across = 1 - u * u
    profile = (half_width * across) * (1.1 - 0.25 * u)
    v2, p2 = v * v, profile * profile
    inside = (v2 < p2) & (across > 0)
    rim = v2 / np.maximum(p2, 1e-9)
    rim *= rim
    rib = np.maximum(1 - v2 / max(0.7, 0.07 * half_width) ** 2, 0)
    # Darker rim and midrib, and light falling off towards the tip.
    value = (shade - 0.1 * shade * u) * (1 - 0.35 * rim) * (1 - 0.3 * rib)
    if ys[0] >= 0 and xs[0] >= 0 and ys[-1] < size and xs[-1] < size:
        np.copyto(field[ys[0]:ys[-1] + 1, xs[0]:xs[-1] + 1], value, where=inside)
    else:  # across an edge: the leaf continues on the opposite side of the tile
        region = np.ix_(ys % size, xs % size)
        field[region] = np.where(inside, value, field[region])


_FIELDS = {"noise": _noise_field, "marble": _marble_field, "leafy": _leafy_field}
