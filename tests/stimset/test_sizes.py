"""Size that reaches the image: per-exemplar targets, a world scale, and what each image
shows measured from its pixels (issue 15)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from stimset_recipes import SET, write_tiny

from conftest import run_embryo
from toolkit.io import read_mesh
from toolkit.mesh import icosahedron
from toolkit.phylogenesis.features import measure
from toolkit.rendering.renderer import render
from toolkit.rendering.scene import Scene, SceneError, Size
from toolkit.stimset.build import build
from toolkit.stimset.executors import Local
from toolkit.stimset.measures import image_measures, image_similarity, spread
from toolkit.stimset.recipe import read_recipe

ROOT = Path(__file__).resolve().parents[2]
BIMODAL = 'image_size = { kind = "bimodal", modes = [18.0, 34.0], sd = 1.0 }\n'
NORMAL = ('image_size = { kind = "normal", mean = 26.0, sd = 2.0 }\n'
          'feature = "size"\ntarget = { kind = "uniform" }\n')


def sized_body(k: str = BIMODAL, other: str = NORMAL) -> str:
    """The tiny recipe with image-size targets on K and L, 64-pixel images, 12 exemplars."""
    return (SET.replace('category = "K"\nexemplars = 4\ntrain = 3\n',
                        f'category = "K"\nexemplars = 12\ntrain = 8\n{k}')
            .replace('name = "L"\nexemplars = 4\ntrain = 3\n',
                     f'name = "L"\nexemplars = 12\ntrain = 8\n{other}')
            .replace("width = 48\nheight = 48", "width = 64\nheight = 64"))


@pytest.fixture(scope="module")
def sized(tmp_path_factory: pytest.TempPathFactory):
    base = tmp_path_factory.mktemp("sized")
    recipe = write_tiny(base, body=sized_body())
    lineage = (base / "lineage.toml").read_text().replace("children = 5", "children = 16")
    (base / "lineage.toml").write_text(lineage)
    with Local(1) as executor:
        return build(read_recipe(recipe), base / "set", executor)


def mask_sizes(stimset, category: str) -> np.ndarray:
    """sqrt of each image's mask area, read from the mask files themselves."""
    out = []
    for s in stimset.select(category):
        with Image.open(stimset.path(s.mask)) as mask:
            out.append(np.sqrt((np.asarray(mask) >= 128).sum()))
    return np.array(out)


def test_a_bimodal_image_size_target_reaches_the_masks(sized):
    bimodal, unimodal = spread(mask_sizes(sized, "K")), spread(mask_sizes(sized, "L"))
    assert bimodal["bimodality"] > 5 / 9 and bimodal["modes_ratio"] >= 1.6
    assert unimodal["bimodality"] < 5 / 9
    assert abs(bimodal["mean"] - unimodal["mean"]) < 0.1 * unimodal["mean"]


def test_every_view_of_an_exemplar_has_its_size_and_each_role_follows_the_target(sized):
    for role in ("train", "test"):
        extents = {}
        for s in sized.select("K", role):
            extents.setdefault(s.exemplar, set()).add(s.scene["size"]["pixels"])
        assert all(len(v) == 1 for v in extents.values())
        values = sorted(v.pop() for v in extents.values())
        half = len(values) // 2
        assert max(values[:half]) < 26.0 < min(values[half:])  # half in each mode


def test_the_manifest_records_what_each_image_shows_and_every_mesh_feature(sized):
    for s in sized.stimuli[:6]:
        with Image.open(sized.path(s.image)) as image, Image.open(sized.path(s.mask)) as mask:
            again = image_measures(np.asarray(image.convert("RGBA")), np.asarray(mask),
                                   Scene().size.monitor)
        assert again == s.measures
        assert s.measures["area_px"] > 0 and -0.2 < s.measures["x"] < 0.2
        assert s.measures["background_contrast"] == pytest.approx(0.0, abs=1e-12)  # solid
    for e in sized.exemplars[:3]:
        assert e.features == measure(read_mesh(sized.path(e.mesh)))


def test_image_measures_of_a_known_picture():
    image = np.zeros((40, 60, 4), np.uint8)
    image[..., 3] = 255
    image[..., :3] = 255  # white backdrop
    image[10:20, 30:50, :3] = 0  # a black 10 x 20 object, right of centre, above it
    coverage = np.zeros((40, 60), np.uint8)
    coverage[10:20, 30:50] = 255
    got = image_measures(image, coverage, Scene().size.monitor)
    assert got["area_px"] == 200 and got["extent_px"] == 20.0
    assert got["size_px"] == pytest.approx(np.sqrt(200))
    assert got["x"] == pytest.approx((40 / 60) * 2 - 1) and got["y"] == pytest.approx(0.25)
    assert got["object_luminance"] == 0.0 and got["background_luminance"] == pytest.approx(1.0)
    assert got["extent_deg"] == pytest.approx(Scene().size.monitor.degrees_for_pixels(20))
    empty = image_measures(image, np.zeros_like(coverage), Scene().size.monitor)
    assert empty["area_px"] == 0 and empty["size_px"] is None


def _square(left: int, size: int = 20, shade: int = 90) -> np.ndarray:
    image = np.zeros((64, 64, 4), np.uint8)  # a transparent backdrop
    image[20:20 + size, left:left + size] = (shade, shade, shade, 255)
    return image


