"""Procedural textures tile, are reproducible and look like their names; images load; sRGB."""

from __future__ import annotations

import random

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from toolkit.errors import InputError
from toolkit.rendering import textures
from toolkit.rendering.textures import (
    KINDS,
    linear_to_srgb,
    load_image,
    procedural,
    srgb_to_linear,
    to_float,
)

# --- helpers: simple image statistics -------------------------------------------------------------


def _luminance(image: np.ndarray) -> np.ndarray:
    return image.astype(np.float64).mean(axis=2)


def _seam_ratio(images: list[np.ndarray]) -> float:
    """Mean step across the wrap-around seams over the mean step between interior neighbours.

    Pooled over several textures and both axes: one row pair is too few pixels to judge by,
    as a single vein or cloud edge running along it can double its step.
    """
    seam = interior = 0.0
    for image in images:
        for axis in (0, 1):
            a = np.moveaxis(image.astype(np.float64), axis, 0)
            seam += np.abs(a[0] - a[-1]).mean()
            interior += np.abs(np.diff(a, axis=0)).mean()
    return seam / interior


def _greenness(image: np.ndarray) -> float:
    f = image.astype(np.float64)
    return float((f[..., 1] - (f[..., 0] + f[..., 2]) / 2).mean())


def _roughness(image: np.ndarray) -> float:
    """Mean step between neighbouring pixels in units of the standard deviation: low = smooth."""
    lum = _luminance(image)
    return float(np.abs(np.diff(lum, axis=1)).mean() / lum.std())


def _has_thin_dark_veins(image: np.ndarray) -> bool:
    """Light stone, a few per cent dark pixels, nearly all within 4 px of light stone."""
    lum = _luminance(image)
    median = np.median(lum)
    dark = lum < 0.75 * median
    near_light = ndimage.maximum_filter(lum, size=9, mode="wrap") >= 0.85 * median
    return bool(median > 180 and 0.005 < dark.mean() < 0.12 and near_light[dark].mean() > 0.85)


def _feature_spacing(image: np.ndarray) -> float:
    """Mean run length, pixels, between crossings of the median luminance (rows and columns)."""
    bright = _luminance(image) > np.median(_luminance(image))
    rate = sum((bright != np.roll(bright, 1, axis=axis)).mean() for axis in (0, 1))
    return float(2 / rate)


# --- procedural: shape, determinism ---------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("size", [8, 100, 256])
def test_shape_and_dtype(kind, size):
    image = procedural(kind, size, rng=0)
    assert image.shape == (size, size, 3)
    assert image.dtype == np.uint8


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_bytes_different_seed_different_texture(kind):
    a = procedural(kind, 128, rng=42)
    assert procedural(kind, 128, rng=42).tobytes() == a.tobytes()
    assert procedural(kind, 128, rng=np.random.default_rng(42)).tobytes() == a.tobytes()
    b = procedural(kind, 128, rng=43)
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 5


def test_does_not_touch_the_global_random_state():
    # The legacy global state is exactly what must stay untouched, hence the legacy calls.
    numpy_before, python_before = np.random.get_state(), random.getstate()  # noqa: NPY002
    for kind in KINDS:
        procedural(kind, 32)
        procedural(kind, 32, rng=1)
    numpy_after = np.random.get_state()  # noqa: NPY002
    assert np.array_equal(numpy_after[1], numpy_before[1]) and numpy_after[2] == numpy_before[2]
    assert random.getstate() == python_before


def test_colors_set_the_palette():
    low, high = (10, 20, 30), (200, 150, 100)
    image = procedural("noise", 128, rng=3, colors=(low, high))
    # Every pixel lies on the line between the two colours.
    t = (image[..., 0].astype(float) - 10) / 190
    expected = np.array(low) + t[..., None] * (np.array(high) - np.array(low))
    assert np.abs(image - expected).max() <= 1.0
    assert image.reshape(-1, 3).min(axis=0).tolist() >= list(low)
    assert image.reshape(-1, 3).max(axis=0).tolist() <= list(high)
    assert not np.array_equal(image, procedural("noise", 128, rng=3))


