"""Division's compiled stages give what its NumPy code gave, to the last bit."""

import numpy as np
import trimesh

from toolkit.morphogenesis.tissue import cross, norms
from toolkit.morphogenesis.topology import Topology


def _reference_swap_geometry(v: np.ndarray, f: np.ndarray, topology: Topology
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals, Delaunay excess and normals' cosine, as ``division._swap`` computed them
    in NumPy."""
    corners = v[f]
    twice_area_normal = cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    double_area = np.sqrt(np.einsum("ij,ij->i", twice_area_normal,
                                    twice_area_normal)).clip(1e-300)
    cot = np.stack([np.einsum("ij,ij->i", corners[:, (k + 1) % 3] - corners[:, k],
                              corners[:, (k + 2) % 3] - corners[:, k]) for k in range(3)],
                   axis=1) / double_area[:, None]
    fa, fb = topology.edge_faces[:, 0], topology.edge_faces[:, 1]
    sa, sb = topology.edge_slots[:, 0], topology.edge_slots[:, 1]
    excess = -(cot[fa, (sa + 2) % 3] + cot[fb, (sb + 2) % 3])
    unit_normal = twice_area_normal / double_area[:, None]
    return unit_normal, excess, np.einsum("ij,ij->i", unit_normal[fa], unit_normal[fb])


def test_the_compiled_swap_geometry_is_numpys_to_the_last_bit():
    from toolkit.morphogenesis.kernels import swap_geometry

    rng = np.random.default_rng(5)
    sphere = trimesh.creation.icosphere(subdivisions=4)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    topology = Topology.of(faces, len(sphere.vertices))
    # From smooth to crumpled, with cells folded over and nearly flat ones among them.
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = sphere.vertices + rng.normal(scale=sigma, size=sphere.vertices.shape)
        got = swap_geometry(v, faces, topology.edge_faces, topology.edge_slots)
        for ours, numpys in zip(got, _reference_swap_geometry(v, faces, topology), strict=True):
            assert np.array_equal(ours, numpys), sigma


def test_the_compiled_smallest_angles_are_numpys_to_the_last_bit():
    from toolkit.morphogenesis.kernels import smallest_angle_cosines

    rng = np.random.default_rng(6)
    sphere = trimesh.creation.icosphere(subdivisions=4)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    for sigma in (0.0, 1e-3, 0.05, 0.3):
        v = sphere.vertices + rng.normal(scale=sigma, size=sphere.vertices.shape)
        # As division.extrude_squeezed computed it in NumPy.
        sides = np.stack([norms(v[faces[:, (k + 1) % 3]] - v[faces[:, (k + 2) % 3]])
                          for k in range(3)], axis=1)
        shortest = sides.min(axis=1)
        others = np.sort(sides, axis=1)[:, 1:]
        expected = (others[:, 0] ** 2 + others[:, 1] ** 2 - shortest**2) / (
            2 * others[:, 0] * others[:, 1]).clip(1e-300)
        assert np.array_equal(smallest_angle_cosines(v, faces), expected), sigma
