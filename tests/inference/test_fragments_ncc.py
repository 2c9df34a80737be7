"""Fragment scores: max |NCC| against OpenCV's TM_CCOEFF_NORMED, windows, flat patches, ids."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from toolkit.errors import InputError
from toolkit.inference.fragments import (
    Fragment,
    binary,
    fragment_id,
    load_luminance,
    luminance,
    ncc_max,
    object_mask,
)


def opencv_max(image: np.ndarray, pixels: np.ndarray) -> float:
    result = cv2.matchTemplate(image.astype(np.float32), pixels.astype(np.float32),
                               cv2.TM_CCOEFF_NORMED)
    return float(np.abs(result).max())


def opencv_scores(images, fragments, window=None) -> np.ndarray:
    out = np.zeros((len(images), len(fragments)))
    for i, im in enumerate(images):
        for j, f in enumerate(fragments):
            if window is None:
                out[i, j] = opencv_max(im, f.pixels)
                continue
            (r, c), (h, w) = f.origin, f.size
            r0, c0 = max(0, r - window), max(0, c - window)
            r1 = min(im.shape[0] - h, r + window)
            c1 = min(im.shape[1] - w, c + window)
            out[i, j] = opencv_max(im[r0:r1 + h, c0:c1 + w], f.pixels)
    return out


def smooth_images(n: int, shape: tuple[int, int], seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = gaussian_filter(rng.random(shape), 2.0)
        out.append(((x - x.min()) / (x.max() - x.min())).astype(np.float32))
    return out


def rendered_like(seed: int) -> np.ndarray:
    """A flat gray background with a textured blob, quantised to 8 bits like a PNG."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:120, :140]
    blob = ((yy - 60) / 40.0) ** 2 + ((xx - 70) / 50.0) ** 2 < 1
    texture = gaussian_filter(rng.random((120, 140)), 1.5)
    texture = (texture - texture.min()) / (texture.max() - texture.min())
    image = np.where(blob, 0.2 + 0.7 * texture, 0.5)
    return (np.round(image * 255) / 255).astype(np.float32)


def cut(images, rng, sizes, count) -> list[Fragment]:
    out = []
    for n in range(count):
        h, w = sizes[n % len(sizes)]
        i = int(rng.integers(len(images)))
        r = int(rng.integers(images[i].shape[0] - h + 1))
        c = int(rng.integers(images[i].shape[1] - w + 1))
        out.append(Fragment.cut(images[i], (r, c), (h, w), f"image{i}"))
    return out


def test_matches_opencv_on_random_images():
    rng = np.random.default_rng(0)
    images = [rng.random((64, 72)).astype(np.float32) for _ in range(3)]
    images += smooth_images(2, (80, 64), 1)
    frags = cut(images, rng, [(8, 8), (12, 10), (16, 16)], 9)
    ours = ncc_max(images, frags)
    assert ours.shape == (5, 9)
    np.testing.assert_allclose(ours, opencv_scores(images, frags), atol=1e-4, rtol=0)
    # A fragment cut from an image finds itself there with correlation 1.
    for j, f in enumerate(frags):
        assert ours[int(f.source[5:]), j] == pytest.approx(1.0, abs=1e-5)


def test_matches_opencv_on_structured_images_with_flat_background():
    images = [rendered_like(s) for s in range(3)]
    rng = np.random.default_rng(5)
    frags = [Fragment.cut(images[i], (int(r), int(c)), size, f"image{i}")
             for i, (r, c), size in zip(rng.integers(0, 3, 8), rng.integers(40, 60, (8, 2)),
                                        [(20, 20), (11, 15)] * 4, strict=True)]
    # One fragment straddling the object's edge.
    frags.append(Fragment.cut(images[0], (10, 60), (24, 24), "edge"))
    ours = ncc_max(images, frags)
    theirs = opencv_scores(images, frags)
    np.testing.assert_allclose(ours, theirs, atol=1e-4, rtol=0)
    # The background is exactly flat: the NCC there is 0, so scores come from the object.
    assert (ours > 0.2).all()


def test_flat_image_scores_zero_not_nan():
    flat = np.full((50, 60), 0.5, dtype=np.float32)
    textured = smooth_images(1, (50, 60), 3)[0]
    frags = cut([textured], np.random.default_rng(2), [(10, 10)], 3)
    ours = ncc_max([flat, textured], frags)
    assert np.isfinite(ours).all()
    assert (ours[0] == 0).all()
    np.testing.assert_allclose(ours[0], opencv_scores([flat], frags)[0], atol=1e-4)
    # Half flat, half textured: only textured windows count.
    half = flat.copy()
    half[:, 30:] = textured[:, 30:]
    np.testing.assert_allclose(ncc_max([half], frags), opencv_scores([half], frags), atol=1e-4)


def test_flat_fragment_scores_zero():
    # Its correlation is undefined; 0 says it is evidence of nothing (OpenCV returns 1 for a
    # flat template; candidates() never picks one).
    flat = Fragment(np.full((6, 6), 0.25), (0, 0))
    images = smooth_images(2, (30, 30), 4)
    assert (ncc_max(images, [flat]) == 0).all()


@pytest.mark.parametrize("window", [0, 4, 25])
def test_window_matches_opencv_on_the_searched_region(window):
    # window 0 and 4 take the cropped path, 25 the whole-image transform.
    images = smooth_images(3, (70, 70), 6)
    frags = cut(images, np.random.default_rng(8), [(12, 12), (9, 14)], 6)
    ours = ncc_max(images, frags, window=window)
    np.testing.assert_allclose(ours, opencv_scores(images, frags, window), atol=1e-4, rtol=0)