# --- procedural: tiling ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("scale", [1.0, 0.7, 2.3])
def test_tiles_without_a_seam(kind, scale):
    images = [procedural(kind, 200, rng=seed, scale=scale) for seed in range(4)]
    # Also not much below 1: an edge repeating the opposite one (period size - 1) is a flaw too.
    assert 0.6 <= _seam_ratio(images) <= 1.5


@pytest.mark.parametrize("kind", KINDS)
def test_the_seam_check_catches_a_texture_that_does_not_tile(kind):
    cropped = [procedural(kind, 200, rng=seed)[:133, :133] for seed in range(4)]
    assert _seam_ratio(cropped) > 1.5


def test_leaves_continue_across_the_edges():
    # A seam would leave the first and last columns unrelated; wrapped leaves make them alike.
    image = _luminance(procedural("leafy", 256, rng=9))
    across = np.abs(image[:, 0] - image[:, -1]).mean()
    unrelated = np.abs(image[:, 0] - image[:, 128]).mean()
    assert across < 0.5 * unrelated


# --- procedural: each kind looks like its name ----------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kinds_are_told_apart_by_simple_statistics(seed):
    noise, marble, leafy = (procedural(kind, 256, rng=seed) for kind in KINDS)
    # Leafy is green; the others are not.
    assert _greenness(leafy) > 25
    assert _greenness(noise) < 5 and _greenness(marble) < 5
    # Marble is light stone with thin dark veins; clouds and foliage are not.
    assert _has_thin_dark_veins(marble)
    assert not _has_thin_dark_veins(noise) and not _has_thin_dark_veins(leafy)
    # Noise is smooth; veins and leaf edges are not.
    assert _roughness(noise) < 0.06
    assert _roughness(marble) > 0.08 and _roughness(leafy) > 0.08


def test_leafy_has_leaf_sized_patches_and_dark_gaps():
    lum = _luminance(procedural("leafy", 512, rng=4))
    # Shadows between leaves: a few per cent of pixels much darker than the leaves.
    assert 0.01 < (lum < 0.5 * np.median(lum)).mean() < 0.25
    # Leaves are about 2 x 0.055 of the tile long: tens of pixels between edges, not hundreds.
    spacing = _feature_spacing(procedural("leafy", 512, rng=4))
    assert 5 < spacing < 40


@pytest.mark.parametrize("kind", KINDS)
def test_scale_changes_feature_size(kind):
    spacing = [np.mean([_feature_spacing(procedural(kind, 256, rng=seed, scale=scale))
                        for seed in range(3)]) for scale in (0.5, 1.0, 2.0)]
    assert spacing[0] < spacing[1] < spacing[2]
    assert spacing[2] > 1.6 * spacing[0]


@pytest.mark.parametrize("kind", KINDS)
def test_one_seed_gives_the_same_pattern_at_any_size(kind):
    small = procedural(kind, 128, rng=11)
    large = procedural(kind, 256, rng=11)
    shrunk = large.astype(float).reshape(128, 2, 128, 2, 3).mean(axis=(1, 3))
    other = procedural(kind, 128, rng=12).astype(float)
    assert np.abs(shrunk - small).mean() < 0.5 * np.abs(other - small).mean()


# --- procedural: bad input ------------------------------------------------------------------------


def test_unknown_kind():
    expected = r"^unknown texture 'foo'; expected one of noise, marble, leafy$"
    with pytest.raises(InputError, match=expected):
        procedural("foo")


@pytest.mark.parametrize("size", [7, 0, -5, 8193])
def test_size_out_of_range(size):
    expected = rf"^texture size {size} is out of range; expected 8\.\.8192$"
    with pytest.raises(InputError, match=expected):
        procedural("noise", size)


@pytest.mark.parametrize("size", [64.0, "64", True])
def test_size_not_an_integer(size):
    with pytest.raises(InputError, match=r"is not an integer; expected 8\.\.8192"):
        procedural("noise", size)


