"""Luminance and contrast that reach the image: relighting each view to a per-exemplar target
(issue 15's photometric targets)."""

from __future__ import annotations

import numpy as np
import pytest
from stimset_recipes import SET, write_tiny

from conftest import run_embryo
from toolkit.morphogenesis import grow
from toolkit.rendering.renderer import render
from toolkit.rendering.scene import Light, Lighting, Scene
from toolkit.stimset.build import build
from toolkit.stimset.executors import Local
from toolkit.stimset.measures import image_measures, spread
from toolkit.stimset.photometry import directional_share, fit_lighting, lighting
from toolkit.stimset.recipe import read_recipe

BIMODAL = 'luminance = { kind = "bimodal", modes = [0.12, 0.40], sd = 0.02 }\n'
NORMAL = 'luminance = { kind = "normal", mean = 0.26, sd = 0.02 }\ncontrast = ' \
         '{ kind = "uniform", low = 0.2, high = 0.5 }\n'


@pytest.fixture(scope="module")
def embryo():
    return grow(rng=3, cycles=12).mesh


def shown(mesh, scene: Scene) -> dict:
    r = render(mesh, scene)
    return image_measures(r.image, r.coverage, scene.size.monitor)


def test_the_lighting_of_strength_one_at_its_own_share_is_the_scene_s_own():
    base = Lighting(ambient=0.3, lights=(Light(intensity=0.6), Light(intensity=0.2)))
    again = lighting(base, 1.0, directional_share(base))
    assert again.ambient == pytest.approx(0.3)
    assert [lamp.intensity for lamp in again.lights] == pytest.approx([0.6, 0.2])
    brighter = lighting(base, 2.0, 0.5)
    assert brighter.ambient == pytest.approx(1.1)
    assert [lamp.intensity for lamp in brighter.lights] == pytest.approx([0.825, 0.275])


@pytest.mark.parametrize("luminance, contrast", [(0.08, None), (0.45, None), (None, 0.25),
                                                 (None, 0.6), (0.3, 0.4)])
def test_relighting_reaches_the_luminance_and_contrast_asked(embryo, luminance, contrast):
    scene = Scene(width=96, height=96, samples=0)
    before = shown(embryo, scene)
    relit, record = fit_lighting(embryo, scene, luminance, contrast)
    after = shown(embryo, relit)
    assert record["beyond"] == []
    if luminance is not None:
        assert after["object_luminance"] == pytest.approx(luminance, abs=0.003)
    if contrast is not None:
        assert after["object_contrast"] == pytest.approx(contrast, abs=0.01)
    # Only the light changed: the object's outline and the backdrop are as they were.
    assert after["area_px"] == before["area_px"]
    assert after["background_luminance"] == pytest.approx(before["background_luminance"],
                                                          abs=1e-3)
    assert relit.view == scene.view and relit.material == scene.material


def test_a_camouflaged_object_is_relit_apart_from_its_clutter(embryo):
    # The object's mask excludes the distractors, so its own luminance is what is reached
    # (the distractors, lit by the same light, brighten with it).
    from toolkit.rendering.scene import camouflage

    scene = camouflage(Scene(width=96, height=96, samples=0), "leafy", 5, 40.0, distractors=3)
    before = shown(embryo, scene)
    relit, record = fit_lighting(embryo, scene, luminance=0.2)
    after = shown(embryo, relit)
    assert before["object_luminance"] < 0.15
    assert record["beyond"] == [] and after["object_luminance"] == pytest.approx(0.2, abs=0.003)


def test_a_luminance_beyond_the_allowed_light_takes_the_brightest_and_says_so(embryo):
    scene = Scene(width=64, height=64, samples=0)
    relit, record = fit_lighting(embryo, scene, luminance=0.999)
    assert record["beyond"] == ["luminance"]
    assert max(lamp.intensity for lamp in relit.lighting.lights) <= 10.0
    assert relit.lighting.ambient <= 2.0 + 1e-9
    assert shown(embryo, relit)["object_luminance"] < 0.999


@pytest.fixture(scope="module")
def lit(tmp_path_factory: pytest.TempPathFactory):
    base = tmp_path_factory.mktemp("lit")
    body = (SET.replace('category = "K"\nexemplars = 4\ntrain = 3\n',
                        f'category = "K"\nexemplars = 10\ntrain = 6\n{BIMODAL}')
            .replace('name = "L"\nexemplars = 4\ntrain = 3\n',
                     f'name = "L"\nexemplars = 10\ntrain = 6\n{NORMAL}')
            .replace("width = 48\nheight = 48", "width = 64\nheight = 64"))
    recipe = write_tiny(base, body=body)
    lineage = (base / "lineage.toml").read_text().replace("children = 5", "children = 12")
    (base / "lineage.toml").write_text(lineage)
    with Local(1) as executor:
        return build(read_recipe(recipe), base / "set", executor)


def test_every_image_shows_its_exemplar_s_drawn_luminance_and_contrast(lit):
    by_id = {e.id: e for e in lit.exemplars}
    for s in lit.stimuli:
        targets = by_id[s.exemplar].targets
        assert s.measures["object_luminance"] == pytest.approx(targets["luminance"], abs=0.004)
        if "contrast" in targets:
            assert s.measures["object_contrast"] == pytest.approx(targets["contrast"],
                                                                  abs=0.02)
    dark_and_bright = spread(np.array([s.measures["object_luminance"]
                                       for s in lit.select("K")]))
    assert dark_and_bright["bimodality"] > 5 / 9 and dark_and_bright["modes_ratio"] >= 2.5
    assert spread(np.array([s.measures["object_luminance"]
                            for s in lit.select("L")]))["bimodality"] < 5 / 9


def test_the_manifest_s_scene_renders_each_relit_image_again(lit):
    from toolkit.io import read_mesh

    for s in lit.stimuli[::7]:
        scene = Scene.from_dict(s.scene)
        again = render(read_mesh(lit.path(f"meshes/{s.exemplar}.obj")), scene).png()
        assert again == lit.path(s.image).read_bytes(), s.id


@pytest.mark.parametrize("target, message", [
    ('luminance = { kind = "uniform", low = 0.2, high = 1.2 }', "expected values between 0 "
     "and 1"),
    ('luminance = { kind = "bimodal" }', "needs modes and sd"),
    ('contrast = { kind = "normal", mean = -0.5, sd = 0.1 }', "expected values between 0 and "
     "4"),
])
def test_bad_photometric_targets_are_one_line_and_status_2(tmp_path, target, message):
    recipe = write_tiny(tmp_path, body=SET.replace('name = "L"\n', f'name = "L"\n{target}\n'))
    result = run_embryo("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not (tmp_path / "out").exists()


def test_a_contrast_needs_a_lamp(tmp_path):
    recipe = write_tiny(tmp_path, "[rendering.scene.lighting]\nlights = []\n",
                        body=SET.replace('name = "L"\n', 'name = "L"\ncontrast = { kind = '
                                         '"uniform", low = 0.2, high = 0.4 }\n'))
    result = run_embryo("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")
    assert result.returncode == 2 and "from a lamp" in result.stderr, result.stderr
    assert not (tmp_path / "out").exists()


def test_the_luminance_recipe_is_valid():
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "stimuli" / "recipes" / "luminance.toml"
    k, other = read_recipe(path).recipe.categories
    assert k.photometric == ("luminance",) and other.photometric == ("luminance", "contrast")
    assert k.luminance.modes[1] / k.luminance.modes[0] >= 2.5
    assert sum(k.luminance.modes) / 2 == pytest.approx(other.luminance.mean)
