"""The exact crossing test and the moves held back by it (issue 14: sound by construction)."""

import numpy as np
import pytest
import trimesh

from conftest import crossing_pair
from toolkit.mesh import Mesh, icosahedron
from toolkit.meshcheck import self_intersections
from toolkit.morphogenesis import Genotype, grow
from toolkit.morphogenesis.collapse import _uncrossed
from toolkit.morphogenesis.crossings import crossing_pairs, uncrossed
from toolkit.morphogenesis.tissue import Tissue
from toolkit.morphogenesis.topology import Topology


def _as_set(pairs: np.ndarray) -> set[tuple[int, int]]:
    return {(int(a), int(b)) for a, b in np.sort(pairs, axis=1)}


@pytest.fixture(scope="module")
def embryo() -> Mesh:
    return grow(Genotype(), cycles=25, rng=3).mesh


def test_the_same_pairs_as_the_mesh_check_audits_by(embryo):
    rng = np.random.default_rng(0)
    meshes = [crossing_pair(), icosahedron(), embryo]
    # Jittered until it crosses itself in hundreds of places, near misses among them.
    for sigma in (0.002, 0.01, 0.03):
        meshes.append(Mesh(embryo.vertices + rng.normal(scale=sigma, size=embryo.vertices.shape),
                           embryo.faces))
    counts = []
    for mesh in meshes:
        audited = _as_set(self_intersections(mesh))
        found = crossing_pairs(mesh.vertices, mesh.faces)
        assert _as_set(found) == audited
        # With the topology, pairs around fans that are graphs go untested: the same pairs.
        topology = Topology.of(mesh.faces, len(mesh.vertices))
        assert _as_set(crossing_pairs(mesh.vertices, mesh.faces, topology=topology)) == audited
        counts.append(len(found))
    assert counts[:3] == [counts[0], 0, 0] and counts[0] > 0
    assert counts[-1] > 100


def _bipyramid(ring: np.ndarray, height: float) -> Mesh:
    """Two cones on the closed polygon ``ring`` (k, 3): apexes at +-``height`` on z, their
    cells wound outward if the ring turns anticlockwise seen from +z."""
    k = len(ring)
    v = np.vstack([ring, [[0.0, 0.0, height], [0.0, 0.0, -height]]])
    top = [[k, i, (i + 1) % k] for i in range(k)]
    bottom = [[k + 1, (i + 1) % k, i] for i in range(k)]
    return Mesh(v, np.array(top + bottom, dtype=np.int64))


def test_a_fan_is_a_graph_only_if_it_winds_once_with_every_cell_facing_its_axis():
    from toolkit.morphogenesis.kernels import _graph_fans

    turn = np.linspace(0.0, 2 * np.pi, 7)[:-1]
    radius = 1.0 + 0.3 * np.cos(3 * turn)
    hexagon = np.stack([radius * np.cos(turn), radius * np.sin(turn), 0.1 * np.sin(turn)], 1)
    flat = _bipyramid(hexagon, 0.6)
    fans = _graph_fans(flat.vertices, flat.faces)
    assert fans[-2:].all()                          # both apexes
    assert crossing_pairs(flat.vertices, flat.faces).shape == (0, 2)
    # A spike: its cells lean almost across its axis (by 89 degrees), and though its fan
    # is a graph, it is too near not being one to be taken for one.
    spike = _bipyramid(np.stack([np.cos(turn), np.sin(turn), np.zeros(6)], 1), 40.0)
    assert not _graph_fans(spike.vertices, spike.faces)[-2:].any()
    # A ring that goes round twice (a pentagram, up and down): each apex's cells face its
    # axis, but their wedges cover the plane twice, and the cones pass through each other.
    star = np.linspace(0.0, 4 * np.pi, 6)[:-1]
    twice = _bipyramid(np.stack([np.cos(star), np.sin(star),
                                 [0.0, 0.2, -0.1, 0.15, -0.2]], 1), 0.5)
    assert not _graph_fans(twice.vertices, twice.faces)[-2:].any()
    audited = _as_set(self_intersections(twice))
    topology = Topology.of(twice.faces, len(twice.vertices))
    assert len(audited) > 0
    assert _as_set(crossing_pairs(twice.vertices, twice.faces, topology=topology)) == audited


def test_a_cell_folded_onto_its_neighbour_counts():
    ico = icosahedron()
    v = ico.vertices.copy()
    a, b, c = ico.faces[0]
    # Fold the cell over its edge (a, b): its corner c goes to the far side of the neighbour.
    other = next(f for f in ico.faces[1:] if {a, b} <= set(f.tolist()))
    d = next(x for x in other if x not in (a, b))
    v[c] = v[d] + 1e-3 * (v[d] - 0.5 * (v[a] + v[b]))
    mesh = Mesh(v, ico.faces)
    assert _as_set(crossing_pairs(v, ico.faces)) == _as_set(self_intersections(mesh))
    assert len(crossing_pairs(v, ico.faces)) > 0


