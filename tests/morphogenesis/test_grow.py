"""Whole embryos: sound solids, reproducible, more complex with more cycles."""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from conftest import pymeshlab_self_intersecting_faces
from toolkit.meshcheck import check
from toolkit.morphogenesis import DEFAULT_CYCLES, Genotype, grow, seeded


def grow_and_check(seed: int) -> tuple[int, int, list[str], int, float]:
    embryo = seeded(seed)
    report = check(embryo.mesh)
    return (seed, embryo.cells, report.problems(), pymeshlab_self_intersecting_faces(
        embryo.mesh), report.min_angle)


def test_forty_random_embryos_are_sound_genus_zero_solids():
    # Forty (the CI time budget), checked by MeshLab too: soundness itself is held by
    # construction and tested over the whole gene ranges in test_soundness.py (the
    # 200-genotype measures are scripts/shape_variety.py's).
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(grow_and_check, range(40)))
    bad = [(seed, problems, meshlab) for seed, _, problems, meshlab, _ in results
           if problems or meshlab]
    assert not bad, bad
    cells = [r[1] for r in results]
    assert min(cells) > 500 and np.median(cells) > 3000


def test_default_embryo_has_at_least_5000_cells():
    embryo = grow(rng=0)
    assert embryo.cycles == DEFAULT_CYCLES and embryo.cells >= 5000


def test_embryos_differ_from_each_other():
    shapes = [seeded(s).mesh for s in range(4)]
    extents = np.array([np.sort(m.extents / m.volume ** (1 / 3)) for m in shapes])
    assert len({m.faces.shape for m in shapes}) > 1
    assert np.ptp(extents, axis=0).max() > 0.05


def test_more_cycles_give_more_cells_and_more_complex_shape():
    g = Genotype.random(7)

    def roughness(mesh):
        # Spread of the distance from the centre, relative to its mean: 0 for a sphere.
        r = np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0), axis=1)
        return r.std() / r.mean()

    early, late = grow(g, cycles=15, rng=1), grow(g, cycles=40, rng=1)
    assert late.cells > 2 * early.cells
    assert roughness(late.mesh) > roughness(early.mesh)


def test_same_seed_same_embryo_different_seed_different_embryo():
    a, b, c = seeded(11), seeded(11), seeded(12)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert a.genotype == b.genotype and a.genotype != c.genotype


def test_batch_members_are_independent_of_each_other():
    assert seeded(3, member=0).genotype != seeded(3, member=1).genotype
    assert seeded(3, member=0).genotype != seeded(3).genotype
