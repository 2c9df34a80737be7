"""Erosion and sedimentation (toolkit.morphogenesis.weathering) on cubes, spheres and a rock."""

import numpy as np
import pytest
import trimesh

from conftest import pymeshlab_self_intersecting_faces
from toolkit.errors import InputError
from toolkit.io import read_mesh
from toolkit.mesh import Mesh
from toolkit.meshcheck import check
from toolkit.morphogenesis.tissue import Tissue
from toolkit.morphogenesis.topology import Topology
from toolkit.morphogenesis.weathering import (
    Weathering,
    durability_field,
    mean_curvature,
    weather,
)
from toolkit.phylogenesis.features import measure


def _cube() -> Mesh:
    box = trimesh.creation.box((2.0, 2.0, 2.0))
    for _ in range(4):
        box = box.subdivide()
    return Mesh(box.vertices, box.faces)


def _sphere(radius: float = 1.0) -> Mesh:
    sphere = trimesh.creation.icosphere(subdivisions=4)
    return Mesh(sphere.vertices * radius, sphere.faces)


def _weathered(mesh: Mesh, genes: Weathering, cycles: int, rng=1) -> Mesh:
    tissue = Tissue.from_mesh(mesh, 2)
    topology = Topology.of(tissue.faces, len(tissue.vertices))
    for _ in range(cycles):
        tissue = weather(tissue, topology, genes, rng)
    return tissue.mesh()


def _sound(mesh: Mesh) -> None:
    report = check(mesh)
    assert report.ok, report.problems()
    assert pymeshlab_self_intersecting_faces(mesh) == 0


def test_mean_curvature_of_a_sphere_is_one_over_its_radius():
    sphere = _sphere(2.0)
    h, area = mean_curvature(sphere.vertices, sphere.faces,
                             Topology.of(sphere.faces, len(sphere.vertices)))
    assert h == pytest.approx(0.5, rel=0.03)
    assert area.sum() == pytest.approx(sphere.area)


def test_a_cube_weathers_round_as_spheroidal_weathering_does():
    cube = _cube()
    worn = _weathered(cube, Weathering(enabled=True, erosion=0.01), 40)
    before, after = measure(cube), measure(worn)
    assert after["compactness"] > before["compactness"] + 0.12  # 0.81 -> about 0.97
    assert after["curvature_std"] < 0.5 * before["curvature_std"]
    _sound(worn)
    assert np.array_equal(worn.faces, cube.faces)  # the same cells, corresponding
    # Corners wear most, the middles of the faces least.
    radius0, radius1 = (np.linalg.norm(m.vertices, axis=1) for m in (cube, worn))
    corners = radius0 > np.sqrt(3.0) - 1e-9
    middles = radius0 < 1.0 + 1e-9
    assert corners.sum() == 8 and middles.sum() == 6
    assert (radius0 - radius1)[corners].min() > 4.0 * (radius0 - radius1)[middles].max()


def test_sedimentation_fills_a_dent_and_leaves_convex_surface_alone():
    sphere = _sphere()
    v = np.array(sphere.vertices)
    angle = np.arccos(v[:, 2].clip(-1.0, 1.0))
    dent = 0.2 * np.exp(-(angle / 0.3) ** 2)
    dented = Mesh(v * (1.0 - dent)[:, None], sphere.faces)
    genes = Weathering(enabled=True, erosion=0.0, sedimentation=0.01)
    filled = _weathered(dented, genes, 30)
    _sound(filled)
    pole = int(np.argmin(angle))
    r_before = np.linalg.norm(dented.vertices[pole])
    r_after = np.linalg.norm(filled.vertices[pole])
    assert r_after - r_before > 0.4 * (1.0 - r_before)  # much of the dent is filled in
    far = angle > 1.2  # convex sphere, away from the dent: nothing is deposited there
    drift = np.abs(np.linalg.norm(filled.vertices[far], axis=1) - 1.0)
    assert drift.max() < 2e-3
    assert measure(filled)["volume"] > measure(dented)["volume"]


def test_the_rock_weathers_into_a_related_rounder_rock():
    rock = read_mesh("stimuli/ancestors/rock.obj")
    worn = _weathered(rock, Weathering(enabled=True, durability=1.0), 10)
    _sound(worn)
    before, after = measure(rock), measure(worn)
    assert after["compactness"] > before["compactness"] + 0.05
    assert after["volume"] > 0.85 * before["volume"]  # still the same stone, worn
    moved = np.linalg.norm(worn.vertices - rock.vertices, axis=1)
    assert moved.mean() < 0.03 * before["extent"]


@pytest.mark.parametrize("name", ["gourd", "diamond", "mask", "apple", "cactus"])
def test_other_ancestors_stay_sound_when_weathered_hard(name):
    mesh = read_mesh(f"stimuli/ancestors/{name}.obj")
    _sound(_weathered(mesh, Weathering(enabled=True, erosion=0.005, sedimentation=0.0025,
                                       durability=1.0), 30))


def test_weather_is_pure():
    rock = read_mesh("stimuli/ancestors/rock.obj")
    tissue = Tissue.from_mesh(rock, 2)
    topology = Topology.of(tissue.faces, len(tissue.vertices))
    kept = tissue.vertices.copy()
    genes = Weathering(enabled=True, durability=1.0)
    a = weather(tissue, topology, genes, 7)
    b = weather(tissue, topology, genes, 7)
    assert np.array_equal(tissue.vertices, kept)  # the input is unchanged
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.faces, tissue.faces) and a.material is tissue.material
    assert weather(tissue, topology, Weathering(), 7) is tissue  # off by default
    # Without durability variation the seed plays no part.
    even = Weathering(enabled=True)
    assert np.array_equal(weather(tissue, topology, even, 1).vertices,
                          weather(tissue, topology, even, 2).vertices)


def test_durability_makes_hard_patches_stand_and_rocks_weather_differently():
    sphere = _sphere()
    tissue = Tissue.from_mesh(sphere, 2)
    z = durability_field(tissue.material, 0.5, 3)
    assert z.mean() == pytest.approx(0.0, abs=1e-12) and z.std() == pytest.approx(1.0)
    assert np.array_equal(z, durability_field(tissue.material, 0.5, 3))
    genes = Weathering(enabled=True, erosion=0.0005, sedimentation=0.0, durability=1.0)
    worn = _weathered(sphere, genes, 10, rng=3)
    retreat = 1.0 - np.linalg.norm(worn.vertices, axis=1)
    assert retreat[z < -1].mean() > 2.0 * retreat[z > 1].mean()  # soft wears, hard stands
    other = _weathered(sphere, genes, 10, rng=4)
    assert np.abs(other.vertices - worn.vertices).max() > 1e-3


def test_genes_are_validated_by_name():
    assert Weathering.from_dict({"enabled": True, "erosion": 0.01}).erosion == 0.01
    with pytest.raises(InputError, match=r"gene 'erosion' = 0.5 is out of range"):
        Weathering(erosion=0.5)
    with pytest.raises(InputError, match="unknown gene 'speed'"):
        Weathering.from_dict({"speed": 1.0})