@pytest.mark.parametrize("scale", [0, -1.0, 0.0])
def test_scale_not_positive(scale):
    with pytest.raises(InputError, match=r"^texture scale .* is out of range; expected > 0$"):
        procedural("marble", 64, scale=scale)


@pytest.mark.parametrize("scale", [float("nan"), float("inf"), "2", None])
def test_scale_not_a_number(scale):
    expected = r"^texture scale .* is not a finite number; expected > 0$"
    with pytest.raises(InputError, match=expected):
        procedural("marble", 64, scale=scale)


@pytest.mark.parametrize("colors", [
    ((0, 0, 0),),
    ((0, 0, 0), (1, 2, 3), (4, 5, 6)),
    ((0, 0), (1, 2, 3)),
    ((0, 0, 0), (1, 2, 256)),
    ((0, -1, 0), (1, 2, 3)),
    ((0, 0, 0.5), (1, 2, 3)),
    ((0, 0, True), (1, 2, 3)),
    "red",
    5,
])
def test_bad_colors(colors):
    expected = r"^texture colors .* are invalid; expected two \(r, g, b\) triples of ints 0\.\.255$"
    with pytest.raises(InputError, match=expected):
        procedural("noise", 64, colors=colors)


def test_numpy_integer_colors_are_accepted():
    colors = (tuple(np.array([0, 10, 20])), (np.uint8(200), 210, 220))
    image = procedural("noise", 32, rng=0, colors=colors)
    assert image.reshape(-1, 3).min(axis=0).tolist() >= [0, 10, 20]


def test_error_messages_are_one_line_even_for_arrays():
    calls = [lambda: procedural("x\ny"), lambda: procedural("noise", 9000),
             lambda: procedural("noise", np.zeros((20, 20))),
             lambda: procedural("noise", scale=np.ones((20, 20))),
             lambda: procedural("noise", colors=np.zeros((2, 40), dtype=int))]
    for call in calls:
        with pytest.raises(InputError) as info:
            call()
        message = str(info.value)
        assert "\n" not in message and len(message) < 200


# --- sRGB -----------------------------------------------------------------------------------------


def test_srgb_known_values():
    assert srgb_to_linear(np.array(0.5)) == pytest.approx(0.21404114, abs=1e-7)
    assert srgb_to_linear(np.array([0.0, 1.0])).tolist() == pytest.approx([0.0, 1.0])
    assert linear_to_srgb(np.array(0.21404114)) == pytest.approx(0.5, abs=1e-7)
    assert linear_to_srgb(np.array(0.18)) == pytest.approx(0.46135613, abs=1e-6)


def test_srgb_linear_segment():
    x = np.linspace(0.0, 0.04045, 50)
    assert np.allclose(srgb_to_linear(x), x / 12.92)
    y = np.linspace(0.0, 0.0031308, 50)
    assert np.allclose(linear_to_srgb(y), y * 12.92)
    # Just above the break the power curve takes over, continuously.
    assert srgb_to_linear(np.array(0.05)) == pytest.approx(((0.05 + 0.055) / 1.055) ** 2.4)
    assert srgb_to_linear(np.array(0.04045)) == pytest.approx(
        ((0.04045 + 0.055) / 1.055) ** 2.4, rel=1e-4)


def test_srgb_round_trip_and_monotone():
    x = np.linspace(0.0, 1.0, 10001)
    linear = srgb_to_linear(x)
    assert np.all(np.diff(linear) > 0)
    assert np.allclose(linear_to_srgb(linear), x, atol=1e-12)
    assert np.allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-12)


