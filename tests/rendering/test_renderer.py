"""Pixel tests on real renders (llvmpipe through EGL, or the GPU where there is one)."""

import subprocess
import sys

import numpy as np
import pytest
import trimesh
from PIL import Image

from toolkit.errors import InputError
from toolkit.mesh import Mesh
from toolkit.rendering.renderer import Renderer, blob
from toolkit.rendering.scene import (
    Background,
    Light,
    Lighting,
    Material,
    Scene,
    Size,
    View,
    camouflage,
)


@pytest.fixture(scope="module")
def renderer():
    with Renderer() as r:
        yield r


def _sphere(subdivisions: int = 4) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(s.vertices, s.faces)


def _asymmetric() -> Mesh:
    """A sphere with a long nose toward +x and a short bump toward +y."""
    s = _sphere()
    v = np.array(s.vertices)
    v *= (1.0 + 0.9 * np.exp(8 * (v[:, 0] - 1)) + 0.3 * np.exp(12 * (v[:, 1] - 1)))[:, None]
    return Mesh(v, s.faces)


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., :3].astype(float) @ [0.2126, 0.7152, 0.0722]


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    return xs.min(), xs.max(), ys.min(), ys.max()


FLAT = Lighting(ambient=1.0, lights=(), specular=0.0)


def test_the_lit_side_faces_the_light(renderer):
    front = View(azimuth=0, elevation=0)
    top_left = renderer.render(_sphere(), Scene(view=front))
    lum, mask = _luminance(top_left.image), top_left.mask
    h, w = mask.shape
    quadrant = np.zeros_like(mask)
    quadrant[: h // 2, : w // 2] = True
    assert lum[mask & quadrant].mean() > lum[mask & quadrant[::-1, ::-1]].mean() + 40
    right = Scene(view=front, lighting=Lighting(lights=(Light(direction=(1.0, 0.0, 0.3)),)))
    lit_right = renderer.render(_sphere(), right)
    lum = _luminance(lit_right.image)
    left_half = np.zeros_like(mask)
    left_half[:, : w // 2] = True
    assert lum[lit_right.mask & ~left_half].mean() > lum[lit_right.mask & left_half].mean() + 40


def test_an_asymmetric_mesh_is_neither_mirrored_nor_flipped(renderer):
    out = renderer.render(_asymmetric(), Scene(view=View(azimuth=0, elevation=0)))
    x0, x1, y0, y1 = _bbox(out.mask)
    ys, xs = np.nonzero(out.mask)
    # The thin nose (+x) stretches the outline to the right of the body's mass, the small
    # bump (+y) stretches it upward (row 0 is the top of the image).
    assert (x0 + x1) / 2 > xs.mean() + 10
    assert (y0 + y1) / 2 < ys.mean() - 2
    tip_rows = np.nonzero(out.mask[:, x1 - 3:])[0]
    assert abs(tip_rows.mean() - ys.mean()) < 10  # the nose points straight right


@pytest.mark.parametrize(
    "scene",
    [
        Scene(size=Size(pixels=300)),
        Scene(width=400, height=300, size=Size(pixels=123), view=View(azimuth=75, elevation=-35,
                                                                       roll=30)),
        Scene(size=Size(pixels=60), position=(-0.6, 0.5), view=View(fov=70, distance=2.0)),
        Scene(size=Size(degrees=5.0)),  # about 180 px on the default monitor
    ],
)
def test_object_size_matches_the_request_within_two_pixels(renderer, scene):
    out = renderer.render(_asymmetric(), scene)
    x0, x1, y0, y1 = _bbox(out.mask)
    want = scene.size.in_pixels(scene.width, scene.height)
    assert abs(max(x1 - x0 + 1, y1 - y0 + 1) - want) <= 2.0
    cx = (x0 + x1 + 1) / 2 / scene.width * 2 - 1
    cy = 1 - (y0 + y1 + 1) / 2 / scene.height * 2
    assert (cx, cy) == pytest.approx(scene.position, abs=4 / min(scene.width, scene.height))


def test_background_shows_where_the_object_is_not_and_the_mask_matches(renderer):
    scene = Scene(background=Background(color=(20, 200, 60)))
    out = renderer.render(_asymmetric(), scene)
    rgb = out.image[..., :3].astype(int)
    differs = np.abs(rgb - [20, 200, 60]).sum(axis=2) > 0
    assert np.all(rgb[out.coverage == 0] == [20, 200, 60])
    iou = (differs & out.mask).sum() / (differs | out.mask).sum()
    assert iou > 0.98
    assert np.all(out.image[..., 3] == 255)
    textured = scene.with_(background=Background(kind="marble", seed=2, tile=100))
    a = renderer.render(_asymmetric(), textured.with_(position=(-0.5, 0.0),
                                                      size=Size(pixels=150)))
    b = renderer.render(_asymmetric(), textured.with_(position=(0.5, 0.0),
                                                      size=Size(pixels=150)))
    neither = (a.coverage == 0) & (b.coverage == 0)
    assert np.array_equal(a.image[neither], b.image[neither])
    assert not np.array_equal(a.image[a.mask], b.image[a.mask])


def test_srgb_is_handled_both_ways(renderer):
    grey = renderer.render(_sphere(), Scene(lighting=FLAT, material=Material(color=(128, 90, 40))))
    assert np.all(grey.image[grey.mask & (grey.coverage == 255)][:, :3] == [128, 90, 40])
    half = Lighting(ambient=0.5, lights=(), specular=0.0)
    white = renderer.render(_sphere(), Scene(lighting=half, material=Material(
        color=(255, 255, 255))))
    # Half the light is half the linear intensity: sRGB 188, not 128.
    inside = white.image[white.coverage == 255][:, :3]
    assert np.all(np.abs(inside.astype(int) - 188) <= 1)


def test_multisampling_smooths_edges_and_can_be_turned_off(renderer):
    smooth = renderer.render(_sphere(), Scene(samples=4))
    hard = renderer.render(_sphere(), Scene(samples=0))
    assert np.any((smooth.coverage > 0) & (smooth.coverage < 255))
    assert set(np.unique(hard.coverage)) <= {0, 255}


def test_transparent_background_has_alpha_only_on_the_object(renderer):
    out = renderer.render(_sphere(), Scene(background=Background(kind="transparent")))
    alpha = out.image[..., 3]
    assert np.all(alpha[out.coverage == 0] == 0)
    assert np.all(alpha[out.coverage == 255] == 255)


def test_roll_turns_the_picture(renderer):
    b = trimesh.creation.box(extents=(2.0, 0.5, 0.5))
    bar = Mesh(b.vertices, b.faces)
    flat = renderer.render(bar, Scene(view=View(azimuth=0, elevation=0)))
    rolled = renderer.render(bar, Scene(view=View(azimuth=0, elevation=0, roll=90)))
    x0, x1, y0, y1 = _bbox(flat.mask)
    assert x1 - x0 > 3 * (y1 - y0)
    x0, x1, y0, y1 = _bbox(rolled.mask)
    assert y1 - y0 > 3 * (x1 - x0)


def test_camouflage_object_and_background_have_matching_texture_statistics(renderer):
    scene = camouflage(Scene(size=Size(fill=0.5), position=(0.3, -0.3)), "leafy", seed=4,
                       tile=120)
    out = renderer.render(_sphere(), scene)
    lum = _luminance(out.image)
    inside, outside = lum[out.coverage == 255], lum[out.coverage == 0]
    assert abs(inside.mean() - outside.mean()) < 0.12 * outside.mean()
    assert abs(inside.std() - outside.std()) < 0.25 * outside.std()
    bins = np.linspace(0, 255, 33)
    h_in = np.histogram(inside, bins)[0] / len(inside)
    h_out = np.histogram(outside, bins)[0] / len(outside)
    assert np.minimum(h_in, h_out).sum() > 0.75  # histogram intersection
    # The same statistic tells the textured object from a plain grey background.
    plain = renderer.render(_sphere(), scene.with_(background=Background()))
    lum = _luminance(plain.image)
    h_grey = np.histogram(lum[plain.coverage == 0], bins)[0] / (plain.coverage == 0).sum()
    h_obj = np.histogram(lum[plain.coverage == 255], bins)[0] / (plain.coverage == 255).sum()
    assert np.minimum(h_grey, h_obj).sum() < 0.5


def test_distractors_are_drawn_but_not_in_the_mask(renderer):
    base = camouflage(Scene(size=Size(fill=0.3)), "noise", seed=1, tile=80)
    alone = renderer.render(_sphere(), base)
    crowded = renderer.render(_sphere(), base.with_(distractors=base.distractors.__class__(
        count=5, seed=9)))
    assert not np.array_equal(alone.image, crowded.image)
    assert crowded.mask.sum() <= alone.mask.sum()
    assert len(blob(np.random.default_rng(0)).faces) == 1280


def test_textured_and_image_materials(renderer, tmp_path):
    checker = np.kron((np.indices((8, 8)).sum(axis=0) % 2) * 255, np.ones((16, 16)))
    path = tmp_path / "checker.png"
    Image.fromarray(np.stack([checker] * 3, axis=2).astype(np.uint8)).save(path)
    for material in (Material(kind="noise"), Material(kind="marble"), Material(kind="leafy"),
                     Material(kind="image", image=str(path), tile=50)):
        out = renderer.render(_sphere(), Scene(material=material))
        assert _luminance(out.image)[out.mask].std() > 10, material.kind
    bg = renderer.render(_sphere(), Scene(background=Background(kind="image", image=str(path)),
                                          size=Size(fill=0.2)))
    behind = bg.image[bg.coverage == 0][:, :3]
    # The checker covers the picture: both its black and its white squares show.
    assert np.mean(behind.max(axis=1) < 30) > 0.3 and np.mean(behind.min(axis=1) > 220) > 0.3


def test_rendering_is_deterministic(renderer):
    scene = camouflage(Scene(), "marble", seed=3, distractors=2)
    a = renderer.render(_asymmetric(), scene)
    b = renderer.render(_asymmetric(), scene)
    assert a.png() == b.png() and a.mask_png() == b.mask_png()


def test_identical_bytes_from_two_processes(tmp_path):
    code = ("import sys, trimesh; from toolkit.mesh import Mesh;"
            "from toolkit.rendering.renderer import render;"
            "from toolkit.rendering.scene import Scene, camouflage;"
            "s = trimesh.creation.icosphere(subdivisions=3);"
            "out = render(Mesh(s.vertices, s.faces), camouflage(Scene(), 'leafy', seed=2));"
            "open(sys.argv[1], 'wb').write(out.png())")
    for name in ("a.png", "b.png"):
        subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], check=True,
                       timeout=300)
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


def test_bad_input_is_refused_clearly(renderer, tmp_path):
    with pytest.raises(InputError, match="texture file not found"):
        renderer.render(_sphere(), Scene(material=Material(kind="image",
                                                           image=str(tmp_path / "no.png"))))
    with pytest.raises(InputError, match="no faces"):
        renderer.render(Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=int)), Scene())
    with pytest.raises(InputError, match="does not fit"):
        renderer.render(_sphere(), Scene(size=Size(pixels=16000),
                                         view=View(distance=1.1, fov=120)))
    with pytest.raises(InputError, match="at most"):
        renderer.render(_sphere(), Scene(samples=16))


def test_renderers_can_follow_each_other_in_one_thread():
    # A released renderer must leave the context usable (no deleted framebuffer bound).
    for kind in ("noise", "solid", "marble"):
        with Renderer() as r:
            out = r.render(_sphere(3), Scene(width=200, height=150,
                                             material=Material(kind=kind)))
            assert out.mask.any()
