"""The clearance a move keeps from the embryo's other walls (issue 14: sound by construction):
the compiled search looks only for the walls a step could reach, and must hold every step back
exactly as looking for all of them would."""

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.spatial import cKDTree

from toolkit.mesh import Mesh
from toolkit.morphogenesis import Genotype, Source, grow, kernels
from toolkit.morphogenesis.kernels import FACING
from toolkit.morphogenesis.mechanics import BUCKETS, CLEARANCE, CORNER_SLACK, local_scale
from toolkit.morphogenesis.tissue import face_cross, vertex_normals
from toolkit.morphogenesis.topology import Topology

PROBE = 5.0


def _every_wall(v, normals, scale, adjacency, step, k):
    """(n,) the share of each step that every wall allows, all walls found by cKDTree: the
    ``k`` nearest outside the two rings of neighbours, and the facing walls ahead and
    behind; and which steps each kind held back."""
    n = len(v)
    tree = cKDTree(v)
    near = tree.query(v, k)[1]
    a = adjacency
    rings = (sp.identity(n, format="csr") + a + a @ a).tocsr()
    own = np.asarray(rings[np.repeat(np.arange(n), k), near.ravel()]).reshape(n, k) != 0
    d = v[near] - v[:, None, :]
    dist = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])
    directions = [np.where(own[..., None], 0.0, d / np.maximum(dist, 1e-300)[..., None])]
    limits = [np.where(own, np.inf, CLEARANCE * np.maximum(dist - CORNER_SLACK * scale[:, None],
                                                           0.0))]
    reach = PROBE * scale
    for sign in (1.0, -1.0):
        ahead = sign * normals
        j = tree.query(v + ahead * reach[:, None])[1]
        along = np.einsum("ij,ij->i", v[j] - v, ahead)
        facing = np.einsum("ij,ij->i", ahead, sign * normals[j])
        gap = np.where((facing < FACING) & (along > 0) & (along < reach), along, np.inf)
        directions.append(ahead[:, None, :])
        limits.append(CLEARANCE * np.maximum(gap - CORNER_SLACK * scale, 0.0)[:, None])
    directions, limits = np.concatenate(directions, axis=1), np.concatenate(limits, axis=1)
    toward = np.einsum("ncj,nj->nc", directions, step)
    over = toward > limits
    share = np.where(over, limits / np.where(over, toward, 1.0), 1.0).min(axis=1)
    return share, over[:, :k].any(axis=1), over[:, k:].any(axis=1)


UP, SIDE = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
BODY = (Source(0, UP, 0.8), Source(1, (0.0, 0.9, 0.44), 1.0))


def _wedge() -> Mesh:
    """A closed slab whose two faces close from ten cell sizes apart to under one, its
    vertices jittered by a thousandth of a cell: on a regular grid many vertices lie at the
    same distance from another, and cKDTree breaks such ties its own way."""
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    for _ in range(5):
        box = box.subdivide()
    v = box.vertices.copy()
    v[:, 2] *= 0.02 + 0.3 * (v[:, 0] + 0.5)
    v += np.random.default_rng(1).normal(scale=3e-5, size=v.shape)
    return Mesh(v, box.faces)


def _inputs(shape: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, sp.csr_matrix]:
    """Vertices, unit normals, cell sizes and adjacency of a test shape."""
    if shape == "cloud":
        # Loose points facing every way, none a neighbour of another: walls on every side.
        rng = np.random.default_rng(3)
        v = rng.random((3000, 3))
        normals = rng.normal(size=v.shape)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        return v, normals, np.full(len(v), 0.07), sp.csr_matrix((len(v), len(v)))
    if shape == "wedge":
        mesh = _wedge()
    else:
        # A plate's two sheets face each other, ahead of and behind its cells; the flanks of
        # two limbs, and the body between them, lie close to other walls.
        extra = ((Source(3, SIDE, 2.0, 0.3),) if shape == "plate" else
                 (Source(2, SIDE, 2.0, 0.3), Source(2, (-0.5, 0.3, -0.8), 1.8, 0.3)))
        mesh = grow(Genotype(sources=BODY + extra), cycles=40, rng=1).mesh
    topology = Topology.of(mesh.faces, len(mesh.vertices))
    normals = vertex_normals(face_cross(mesh.vertices, mesh.faces), topology.incidence)
    return (mesh.vertices, normals, local_scale(mesh.vertices, topology),
            topology.adjacency)


@pytest.mark.parametrize("shape", ["plate", "limbs", "wedge", "cloud"])
def test_steps_are_held_back_as_every_wall_would_hold_them(shape):
    v, normals, scale, adjacency = _inputs(shape)
    rng = np.random.default_rng(7)
    # Steps from none to three cell sizes, in every direction.
    step = rng.normal(size=v.shape) * (scale * rng.uniform(0.0, 3.0, len(v)))[:, None]
    step[rng.random(len(v)) < 0.1] = 0.0
    indptr, indices = adjacency.indptr.astype(np.int64), adjacency.indices.astype(np.int64)
    # With the usual 12 nearest, and with 3 (all within a vertex's own rings, mostly), so
    # that the probes alone find the walls nearest a vertex.
    for k in (12, 3):
        want, by_nearest, by_probe = _every_wall(v, normals, scale, adjacency, step, k)
        share, held = kernels.held_back(v, normals, scale, indptr, indices, step, k, PROBE,
                                        BUCKETS * float(scale.mean()), CLEARANCE,
                                        CORNER_SLACK)
        np.testing.assert_array_equal(share, want)
        assert held == bool((want < 1.0).any())
        # Both kinds of wall held steps back, so both searches were put to the test.
        assert by_probe.sum() > 10, by_probe.sum()
        assert k < 12 or by_nearest.sum() > 10, by_nearest.sum()


def test_a_facing_wall_off_the_probes_axis_holds_a_step_back():
    # The wall's vertex lies 0.3 ahead of the moving vertex but 1.6 to the side, still nearer
    # the probe point 5 ahead than the vertex itself: the probe finds it, and it is closer
    # than the corner slack, so any step toward it is held back entirely.
    v = np.array([[0.0, 0.0, 0.0], [1.6, 0.0, 0.3]])
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    scale = np.ones(2)
    step = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, 0.0]])
    adjacency = sp.csr_matrix((2, 2))
    want = _every_wall(v, normals, scale, adjacency, step, 2)[0]
    share, held = kernels.held_back(v, normals, scale, adjacency.indptr.astype(np.int64),
                                    adjacency.indices.astype(np.int64), step, 2, PROBE,
                                    BUCKETS, CLEARANCE, CORNER_SLACK)
    np.testing.assert_array_equal(share, want)
    assert held and share[0] == 0.0 and share[1] == 1.0
