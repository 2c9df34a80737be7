"""Each process of virtual morphogenesis shows its own effect."""

import numpy as np
import trimesh

from toolkit.mesh import Mesh
from toolkit.meshcheck import check
from toolkit.morphogenesis import (
    Death,
    Division,
    Genotype,
    Growth,
    Movement,
    Source,
    grow,
)

UP = (0.0, 0.0, 1.0)


def _angle_to(material: np.ndarray, direction) -> np.ndarray:
    d = np.asarray(direction, dtype=float)
    return np.arccos(np.clip(material @ (d / np.linalg.norm(d)), -1.0, 1.0))


def _cell_material(embryo) -> np.ndarray:
    m = embryo.material[embryo.mesh.faces].sum(axis=1)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def _genotype(**changes) -> Genotype:
    base = Genotype(sources=(Source(0, UP, 1.5), Source(1, UP, 1.5)),
                    growth=Growth(enabled=False), movement=Movement(enabled=False))
    return base.with_(**changes)


def test_division_adds_cells_where_the_morphogen_is_high():
    embryo = grow(_genotype(division=Division(sensitivity=6.0)), cycles=20, rng=0)
    angle = _angle_to(_cell_material(embryo), UP)
    near, far = np.sum(angle < 0.7), np.sum(angle > np.pi - 0.7)  # equal areas of tissue
    assert near > 2 * far, (near, far)
    assert embryo.cells > 20 and check(embryo.mesh).ok


def test_no_division_when_switched_off():
    embryo = grow(_genotype(division=Division(enabled=False),
                            growth=Growth(rate=0.25)), cycles=20, rng=0)
    ico = grow(_genotype(), cycles=0).mesh
    assert embryo.cells == 20 and np.array_equal(embryo.mesh.faces, ico.faces)


def test_growth_expands_the_tissue_near_sources():
    grown = grow(_genotype(growth=Growth()), cycles=30, rng=0)
    still = grow(_genotype(), cycles=30, rng=0)

    def area_near_and_far(embryo):
        angle = _angle_to(_cell_material(embryo), UP)
        areas = embryo.mesh.face_areas
        return areas[angle < 0.6].sum(), areas[angle > np.pi - 0.6].sum()

    (near, far), (near0, far0) = area_near_and_far(grown), area_near_and_far(still)
    assert near / near0 > 2.0  # the tissue at the source expanded, and far more than ...
    assert near / near0 > 2.0 * far / far0  # ... the tissue far from it (basal growth only)
    assert grown.mesh.vertices.mean(axis=0)[2] > 0.3  # the body moved toward the source


def _sphere(subdivisions=3) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(s.vertices, s.faces)


def test_movement_shifts_cells_up_the_gradient_and_keeps_correspondence():
    start = _sphere()
    still = _genotype(division=Division(enabled=False))
    resting = grow(still, cycles=15, start=start)  # relaxation alone moves vertices a little
    for speed, sign in ((0.05, 1.0), (-0.05, -1.0)):
        moved = grow(still.with_(movement=Movement(speed=speed)), cycles=15, start=start)
        assert moved.mesh.corresponds(start)
        shift = moved.mesh.vertices - resting.mesh.vertices
        # Tangential direction toward the source (+z) at each start vertex.
        p = start.vertices
        toward = np.array(UP) - p[:, 2:3] * p
        norm = np.linalg.norm(toward, axis=1)
        band = (norm > 0.3) & (p[:, 2] < 0.95)
        along = np.einsum("ij,ij->i", shift[band], toward[band] / norm[band, None])
        assert sign * along.mean() > 0.01, along.mean()
        assert np.mean(sign * along > 0) > 0.8


def test_death_makes_an_inward_dent_and_the_mesh_stays_closed():
    site = (1.0, 0.0, 0.0)
    base = Genotype().with_(sources=(*Genotype().sources[:4], Source(1, site, 1.5)))
    alive = grow(base, cycles=40, rng=3)
    # The site's concentration settles near 0.2; cells above 0.12 are doomed.
    dying = grow(base.with_(death=Death(enabled=True, threshold=0.12)), cycles=40, rng=3)

    def radius_at(embryo, lo, hi):
        v = embryo.mesh.vertices - embryo.mesh.vertices.mean(axis=0)
        a = _angle_to(embryo.material, site)
        return np.linalg.norm(v, axis=1)[(a >= lo) & (a < hi)].mean()

    assert radius_at(dying, 0, 0.25) < radius_at(alive, 0, 0.25) - 0.05
    assert radius_at(dying, 0, 0.25) < radius_at(dying, 0.5, 0.8)  # a dent, not a shrink
    report = check(dying.mesh)
    assert report.ok, report.problems()
    assert dying.cells < alive.cells  # dead cells were removed, not just moved
