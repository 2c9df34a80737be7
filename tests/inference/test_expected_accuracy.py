"""The fragment ideal observer's expected accuracy on a stimulus set (the set report's), on
categories a glance tells apart and on categories that are one shape."""

from __future__ import annotations

import pytest
import trimesh

from conftest import run_embryo
from toolkit.inference.study import expected_accuracy
from toolkit.stimset.build import build
from toolkit.stimset.executors import Local
from toolkit.stimset.recipe import read_recipe

SET = """\
name = "shapes"
seed = 4
[[categories]]
name = "K"
source = "meshes"
paths = ["{k}/*.obj"]
exemplars = 6
train = 4
[[categories]]
name = "L"
source = "meshes"
paths = ["{l}/*.obj"]
exemplars = 6
train = 4
[rendering]
views_train = 2
views_test = 2
[rendering.scene]
width = 96
height = 96
samples = 0
[rendering.vary]
azimuth = [0.0, 60.0]
elevation = [0.0, 20.0]
[counterbalance]
keys = ["f", "j"]
"""


def write_shapes(folder, name, make):
    (folder / name).mkdir()
    for i in range(6):
        make(i).export(folder / name / f"{name}{i}.obj")


def balls(i):
    return trimesh.creation.icosphere(subdivisions=3, radius=1.0 + 0.05 * i)


def boxes(i):
    return trimesh.creation.box(extents=(2.0, 1.2 + 0.05 * i, 0.8))


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    base = tmp_path_factory.mktemp("shapes")
    write_shapes(base, "balls", balls)
    write_shapes(base, "boxes", boxes)
    write_shapes(base, "more_balls", balls)
    out = {}
    for name, (k, ell) in {"apart": ("balls", "boxes"), "alike": ("balls", "more_balls")}.items():
        recipe = base / f"{name}.toml"
        recipe.write_text(SET.format(k=k, l=ell))
        with Local(1) as executor:
            out[name] = build(read_recipe(recipe), base / name, executor)
    return out


def test_categories_a_glance_tells_apart_are_told_apart(sets):
    observer = expected_accuracy(sets["apart"])
    assert observer["test_images"] == 8 and observer["chance"] == 0.5
    assert observer["accuracy"] >= 0.9 and set(observer["per_category"]) == {"K", "L"}


def test_categories_of_one_shape_leave_it_at_chance(sets):
    # The same six balls in both categories, seen from the same range of views.
    assert expected_accuracy(sets["alike"])["accuracy"] <= 0.75


def test_embryo_report_shows_it(sets, tmp_path):
    result = run_embryo("report", str(sets["apart"].root), "--out", str(tmp_path / "r"))
    assert result.returncode == 0, result.stderr
    assert "ideal observer: 1.000 of 8 novel test images" in result.stdout
    table = (tmp_path / "r" / "ideal-observer.csv").read_text().splitlines()
    assert table[0].startswith("test images,accuracy") and len(table) == 4  # all, K, L
    assert "labels 1.000 of the 8 test images" in (tmp_path / "r" / "index.html").read_text()
    quick = run_embryo("report", str(sets["apart"].root), "--out", str(tmp_path / "q"),
                       "--no-observer")
    assert quick.returncode == 0 and "ideal observer" not in quick.stdout
    assert not (tmp_path / "q" / "ideal-observer.csv").exists()
