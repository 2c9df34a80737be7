"""Each process of virtual morphogenesis shows its own effect."""

import numpy as np
import trimesh

from toolkit.mesh import Mesh
from toolkit.meshcheck import check
from toolkit.morphogenesis import (
    Death,
    Division,
    Elongation,
    Genotype,
    Growth,
    Movement,
    Plant,
    Source,
    grow,
)
from toolkit.morphogenesis.mechanics import wall_ahead
from toolkit.phylogenesis.features import measure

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


# -- the oriented processes: each shows its own effect on a measure ----------------------------

SIDE = (1.0, 0.0, 0.0)


def _body(*sources, **genes) -> Genotype:
    """A small body (one weak lobe, movement) plus the given sources."""
    base = Genotype(sources=(Source(0, UP, 0.8), Source(1, (0.0, 0.9, 0.44), 1.0), *sources))
    return base.with_(**genes)


def test_elongation_grows_a_limb_that_keeps_its_width():
    plain = grow(_body(), cycles=30, rng=0)
    limbed = grow(_body(Source(2, SIDE, 2.0, 0.3)), cycles=30, rng=0)
    length = limbed.mesh.vertices @ np.asarray(SIDE)
    assert length.max() > 2.0 * (plain.mesh.vertices @ np.asarray(SIDE)).max()
    # Far out along the limb its cross-section is narrow: a limb, not a dome.
    tip = limbed.mesh.vertices[length > 0.6 * length.max()]
    width = np.ptp(tip[:, 1:], axis=0).max()
    assert width < 0.5 * (length.max() - length.min() - 2.0) + 1.0
    assert measure(limbed.mesh)["obb_elongation"] > 1.5 * measure(plain.mesh)["obb_elongation"]
    assert check(limbed.mesh).ok


def test_elongation_switched_off_grows_no_limb():
    off = grow(_body(Source(2, SIDE, 2.0, 0.3), elongation=Elongation(enabled=False)),
               cycles=30, rng=0)
    plain = grow(_body(), cycles=30, rng=0)
    assert np.isclose(measure(off.mesh)["obb_elongation"],
                      measure(plain.mesh)["obb_elongation"], rtol=0.05)


def _tip(mesh: Mesh) -> tuple[float, float]:
    """A limb along +x: its far end's width in the fork plane (x, z) over its width across
    it, and how far the midline (z near the tip's middle) stops short of the tip."""
    v = mesh.vertices
    x = v[:, 0]
    tip = v[x > 0.8 * x.max()]
    midline = np.abs(v[:, 2] - np.median(tip[:, 2])) < 0.1
    return float(np.ptp(tip[:, 2]) / np.ptp(tip[:, 1])), float(x.max() - x[midline].max())


def test_a_long_limb_forks_into_two_branches():
    limb = Source(2, SIDE, 2.0, 0.3)
    straight = grow(_body(limb, elongation=Elongation(fork=0.0)), cycles=40, rng=1)
    forked = grow(_body(limb, elongation=Elongation(fork=0.55)), cycles=40, rng=1)
    flat, cleft = _tip(forked.mesh)
    assert flat > 2.0 and cleft > 0.15, (flat, cleft)  # two prongs with a cleft between
    flat, cleft = _tip(straight.mesh)
    assert flat < 1.3 and cleft < 0.05, (flat, cleft)  # one round tip
    assert measure(forked.mesh)["convexity"] < measure(straight.mesh)["convexity"] - 0.1
    assert check(forked.mesh).ok


def test_flattening_grows_a_thin_plate():
    winged = grow(_body(Source(3, SIDE, 2.0, 0.3)), cycles=30, rng=0)
    mesh = winged.mesh
    out = mesh.vertices @ np.asarray(SIDE)
    outer = np.flatnonzero(out > 0.5 * (out.max() + 1.0))  # the outer part of the outgrowth
    # Thickness: from each vertex straight back through the solid to its other face.
    hit, thickness = wall_ahead(mesh.vertices, -mesh.vertex_normals, np.full(len(out), 2.0),
                                outer)
    plate = mesh.vertices[outer]
    width = np.linalg.svd(plate - plate.mean(axis=0), compute_uv=False)[:2] / np.sqrt(len(plate))
    assert out.max() > 1.8
    assert len(hit) > 0.8 * len(outer)
    # Straight through the plate's faces (the lower quartile: at its rim the probe runs along
    # the plate instead) it is well under half as thick as it is wide (4 s.d., about the width).
    assert np.percentile(thickness, 25) < 0.4 * 4.0 * width.min()
    assert check(mesh).ok


def test_invagination_folds_a_pocket_deeper_than_it_is_wide():
    embryo = grow(_body(Source(4, SIDE, 1.6, 0.2)), cycles=40, rng=1)
    d = np.asarray(SIDE)
    v = embryo.mesh.vertices
    angle = _angle_to(embryo.material, SIDE)
    surface = (v @ d)[(angle > 0.5) & (angle < 0.7)].mean()  # the surface around the mouth
    pit = v[angle < 0.4]
    depth = surface - (pit @ d).min()
    half_way = pit[(pit @ d) < surface - 0.5 * depth]
    lateral = half_way - np.outer(half_way @ d, d)
    width = 2.0 * np.linalg.norm(lateral - lateral.mean(axis=0), axis=1).max()
    assert depth > width > 0, (depth, width)
    assert check(embryo.mesh).ok


def test_plant_mode_moves_cells_only_by_growth():
    start = _sphere()
    genes = _body(division=Division(enabled=False), growth=Growth(),
                  movement=Movement(speed=0.1))
    plant = grow(genes.with_(plant=Plant(enabled=True)), cycles=1, start=start)
    animal = grow(genes, cycles=1, start=start)
    normals = Mesh(start.vertices, start.faces).vertex_normals

    def sideways(embryo):
        step = embryo.mesh.vertices - start.vertices
        return np.linalg.norm(np.cross(step, normals), axis=1).max()

    assert sideways(plant) < 1e-3 * sideways(animal)


def test_death_with_default_genes_leaves_a_visible_dent():
    site = (1.0, 0.0, 0.0)
    base = _body(Source(1, site, 1.5))
    alive = grow(base, cycles=40, rng=3)
    dying = grow(base.with_(death=Death(enabled=True)), cycles=40, rng=3)

    def radius_at(embryo, lo, hi):
        v = embryo.mesh.vertices - embryo.mesh.vertices.mean(axis=0)
        a = _angle_to(embryo.material, site)
        return np.linalg.norm(v, axis=1)[(a >= lo) & (a < hi)].mean()

    size = measure(alive.mesh)["size"]
    # At 512 px for the object's size, 5 % is a dent of about 25 px.
    assert radius_at(dying, 0, 0.25) < radius_at(alive, 0, 0.25) - 0.05 * size
    assert check(dying.mesh).ok
