"""What keeps development sane at any length and any gene value (issue 14): the cell budget,
the least size, the floor of death, stable stiffness and the tidying of slivers."""

from dataclasses import replace

import numpy as np
import trimesh

from toolkit.mesh import Mesh
from toolkit.meshcheck import check, face_angles
from toolkit.morphogenesis import Genotype, grow
from toolkit.morphogenesis.division import SQUEEZED, tidy, vigour
from toolkit.morphogenesis.grow import SMALLEST, no_smaller
from toolkit.morphogenesis.polarity import body
from toolkit.morphogenesis.tissue import Tissue
from toolkit.morphogenesis.topology import Topology


def test_an_embryo_stops_growing_at_its_cell_budget():
    g = Genotype()
    budget = g.with_(division=replace(g.division, most_cells=3000))
    sizes = {}
    for cycles in (40, 80):
        embryo = grow(budget, cycles=cycles, rng=1)
        assert embryo.cells <= 3000 and check(embryo.mesh).ok
        sizes[cycles] = body(Tissue.from_mesh(embryo.mesh, 1))[1]
    # Without the budget the default genotype has far more cells by 40 cycles.
    assert grow(g, cycles=40, rng=1).cells > 3000
    # Once grown, it stops growing: forty more cycles change its size by little.
    assert sizes[80] < 1.1 * sizes[40]


def test_vigour_is_full_until_the_last_tenth_of_the_budget():
    genes = Genotype().division
    most = genes.most_cells
    assert vigour(0, genes) == vigour(int(0.9 * most), genes) == 1.0
    assert 0.0 < vigour(int(0.95 * most), genes) < 1.0
    assert vigour(most, genes) == vigour(2 * most, genes) == 0.0
    assert vigour(2 * most, replace(genes, enabled=False)) == 1.0


def _doomed_everywhere() -> Genotype:
    g = Genotype()
    return g.with_(death=replace(g.death, enabled=True, threshold=0.0, rate=1.0),
                   growth=replace(g.growth, enabled=False))


def test_death_and_erosion_never_take_an_embryo_away():
    g = _doomed_everywhere()
    g = g.with_(weathering=replace(g.weathering, enabled=True, retreat=0.05))
    start = Tissue.from_mesh(grow(Genotype(), cycles=15, rng=0).mesh, 1)
    embryo = grow(g, cycles=60, rng=0, start=start.mesh())
    assert embryo.cells >= 20 and check(embryo.mesh).ok
    # Held at half its size every cycle (the last relaxation may take a little more).
    assert body(Tissue.from_mesh(embryo.mesh, 1))[1] >= 0.95 * SMALLEST * body(start)[1]


def test_a_shrunken_body_is_scaled_back_with_its_form():
    ball = trimesh.creation.icosphere(subdivisions=2)
    tissue = Tissue.from_mesh(Mesh(ball.vertices * 0.2 + 3.0, ball.faces), 1)
    tissue = tissue.with_(rest=np.full(len(tissue.vertices), 5.0))
    centre, radius = body(tissue)
    grown = no_smaller(tissue, 1.0)
    assert np.isclose(body(grown)[1], 1.0) and np.allclose(body(grown)[0], centre)
    assert np.allclose(grown.rest, 5.0 * radius)           # a curvature scales inversely
    assert no_smaller(tissue, 0.5 * radius) is tissue      # big enough: untouched


def test_the_stiffest_mechanics_do_not_inflate_the_body():
    g = Genotype()
    stiff = g.with_(mechanics=replace(g.mechanics, bending=0.5, folds=8.0, iterations=20,
                                      plasticity=1.0),
                    growth=replace(g.growth, enabled=False))
    embryo = grow(stiff, cycles=30, rng=0)
    radius = body(Tissue.from_mesh(embryo.mesh, 1))[1]
    assert radius < 1.5 and check(embryo.mesh).ok  # it inflated seventeenfold before


def test_tidy_rids_a_surface_of_flattened_and_squeezed_cells():
    ball = trimesh.creation.icosphere(subdivisions=3)
    v = ball.vertices.copy()
    faces = np.asarray(ball.faces, dtype=np.int64)
    topology = Topology.of(faces, len(v))
    # Flatten cells: move the far corner of one cell of a few edges almost onto the edge.
    rng = np.random.default_rng(0)
    for e in rng.choice(len(topology.edges), 12, replace=False):
        a, b = topology.edges[e]
        c = next(x for x in faces[topology.edge_faces[e, 0]] if x not in (a, b))
        mid = 0.5 * (v[a] + v[b])
        v[c] = mid + 0.08 * (v[c] - mid)
    tissue = Tissue.from_mesh(Mesh(v, faces), 1)
    before = face_angles(tissue.mesh()).min(axis=1)
    assert (before < SQUEEZED).sum() >= 6
    tidied, _ = tidy(tissue, topology)
    after = face_angles(tidied.mesh()).min(axis=1)
    assert after.min() >= 10.0 and check(tidied.mesh()).ok
    # A surface with no sliver comes back as it was.
    plain = Tissue.from_mesh(Mesh(ball.vertices, faces), 1)
    assert tidy(plain, topology)[0] is plain
