"""Camouflaged sets: clean renders beside each image, fragments cut and measured on them,
controls as uninformative as the images allow, three categories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import run_embryo
from toolkit.errors import InputError
from toolkit.inference.fragments import binary, load_luminance, ncc_max
from toolkit.inference.informativeness import best_thresholds, chance_mi
from toolkit.inference.study import (
    FragmentSettings,
    image_features,
    measured_images,
    select_fragments,
)
from toolkit.stimset.build import build
from toolkit.stimset.executors import Local
from toolkit.stimset.manifest import load_set, verify
from toolkit.stimset.recipe import read_recipe

LINEAGE = """\
seed = 4
division_until = 1
[ancestor]
kind = "icosahedron"
[[generations]]
children = 3
cycles = 8
differentiate = 3
mutation = 6.0
[[generations]]
children = 4
cycles = 2
"""

SET = """\
name = "camo"
seed = 3
lineage = "lineage.toml"
[[categories]]
name = "K"
exemplars = 4
train = 3
[[categories]]
name = "L"
exemplars = 4
train = 3
[[categories]]
name = "M"
exemplars = 4
train = 3
[rendering]
views_train = 2
views_test = 1
camouflage = true
[rendering.scene]
width = 96
height = 96
samples = 0
[rendering.vary]
azimuth = [0.0, 60.0]
fill = [0.6, 0.7]
[counterbalance]
keys = ["a", "s", "d"]
"""


@pytest.fixture(scope="module")
def camo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("camo")
    (base / "lineage.toml").write_text(LINEAGE)
    (base / "camo.toml").write_text(SET)
    with Local(2) as executor:
        build(read_recipe(base / "camo.toml"), base / "set", executor)
    return base / "set"


def test_every_camouflaged_image_has_a_clean_render_of_its_view(camo):
    stimset = load_set(camo)
    assert all(s.clean == f"clean/{s.id}.png" for s in stimset.stimuli)
    for s in stimset.stimuli[:3]:
        assert s.clean in stimset.files  # hashed like every file of the set
        shown = np.asarray(Image.open(stimset.path(s.image)).convert("L"), dtype=float)
        clean = np.asarray(Image.open(stimset.path(s.clean)).convert("L"), dtype=float)
        mask = np.asarray(Image.open(stimset.path(s.mask)).convert("L")) >= 128
        assert shown.shape == clean.shape
        # the clean render's background is the plain default, the camouflage's is textured
        assert clean[~mask].std() < 1.0 < shown[~mask].std()
        # the same view at the same size and place: the object covers the same pixels
        assert abs((clean[mask] != clean[0, 0]).mean() - 1.0) < 0.05
    assert measured_images(stimset, "auto") == "clean"
    # a person sees the objects on the clean contact sheets, in the set's report too
    assert {"sheets/K-clean.png", "sheets/M-clean.png"} <= set(stimset.files)
    assert 'src="contact-sheet-K-without-camouflage.png"' in (
        camo / "report" / "index.html").read_text()
    (camo / stimset.stimuli[0].clean).rename(camo / "moved.png")
    try:
        assert verify(stimset) == [f"missing: {stimset.stimuli[0].clean}"]
    finally:
        (camo / "moved.png").rename(camo / stimset.stimuli[0].clean)


def test_fragments_are_cut_from_and_measured_on_the_clean_renders(camo, tmp_path):
    stimset = load_set(camo)
    settings = FragmentSettings(k=3, sizes=(16, 24), candidates=60, min_std=0.04)
    informative, controls = select_fragments(stimset, settings)
    assert informative.meta["images"] == "clean"
    assert controls is not None and max(controls.mi) <= controls.meta["control_mi"]
    shown = select_fragments(stimset, FragmentSettings(**{**settings.__dict__,
                                                          "images": "shown"}))[0]
    assert shown.meta["images"] == "shown" and shown.fragments != informative.fragments
    # a shown image's features are those of its clean render
    s = stimset.select(role="test")[0]
    features = image_features(stimset, informative, [stimset.files[s.image]], tmp_path / "c")
    expected = binary(ncc_max([load_luminance(stimset.path(s.clean))], informative.fragments,
                              progress=None), informative.thresholds)[0]
    np.testing.assert_array_equal(features[stimset.files[s.image]], expected)
    result = run_embryo("fragments", "select", str(camo), "--out", str(tmp_path / "f"),
                        "--k", "3", "--sizes", "16,24", "--candidates", "60",
                        "--min-std", "0.04")
    assert result.returncode == 0, result.stderr
    assert "3 fragments on the clean renders" in result.stdout


def test_clean_fragments_on_a_set_without_clean_renders_are_refused(tmp_path):
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "stimset"))
    from stimset_recipes import write_tiny

    with Local(1) as executor:
        plain = build(read_recipe(write_tiny(tmp_path)), tmp_path / "set", executor)
    assert measured_images(plain, "auto") == "shown"
    with pytest.raises(InputError, match="has no clean renders"):
        select_fragments(plain, FragmentSettings(images="clean"))
    bad = run_embryo("fragments", "select", str(plain.root), "--out", str(tmp_path / "f"),
                     "--images", "clean")
    assert bad.returncode == 2 and "no clean renders" in bad.stderr


def test_chance_information_is_what_shuffled_labels_reach():
    rng = np.random.default_rng(0)
    scores = rng.random((60, 200))
    labels = np.repeat(["K", "L", "M"], 20)
    bound = chance_mi(scores, labels, rng=1)
    _, mi = best_thresholds(scores, labels)
    # random scores carry no information, yet the best threshold of each reaches some
    assert 0.03 < bound < 0.2 and abs(np.median(mi) - bound) < 0.03
    assert chance_mi(scores, labels, rng=1) == bound  # a pure function of its seed


@pytest.mark.slow
def test_three_camouflaged_categories_run_through_sessions_and_the_analysis(tmp_path):
    """The main job on a camouflaged 3-category recipe: build, fragments (on the clean
    renders), a simulated participant in the PsychoPy task, the analysis and its report."""
    (tmp_path / "lineage.toml").write_text(LINEAGE)
    (tmp_path / "camo.toml").write_text(SET)
    out = tmp_path / "out"
    result = run_embryo("demo", "--out", str(out), "--recipe", str(tmp_path / "camo.toml"),
                        "--participants", "1")
    assert result.returncode == 0, result.stderr
    assert "RuntimeWarning" not in result.stderr
    import json

    import pandas as pd

    meta = json.loads((out / "fragments" / "selection.json").read_text())["meta"]
    assert meta["images"] == "clean" and meta["categories"] == ["K", "L", "M"]
    subjects = pd.read_csv(out / "report" / "subjects.csv")
    assert subjects["n_test"].tolist() == [3, 3]  # one test exemplar of each, one view
    trials = pd.read_csv(out / "report" / "test-trials.csv")
    assert {"posterior_K", "posterior_L", "posterior_M"} <= set(trials.columns)
    assert sorted(set(trials["category"])) == ["K", "L", "M"]
    page = (out / "report" / "index.html").read_text()
    for part in ("contact-sheet-category-M.png", "model-against-behaviour.png",
                 "item-effects.png", "confusion-matrices.png"):
        assert part in page
