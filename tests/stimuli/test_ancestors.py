"""The six committed ancestors of Figure 4 (stimuli/ancestors/) and the script that makes them."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from conftest import pymeshlab_self_intersecting_faces
from toolkit.io import read_mesh
from toolkit.meshcheck import check
from toolkit.phylogenesis.features import measure

ROOT = Path(__file__).resolve().parents[2]
FOLDER = ROOT / "stimuli" / "ancestors"
NAMES = ("gourd", "diamond", "mask", "apple", "rock", "cactus")


def _script(name="make_ancestors"):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", NAMES)
def test_each_ancestor_is_a_sound_even_unit_sized_solid(name):
    mesh = read_mesh(FOLDER / f"{name}.obj")
    report = check(mesh)
    assert report.ok, report.problems()  # closed, outward, genus 0, no slivers or crossings
    assert report.min_angle >= 10.0
    assert pymeshlab_self_intersecting_faces(mesh) == 0
    assert 2000 <= len(mesh.faces) <= 6000
    side = np.ptp(mesh.vertices, axis=0)
    assert side.max() == pytest.approx(2.0)
    assert np.allclose(mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0), 0.0)
    areas = mesh.face_areas
    assert areas.std() / areas.mean() < 0.35  # cells of about one size


def test_the_ancestors_differ_in_character():
    features = {n: measure(read_mesh(FOLDER / f"{n}.obj")) for n in NAMES}
    assert 0.5 <= features["rock"]["compactness"] <= 0.7  # jagged
    assert features["apple"]["compactness"] > 0.95  # round
    assert features["mask"]["flatness"] > 3.0  # a plate
    assert features["cactus"]["compactness"] < 0.6  # a column with arms
    assert features["gourd"]["elongation"] > 1.3  # two bulbs one above the other
    sides = {n: np.sort(np.ptp(read_mesh(FOLDER / f"{n}.obj").vertices, axis=0)) for n in NAMES}
    assert sides["mask"][0] < 0.6 * sides["mask"][1]


def test_the_diamonds_facets_are_flat():
    mesh = read_mesh(FOLDER / "diamond.obj")
    normals = mesh.face_normals
    # Each face lies in one of the 57 facet planes of the cut: few distinct normals.
    distinct = np.unique(np.round(normals, 6), axis=0)
    assert len(distinct) == 57
    offsets = np.round(np.einsum("ij,ij->i", normals, mesh.vertices[mesh.faces[:, 0]]), 6)
    planes = np.unique(np.column_stack([np.round(normals, 6), offsets]), axis=0)
    assert len(planes) == 57


def test_the_script_reproduces_the_committed_files(tmp_path):
    script = _script()
    assert tuple(script.NAMES) == NAMES
    # The two ways ancestors are made: a faceted polytope and a contoured implicit solid. The
    # polytope's vertices are exact; its facets' triangulation is not unique (their points lie
    # on a grid, four on a circle), and SciPy 1.17's Qhull picked other diagonals than the one
    # that made the committed file, so it is held to the same vertices and the same surface.
    # The contoured solid's isotropic remeshing (pymeshlab) gave a different triangulation on
    # a fresh machine under load, so it is held to the same surface: sound, and every point of
    # either surface within 2 % of the size (two thirds of a cell) of the other. The remeshing
    # keeps each within a quarter of a cell of the contour they share (its maxsurfdist); the
    # distance is to the other's triangles, not its vertices, so a triangulation of other
    # diagonals or sizes is not mistaken for another shape.
    diamond, kept = script.make("diamond"), read_mesh(FOLDER / "diamond.obj")
    assert np.array_equal(diamond.vertices, kept.vertices) and check(diamond).ok
    assert len(diamond.faces) == len(kept.faces)
    assert np.isclose(diamond.volume, kept.volume, rtol=1e-12)
    assert np.isclose(diamond.area, kept.area, rtol=1e-12)

    made, committed = script.make("gourd"), read_mesh(FOLDER / "gourd.obj")
    assert check(made).ok
    size = np.ptp(committed.vertices, axis=0).max()
    assert _script("figure4_numbers").hausdorff(made, committed) < 0.02 * size