def test_only_pairs_with_a_changed_face_are_tested():
    mesh = crossing_pair()
    everything = crossing_pairs(mesh.vertices, mesh.faces)
    changed = np.zeros(len(mesh.faces), dtype=bool)
    changed[everything[0, 0]] = True
    some = crossing_pairs(mesh.vertices, mesh.faces, changed)
    assert len(some) and all(changed[p].any() for p in some)
    assert _as_set(some) == {p for p in _as_set(everything) if everything[0, 0] in p}
    nothing = crossing_pairs(mesh.vertices, mesh.faces, np.zeros(len(mesh.faces), dtype=bool))
    assert nothing.shape == (0, 2)


def test_a_few_changed_faces_find_the_same_pairs_as_all_would(embryo):
    # Fewer than one face in FEW_CHANGED changed: only they are bucketed, and every face is
    # passed over them. The pairs must be those of the whole-surface search that hold one.
    from toolkit.morphogenesis.kernels import FEW_CHANGED

    rng = np.random.default_rng(1)
    mesh = Mesh(embryo.vertices + rng.normal(scale=0.03, size=embryo.vertices.shape),
                embryo.faces)
    audited = _as_set(self_intersections(mesh))
    crossing = np.unique(np.ravel(list(audited)))
    assert len(crossing) > 100
    for count in (1, 5, 40, len(mesh.faces) // (2 * FEW_CHANGED)):
        changed = np.zeros(len(mesh.faces), dtype=bool)
        # Half of them crossing faces, so that pairs of two changed faces occur too.
        changed[rng.choice(crossing, (count + 1) // 2, replace=False)] = True
        changed[rng.choice(len(mesh.faces), count // 2, replace=False)] = True
        assert FEW_CHANGED * changed.sum() < len(mesh.faces)
        found = crossing_pairs(mesh.vertices, mesh.faces, changed)
        assert len(found) == len(_as_set(found))  # each pair once
        assert _as_set(found) == {p for p in audited if changed[list(p)].any()}, count


def _two_balls(gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Two unit spheres side by side along x, ``gap`` apart."""
    ball = trimesh.creation.icosphere(subdivisions=3)
    shift = np.array([2.0 + gap, 0.0, 0.0])
    return (np.vstack([ball.vertices, ball.vertices + shift]),
            np.vstack([ball.faces, ball.faces + len(ball.vertices)]).astype(np.int64))


def test_a_move_through_another_wall_is_held_back_and_the_rest_moves_on():
    start, faces = _two_balls(gap=0.05)
    topology = Topology.of(faces, len(start))
    n = len(start) // 2
    step = np.zeros_like(start)
    step[:n, 0] = 0.2      # the left ball moves right, into the right one
    step[n:, 1] = 0.01     # the right ball drifts sideways, clear of everything
    assert crossing_pairs(start, faces).shape == (0, 2)
    assert len(crossing_pairs(start + step, faces)) > 0
    moved = uncrossed(start, start + step, faces, topology)
    assert crossing_pairs(moved, faces).shape == (0, 2)
    # Where they meet, both are held back; the far sides of both kept their moves.
    x = start[:, 0]
    far = np.concatenate([np.flatnonzero(x[:n] < np.percentile(x[:n], 20)),
                          n + np.flatnonzero(x[n:] > np.percentile(x[n:], 80))])
    assert np.allclose(moved[far] - start[far], step[far])
    assert not np.allclose(moved - start, step)


def test_a_clear_move_comes_back_as_it_was():
    start, faces = _two_balls(gap=0.5)
    topology = Topology.of(faces, len(start))
    end = start + np.array([0.01, 0.02, 0.0])
    assert uncrossed(start, end, faces, topology) is end


def test_a_change_that_would_cross_is_left_out_and_the_others_are_made():
    start, faces = _two_balls(gap=0.05)
    n = len(start) // 2
    tissue = Tissue.from_mesh(Mesh(start, faces), 1)
    # Two changes, each to one cell of the left ball: the cell facing the right ball pushes
    # a corner into it (that crosses); a cell on the far side moves a corner outward a
    # little (that does not).
    nearest = int(np.argmax(start[:n, 0]))
    farthest = int(np.argmin(start[:n, 0]))
    inner = int(np.flatnonzero((faces == nearest).any(axis=1))[0])
    outer = int(np.flatnonzero((faces == farthest).any(axis=1))[0])
    into = start[n + int(np.argmin(start[n:, 0]))] + np.array([0.1, 0.013, 0.007])

    def change(t: Tissue, cells: np.ndarray) -> tuple[Tissue, np.ndarray]:
        v = t.vertices.copy()
        for cell in cells:
            if cell == inner:
                v[nearest] = into
            else:
                v[farthest] *= 1.01
        return t.with_(vertices=v), np.arange(len(v))

    result = _uncrossed(tissue, np.array([inner, outer]), change)
    assert crossing_pairs(result.vertices, result.faces).shape == (0, 2)
    assert np.array_equal(result.vertices[nearest], start[nearest])         # left out
    assert np.array_equal(result.vertices[farthest], 1.01 * start[farthest])  # made
