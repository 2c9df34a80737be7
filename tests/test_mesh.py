import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.mesh import Mesh, icosahedron


def test_icosahedron_is_a_regular_closed_solid():
    ico = icosahedron(2.0)
    assert ico.vertices.shape == (12, 3) and ico.faces.shape == (20, 3)
    assert np.allclose(np.linalg.norm(ico.vertices, axis=1), 2.0)
    assert ico.euler_characteristic == 2
    edge = np.linalg.norm(ico.vertices[ico.edges[:, 0]] - ico.vertices[ico.edges[:, 1]], axis=1)
    assert np.allclose(edge, edge[0])
    a = edge[0]
    assert ico.volume == pytest.approx(5 / 12 * (3 + np.sqrt(5)) * a**3)  # outward winding
    assert ico.area == pytest.approx(5 * np.sqrt(3) * a**2)
    # Outward normals point away from the centre.
    assert np.all(np.einsum("ij,ij->i", ico.face_normals, ico.face_centroids) > 0)


def test_mesh_arrays_are_read_only_copies():
    v = np.array(icosahedron().vertices)
    mesh = Mesh(v, icosahedron().faces)
    v[0] = 99.0
    assert mesh.vertices[0, 0] != 99.0
    with pytest.raises(ValueError):
        mesh.vertices[0, 0] = 1.0


@pytest.mark.parametrize(
    ("vertices", "faces", "message"),
    [
        (np.zeros((3, 2)), [[0, 1, 2]], "expected (n, 3)"),
        (np.zeros((3, 3)), [[0, 1, 2, 0]], "expected (m, 3)"),
        (np.zeros((3, 3)), [[0, 1, 3]], "expected indices in [0, 2]"),
        (np.full((3, 3), np.nan), [[0, 1, 2]], "NaN"),
        (np.zeros((3, 3)), [[0.0, 1.0, 2.0]], "expected integers"),
    ],
)
def test_malformed_meshes_are_rejected_with_a_clear_message(vertices, faces, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        Mesh(vertices, np.asarray(faces))


def test_correspondence_means_same_faces():
    ico = icosahedron()
    moved = ico.with_vertices(ico.vertices * 1.5)
    assert ico.corresponds(moved)
    assert not ico.corresponds(Mesh(ico.vertices, ico.faces[:, ::-1]))


def test_trimesh_conversion_merges_nothing():
    ico = icosahedron()
    doubled = Mesh(np.vstack([ico.vertices, ico.vertices]),
                   np.vstack([ico.faces, ico.faces + 12]))
    tm = doubled.to_trimesh()
    assert len(tm.vertices) == 24 and np.array_equal(tm.faces, doubled.faces)