def test_image_similarity_of_known_pictures():
    a = _square(10)
    assert image_similarity(a, a) == {"ssim": 1.0, "silhouette_iou": 1.0}
    moved = image_similarity(a, _square(20))  # half the square slid past the other
    assert moved["silhouette_iou"] == pytest.approx(200 / 600) and moved["ssim"] < 0.9
    apart = image_similarity(a, _square(40))
    assert apart["silhouette_iou"] == 0.0 and apart["ssim"] < moved["ssim"]
    with pytest.raises(ValueError, match="same shape"):
        image_similarity(a, a[:32])


def test_at_a_world_scale_image_size_follows_object_size():
    scene = Scene(width=128, height=128, samples=0, size=Size(pixels_per_unit=20.0))
    small, large = icosahedron(), icosahedron()
    large = type(large)(large.vertices * 1.5, large.faces)
    extents = []
    for mesh in (small, large):
        rendering = render(mesh, scene)
        extents.append(image_measures(rendering.image, rendering.coverage,
                                      scene.size.monitor)["extent_px"])
    assert extents[1] / extents[0] == pytest.approx(1.5, rel=0.08)
    assert extents[0] == pytest.approx(2 * 20.0, rel=0.15)  # the icosahedron's radius is 1
    fill = render(small, scene.with_(size=Size(fill=0.5)))
    filled = render(large, scene.with_(size=Size(fill=0.5)))
    assert fill.mask.sum() == pytest.approx(filled.mask.sum(), rel=0.02)  # normalised


def test_two_sizes_at_once_are_refused():
    with pytest.raises(SceneError, match="pixels and pixels_per_unit"):
        Size(pixels=100.0, pixels_per_unit=3.0)


@pytest.mark.parametrize(("k", "extra", "message"), [
    ('image_size = { kind = "bimodal", modes = [18.0, 34.0] }\n', "",
     "image_size kind 'bimodal' needs sd"),
    ('image_size = { kind = "normal", mean = 60.0, sd = 9.0 }\n', "",
     "expected extents from 1 px to the image's smaller side, 64 px"),
    (BIMODAL, "[rendering.scene.size]\npixels_per_unit = 20.0\n",
     "'rendering.scene.size.pixels_per_unit' sets it too"),
    ('image_size = { kind = "normal", mean = 20.0, sd = 2.0, size = 3 }\n', "",
     "unknown setting 'categories[0].image_size.size'"),
])
def test_bad_image_size_targets_are_one_line_and_status_2(tmp_path, k, extra, message):
    recipe = write_tiny(tmp_path, extra, body=sized_body(k=k))
    result = run_embryo("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not (tmp_path / "out").exists()


def test_the_bimodal_size_recipe_is_valid():
    path = ROOT / "stimuli" / "recipes" / "bimodal-size.toml"
    k, other = read_recipe(path).recipe.categories
    assert k.image_size.kind == "bimodal" and other.image_size.kind == "normal"
    assert k.image_size.modes[1] / k.image_size.modes[0] >= 1.6
    assert sum(k.image_size.modes) / 2 == other.image_size.mean


def test_a_world_scale_in_a_recipe(tmp_path):
    recipe = write_tiny(tmp_path, "[rendering.scene.size]\npixels_per_unit = 9.0\n")
    with Local(1) as executor:
        stimset = build(read_recipe(recipe), tmp_path / "set", executor)
    for s in stimset.stimuli:
        size = measure(read_mesh(stimset.path(f"meshes/{s.exemplar}.obj")))["extent"]
        assert s.measures["extent_px"] == pytest.approx(9.0 * size, rel=0.25)


def test_the_set_report_is_part_of_the_set_and_opens_in_chromium(sized, tmp_path):
    page = sized.path("report/index.html")
    assert "report/index.html" in sized.files and "report/image-sizes.png" in sized.files
    text = page.read_text()
    for name in ("contact-sheet-K.png", "contact-sheet-L.png", "image-sizes.png",
                 "mesh-features.png", "shape-distances.png", "dendrogram.png"):
        assert f'src="{name}"' in text, name
    images = (sized.root / "report" / "images.csv").read_text().splitlines()
    assert len(images) == 1 + len(sized.stimuli) and "object_luminance" in images[0]
    check = subprocess.run([sys.executable, str(ROOT / "scripts" / "check_report.py"),
                            str(page)], capture_output=True, text=True, timeout=180)
    assert check.returncode == 0 and "all 6 figures shown" in check.stdout, check.stderr
    again = run_embryo("report", str(sized.root), "--out", str(tmp_path / "r"))
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "r" / "image-sizes.png").read_bytes() == \
        sized.path("report/image-sizes.png").read_bytes()
    refused = run_embryo("report", str(sized.root), "--out", str(sized.root / "report"))
    assert refused.returncode == 2 and "hashed files" in refused.stderr


def test_the_report_shows_the_pool_a_category_was_selected_from(sized):
    from toolkit.stimset.report import _categories_recipe, _pools

    pools = _pools(sized.root, sized.categories, _categories_recipe(sized.recipe))
    assert list(pools) == ["L"] and len(pools["L"]) >= 16  # every candidate, grown or not
    chosen = sorted(e.features["size"] for e in sized.exemplars if e.category == "L")
    assert set(np.round(chosen, 9)) <= set(np.round(pools["L"], 9))