def test_srgb_keeps_float32_and_clips():
    x = np.array([[-0.5, 0.25], [0.75, 2.0]], dtype=np.float32)
    out = srgb_to_linear(x)
    assert out.dtype == np.float32 and out.shape == (2, 2)
    assert out[0, 0] == 0.0 and out[1, 1] == 1.0
    assert linear_to_srgb(np.array([3.0, -1.0])).tolist() == pytest.approx([1.0, 0.0])
    assert srgb_to_linear(np.array([0, 255 // 255])).dtype == np.float64


def test_to_float():
    image = np.array([[[0, 128, 255]]], dtype=np.uint8)
    out = to_float(image)
    assert out.dtype == np.float32 and out.shape == (1, 1, 3)
    assert out.ravel().tolist() == pytest.approx([0.0, 128 / 255, 1.0])
    with pytest.raises(InputError, match="expected uint8"):
        to_float(image.astype(np.float64))


# --- load_image -----------------------------------------------------------------------------------


def _pixels(height: int, width: int, channels: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (height, width, channels), dtype=np.uint8)


def test_load_rgb_png(tmp_path):
    pixels = _pixels(5, 7, 3)
    Image.fromarray(pixels).save(tmp_path / "rgb.png")
    image = load_image(tmp_path / "rgb.png")
    assert image.dtype == np.uint8 and image.shape == (5, 7, 3)
    assert np.array_equal(image, pixels)


def test_load_rgba_png_drops_alpha(tmp_path):
    pixels = _pixels(6, 4, 4)
    pixels[..., 3] = 0  # fully transparent: the colour must survive anyway
    Image.fromarray(pixels).save(tmp_path / "rgba.png")
    image = load_image(str(tmp_path / "rgba.png"))
    assert image.dtype == np.uint8 and image.shape == (6, 4, 3)
    assert np.array_equal(image, pixels[..., :3])


def test_load_grey_and_16_bit_grey(tmp_path):
    grey = _pixels(3, 4, 1)[..., 0]
    Image.fromarray(grey).save(tmp_path / "grey.png")
    image = load_image(tmp_path / "grey.png")
    assert image.shape == (3, 4, 3) and np.array_equal(image, np.repeat(grey[..., None], 3, 2))
    deep = np.array([[0, 257, 65535]], dtype=np.uint16)
    Image.fromarray(deep).save(tmp_path / "deep.png")
    assert load_image(tmp_path / "deep.png")[0, :, 0].tolist() == [0, 1, 255]


def test_load_jpeg(tmp_path):
    Image.new("RGB", (9, 5), (200, 100, 50)).save(tmp_path / "flat.jpg")
    image = load_image(tmp_path / "flat.jpg")
    assert image.shape == (5, 9, 3) and image.dtype == np.uint8
    assert np.abs(image.astype(int) - [200, 100, 50]).max() <= 3


def test_load_missing_file(tmp_path):
    path = tmp_path / "nope.png"
    with pytest.raises(InputError, match=r"^texture file not found: .*nope\.png$"):
        load_image(path)


@pytest.mark.parametrize("content", [b"this is not an image\n", b"", b"\x89PNG\r\n\x1a\n\x00\x00"])
def test_load_garbage_file(tmp_path, content):
    path = tmp_path / "garbage.png"
    path.write_bytes(content)
    with pytest.raises(InputError, match=r"garbage\.png: not a readable image \(.+\)$") as info:
        load_image(path)
    assert "\n" not in str(info.value)


def test_load_truncated_png(tmp_path):
    path = tmp_path / "cut.png"
    Image.fromarray(_pixels(64, 64, 3)).save(path)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InputError, match=r"cut\.png: not a readable image"):
        load_image(path)


def test_load_directory(tmp_path):
    with pytest.raises(InputError, match=r": not a readable image \("):
        load_image(tmp_path)


def test_load_zero_size_image(tmp_path, monkeypatch):
    # Pillow's readers refuse empty files, so hand load_image an empty image directly.
    path = tmp_path / "empty.png"
    path.write_bytes(b"stand-in")
    monkeypatch.setattr(textures.Image, "open", lambda _: Image.new("RGB", (0, 3)))
    with pytest.raises(InputError, match=r"^.*empty\.png: image has zero size$"):
        load_image(path)


def test_load_applies_exif_orientation(tmp_path):
    # Orientation 6: the camera was turned, viewers rotate the stored 8 x 4 picture to 4 x 8.
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.new("RGB", (8, 4), (90, 90, 90)).save(tmp_path / "turned.jpg", exif=exif)
    assert load_image(tmp_path / "turned.jpg").shape == (8, 4, 3)
