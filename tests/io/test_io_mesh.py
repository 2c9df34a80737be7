import json
import re

import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.io import read_mesh, sha256_of, sidecar_path, write_mesh, write_text
from toolkit.mesh import Mesh, icosahedron


def _shape() -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=2)
    v = np.array(s.vertices) * [1.0, 0.7, 1.3] + 0.123456789
    return Mesh(v, s.faces)


def test_obj_round_trip_is_exact_and_has_normals(tmp_path):
    mesh = _shape()
    path = write_mesh(mesh, tmp_path / "m.obj")
    back = read_mesh(path)
    assert np.array_equal(back.vertices, mesh.vertices)
    assert np.array_equal(back.faces, mesh.faces)
    text = path.read_text()
    assert text.count("\nvn ") == len(mesh.vertices)
    faces = [line for line in text.splitlines() if line.startswith("f ")]
    assert len(faces) == len(mesh.faces)
    assert all(re.fullmatch(r"f (\d+)//\1 (\d+)//\2 (\d+)//\3", line) for line in faces)


@pytest.mark.parametrize("suffix", [".ply", ".off", ".glb"])
def test_other_formats_keep_every_vertex_in_order(tmp_path, suffix):
    mesh = _shape()
    back = read_mesh(write_mesh(mesh, tmp_path / f"m{suffix}"))
    assert back.corresponds(mesh)
    assert np.allclose(back.vertices, mesh.vertices, atol=1e-6)


def test_stl_round_trip_keeps_the_triangles(tmp_path):
    mesh = _shape()
    back = read_mesh(write_mesh(mesh, tmp_path / "m.stl"))
    # STL stores each triangle's corners separately; nothing is merged on reading.
    assert len(back.faces) == len(mesh.faces) and len(back.vertices) == 3 * len(mesh.faces)
    assert np.allclose(back.vertices[back.faces], mesh.vertices[mesh.faces], atol=1e-6)


def test_sidecar_records_provenance_and_the_file_hash(tmp_path):
    path = write_mesh(icosahedron(), tmp_path / "ico.obj", {"seed": 4, "note": "x"})
    record = json.loads(sidecar_path(path).read_text())
    assert record["seed"] == 4 and record["file"] == "ico.obj"
    assert record["sha256"] == sha256_of(path)
    assert record["toolkit"] == "embryo-toolkit" and record["version"]


def test_obj_reader_accepts_slashes_and_negative_indices(tmp_path):
    path = tmp_path / "t.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\n"
                    "f 1/1/1 3/1/1 2/1/1\nf -4 -3 -1\nf 1 4 3\nf 2 3 4\n")
    mesh = read_mesh(path)
    assert mesh.faces.tolist() == [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 4 3\n", r"line 5: face has 4 vertices; "
                                                          r"expected triangles"),
        ("v 0 0 zero\n", r"line 1: bad vertex"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", r"refers to a vertex that does not exist"),
        ("# nothing here\n", r"no vertices found"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", r"mesh has no faces"),
        ("v 0 0\n", r"vertex has 2 coordinates"),
    ],
)
def test_malformed_obj_is_rejected_naming_the_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        read_mesh(path)
    assert "bad.obj" in str(info.value) and "\n" not in str(info.value)


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(InputError, match=r"mesh file not found: .*nope.obj"):
        read_mesh(tmp_path / "nope.obj")
    (tmp_path / "m.xyz").write_text("")
    with pytest.raises(InputError, match=r"unsupported mesh format '.xyz'; expected one of"):
        read_mesh(tmp_path / "m.xyz")
    garbage = tmp_path / "g.ply"
    garbage.write_bytes(b"\x00\x01garbage")
    with pytest.raises(InputError, match=r"g.ply: could not read mesh"):
        read_mesh(garbage)


def test_a_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    target = tmp_path / "m.obj"
    target.write_text("old contents\n")

    def explode(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr("toolkit.io.mesh.obj_text", explode)
    with pytest.raises(RuntimeError):
        write_mesh(icosahedron(), target)
    assert target.read_text() == "old contents\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.obj"]
    with pytest.raises(InputError, match=r"folder .* does not exist"):
        write_text(tmp_path / "missing" / "x.txt", "x")


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply"])
def test_an_unsound_mesh_is_never_written(tmp_path, suffix):
    from conftest import crossing_pair
    from toolkit.errors import UnsoundOutputError

    ico = icosahedron()
    for broken in (crossing_pair(), Mesh(ico.vertices, ico.faces[2:]),
                   Mesh(ico.vertices, ico.faces[:, ::-1])):
        with pytest.raises(UnsoundOutputError, match=rf"m{re.escape(suffix)}: .*not written"):
            write_mesh(broken, tmp_path / f"m{suffix}", {"seed": 1})
    assert list(tmp_path.iterdir()) == []
    # Tests that need a broken file on purpose say so.
    write_mesh(crossing_pair(), tmp_path / f"m{suffix}", refuse_unsound=False)
    assert [p.name for p in tmp_path.iterdir()] == [f"m{suffix}"]


def test_obj_file_is_what_write_mesh_writes_and_refuses_the_unsound(tmp_path):
    from toolkit.errors import UnsoundOutputError
    from toolkit.io.mesh import obj_file

    mesh = icosahedron()
    write_mesh(mesh, tmp_path / "a.obj")
    assert obj_file(mesh, "a.obj") == (tmp_path / "a.obj").read_bytes()
    inverted = Mesh(mesh.vertices, mesh.faces[:, ::-1])
    with pytest.raises(UnsoundOutputError, match=r"^b\.obj: faces wound inward"):
        obj_file(inverted, "b.obj")