def test_window_ignores_matches_far_from_the_origin():
    source = smooth_images(1, (80, 80), 9)[0]
    frag = Fragment.cut(source, (5, 5), 12, "a")
    elsewhere = smooth_images(1, (80, 80), 10)[0]
    elsewhere[50:62, 50:62] = frag.pixels
    full = ncc_max([elsewhere], [frag])[0, 0]
    near = ncc_max([elsewhere], [frag], window=6)[0, 0]
    assert full == pytest.approx(1.0, abs=1e-5)
    assert near < 0.9


def test_threads_chunks_and_precision_give_the_same_scores():
    images = smooth_images(4, (48, 48), 11)
    frags = cut(images, np.random.default_rng(12), [(8, 8), (10, 6)], 7)
    one = ncc_max(images, frags, workers=1)
    np.testing.assert_allclose(ncc_max(images, frags, workers=2), one, atol=1e-12)
    # A memory budget of one spectrum forces one fragment per chunk.
    np.testing.assert_allclose(ncc_max(images, frags, memory=1), one, atol=1e-12)
    np.testing.assert_allclose(ncc_max(images, frags, precision="double"), one, atol=2e-5)
    # Images of different sizes in one call.
    mixed = [images[0], smooth_images(1, (40, 56), 13)[0]]
    np.testing.assert_allclose(ncc_max(mixed, frags), opencv_scores(mixed, frags), atol=1e-4)


def test_fragment_id_pixels_and_equality():
    rng = np.random.default_rng(3)
    px = rng.random((5, 7))
    a, b = Fragment(px, (1, 2), "s"), Fragment(px.astype(np.float32), (1, 2), "s")
    assert a.id == b.id == fragment_id(a.pixels) and len(a.id) == 16
    assert a == b and hash(a) == hash(b)
    assert a.size == (5, 7)
    assert Fragment(px.T, (1, 2), "s").id != a.id
    assert Fragment(px, (0, 0), "s") != a  # same pixels, other place
    # Pixels are stored at 16-bit levels and read-only.
    levels = np.round(a.pixels.astype(np.float64) * 65535)
    np.testing.assert_array_equal((levels / 65535).astype(np.float32), a.pixels)
    assert np.abs(a.pixels - px).max() <= 0.5 / 65535 + 1e-7
    with pytest.raises(ValueError):
        a.pixels[0, 0] = 0.0


def test_binary_features():
    scores = np.array([[0.2, 0.7], [0.69, 0.71]])
    np.testing.assert_array_equal(binary(scores, [0.69, 0.7]), [[False, True], [True, True]])
    np.testing.assert_array_equal(binary(scores, 0.7), [[False, True], [False, True]])
    with pytest.raises(InputError, match="threshold per fragment"):
        binary(scores, [0.5, 0.5, 0.5])


def one_line(exc: pytest.ExceptionInfo[BaseException]) -> str:
    message = str(exc.value)
    assert "\n" not in message
    return message


def test_bad_inputs_raise_one_line_input_errors():
    images = smooth_images(1, (20, 20), 0)
    with pytest.raises(InputError) as exc:
        ncc_max(images, [np.zeros((30, 5))])
    assert "larger than an image" in one_line(exc)
    with pytest.raises(InputError) as exc:
        ncc_max(images[0], [np.zeros((3, 3))])
    assert "sequence of images" in one_line(exc)
    with pytest.raises(InputError) as exc:
        ncc_max(images, [np.ones((3, 3))], window=2)
    assert "Fragment objects" in one_line(exc)
    with pytest.raises(InputError) as exc:
        ncc_max(images, [Fragment(np.eye(4), (30, 30))], window=2)
    assert "no position within" in one_line(exc)
    with pytest.raises(InputError) as exc:
        Fragment(np.full((3, 3), 2.0))
    assert "[0, 1]" in one_line(exc)
    with pytest.raises(InputError) as exc:
        Fragment(np.eye(3), (-1, 0))
    assert "origin" in one_line(exc)
    with pytest.raises(InputError) as exc:
        ncc_max(images, [np.eye(3)], precision="half")  # type: ignore[arg-type]
    assert "precision" in one_line(exc)


def test_luminance_of_png_arrays(tmp_path):
    from PIL import Image

    rgba = np.zeros((2, 3, 4), dtype=np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)  # white, opaque
    rgba[0, 1] = (255, 0, 0, 255)  # red
    rgba[0, 2] = (255, 255, 255, 0)  # transparent: the background shows
    rgba[1, :] = (0, 0, 0, 128)  # half-transparent black over the background
    y = luminance(rgba, background=0.5)
    assert y.dtype == np.float32 and y.shape == (2, 3)
    assert y[0, 0] == pytest.approx(1.0)
    assert y[0, 1] == pytest.approx(0.2126, abs=1e-6)
    assert y[0, 2] == pytest.approx(0.5)
    assert y[1, 0] == pytest.approx((1 - 128 / 255) * 0.5, abs=1e-6)
    np.testing.assert_array_equal(object_mask(rgba), [[True, True, False], [True, True, True]])
    path = tmp_path / "x.png"
    Image.fromarray(rgba).save(path)
    np.testing.assert_array_equal(load_luminance(path), y)
    gray = np.array([[0, 255]], dtype=np.uint8)
    np.testing.assert_array_equal(luminance(gray), [[0.0, 1.0]])
    with pytest.raises(InputError):
        luminance(np.zeros((2, 2), dtype=np.int32))
    with pytest.raises(InputError, match="not found"):
        load_luminance(tmp_path / "missing.png")
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="not a readable image"):
        load_luminance(tmp_path / "bad.png")
