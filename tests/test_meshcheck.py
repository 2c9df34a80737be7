import numpy as np
import pytest
import trimesh

from conftest import pymeshlab_self_intersecting_faces
from toolkit.mesh import Mesh, icosahedron
from toolkit.meshcheck import check, face_angles, self_intersections


def _sphere(subdivisions: int = 3) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(s.vertices, s.faces)


def test_a_sphere_is_sound():
    report = check(_sphere())
    assert report.ok, report.problems()
    assert report.genus == 0 and report.self_intersections == 0
    assert report.min_angle > 50


def test_open_mesh_is_not_closed():
    s = _sphere()
    report = check(Mesh(s.vertices, s.faces[1:]))
    assert not report.closed and not report.ok
    assert "not closed" in report.problems()[0]


def test_one_reversed_face_breaks_consistent_winding():
    s = _sphere()
    faces = np.array(s.faces)
    faces[0] = faces[0, ::-1]
    report = check(Mesh(s.vertices, faces))
    assert report.closed and not report.consistently_wound and not report.ok


def test_inward_winding_is_reported():
    s = _sphere()
    report = check(Mesh(s.vertices, s.faces[:, ::-1]))
    assert report.consistently_wound and not report.outward
    assert "inward" in " ".join(report.problems())


def test_torus_has_genus_one():
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4)
    report = check(Mesh(t.vertices, t.faces))
    assert report.closed and report.manifold and report.genus == 1
    assert report.euler_characteristic == 0 and not report.ok


def test_pinched_vertex_is_not_manifold():
    # Two tetrahedra sharing a single vertex: edges are fine, the vertex is not.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1],
                  [-1, 0, 0], [0, -1, 0], [0, 0, -1]], dtype=float)
    tet = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    other = np.array([[0, 5, 4], [0, 4, 6], [0, 6, 5], [4, 5, 6]])
    report = check(Mesh(v, np.vstack([tet, other])))
    assert report.closed and not report.manifold and report.components == 2


def test_sliver_and_degenerate_triangles_are_counted():
    s = _sphere()
    v = np.array(s.vertices)
    f = s.faces[0]
    v[f[2]] = 0.5 * (v[f[0]] + v[f[1]]) + 1e-4 * (v[f[2]] - v[f[0]])  # squash one triangle
    report = check(Mesh(v, s.faces))
    assert report.sliver_faces >= 1 and report.min_angle < 1.0
    flat = np.array(s.vertices)
    flat[f[2]] = 0.5 * (flat[f[0]] + flat[f[1]])
    assert check(Mesh(flat, s.faces)).degenerate_faces >= 1


def test_face_angles_sum_to_180():
    angles = face_angles(_sphere(2))
    assert np.allclose(angles.sum(axis=1), 180.0)


def test_interpenetrating_solids_intersect_and_agree_with_meshlab():
    a = icosahedron()
    for shift in ([0.5, 0.2, 0.1], [1.2, 0.0, 0.3], [3.0, 0.0, 0.0]):
        b = a.vertices + shift
        both = Mesh(np.vstack([a.vertices, b]), np.vstack([a.faces, a.faces + 12]))
        ours = np.unique(self_intersections(both)).size
        assert ours == pymeshlab_self_intersecting_faces(both)
        assert (ours > 0) == (shift[0] < 2.0)


def test_a_dent_pushed_through_the_far_side_is_found():
    s = _sphere(3)
    v = np.array(s.vertices)
    top = v[:, 2] > 0.8
    # Push the north cap through the south pole, a little off-centre: the icosphere is
    # mirror-symmetric, and a straight push would stack vertices exactly over each other.
    v[top] += [0.05, 0.03, -1.9]
    mesh = Mesh(v, s.faces)
    assert len(self_intersections(mesh)) > 0
    assert pymeshlab_self_intersecting_faces(mesh) > 0
    assert not check(mesh).ok


def test_triangles_sharing_a_vertex_can_still_cross():
    # A fan folded so that one triangle passes through its neighbour-but-one.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.3, 0.5]],
                 dtype=float)
    f = np.array([[0, 1, 2], [0, 3, 4]])
    assert len(self_intersections(Mesh(v, f))) == 1
    assert len(self_intersections(Mesh(v, np.array([[0, 1, 2], [0, 3, 1]])))) == 0


@pytest.mark.parametrize("subdivisions", [1, 4])
def test_smooth_spheres_never_self_intersect(subdivisions):
    assert len(self_intersections(_sphere(subdivisions))) == 0


def test_an_open_mesh_whose_faces_agree_is_not_called_inconsistently_wound():
    from toolkit.fabrication.printability import report as print_report

    ico = icosahedron()
    open_mesh = Mesh(ico.vertices, ico.faces[1:])
    report = check(open_mesh)
    assert report.consistently_wound and not report.closed
    assert "inconsistently wound faces" not in report.problems()
    assert not any("inward" in p for p in report.problems())
    printed = print_report(open_mesh)
    assert "inconsistently wound faces" not in printed.problems()
    flipped = open_mesh.faces.copy()
    flipped[0] = flipped[0, ::-1]
    assert not check(Mesh(ico.vertices, flipped)).consistently_wound


def test_sound_allows_any_genus_pieces_and_slivers_but_no_holes_inversions_or_crossings():
    from conftest import crossing_pair

    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4)
    s = _sphere()
    v = np.array(s.vertices)
    f = s.faces[0]
    v[f[2]] = 0.5 * (v[f[0]] + v[f[1]]) + 1e-4 * (v[f[2]] - v[f[0]])
    for solid in (Mesh(t.vertices, t.faces), Mesh(v, s.faces), icosahedron()):
        assert check(solid).sound and check(solid).unsound() == []
    ico = icosahedron()
    for broken, problem in ((Mesh(ico.vertices, ico.faces[1:]), "not closed"),
                            (Mesh(ico.vertices, ico.faces[:, ::-1]), "wound inward"),
                            (crossing_pair(), "self-intersecting")):
        report = check(broken)
        assert not report.sound and problem in report.unsound()[0]
    # A search that was not run cannot vouch for the mesh.
    assert not check(ico, self_intersection=False).sound


def test_require_sound_names_the_mesh_and_the_problem():
    from conftest import crossing_pair
    from toolkit.errors import UnsoundOutputError
    from toolkit.meshcheck import require_sound

    require_sound(icosahedron(), "ico.obj")
    with pytest.raises(UnsoundOutputError, match=r"^pair.obj: \d+ self-intersecting face pairs; "
                                                 "not written"):
        require_sound(crossing_pair(), "pair.obj")


def test_a_meshs_check_is_kept_with_it_and_travels_with_it():
    import pickle

    from toolkit.meshcheck import examine

    mesh = _sphere()
    report = check(mesh)
    assert check(mesh) is report  # a mesh never changes: checked once
    assert examine(mesh) == report  # and the kept report is the fresh one
    received = pickle.loads(pickle.dumps(mesh))  # as a worker sends it back
    assert received.__dict__["report"] == report
    assert check(received) == report
    assert check(mesh, self_intersection=False).self_intersections is None
