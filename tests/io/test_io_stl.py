import numpy as np
import pytest
import trimesh

from toolkit.errors import InputError
from toolkit.fabrication.size import scale_to
from toolkit.io.stl import float32_round_trip, read_stl, stl_bytes, write_stl
from toolkit.mesh import Mesh
from toolkit.morphogenesis import seeded


def sphere(radius: float = 1.0, subdivisions: int = 3) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Mesh(s.vertices, s.faces)


@pytest.fixture(scope="module")
def embryo() -> Mesh:
    return scale_to(seeded(3, cycles=25).mesh, 60.0)


def triangles(mesh: Mesh) -> np.ndarray:
    return mesh.vertices[mesh.faces].reshape(-1, 9)


def test_round_trip_agrees_with_trimesh_and_the_float32_input(embryo, tmp_path):
    path = write_stl(embryo, tmp_path / "e.stl")
    assert path == tmp_path / "e.stl"
    ours = read_stl(path)
    expected = embryo.vertices.astype(np.float32).astype(np.float64)[embryo.faces]
    assert np.array_equal(triangles(ours), expected.reshape(-1, 9))
    # Every vertex is used and float32 keeps them apart: same vertices, renumbered in order
    # of first appearance.
    assert len(ours.vertices) == len(embryo.vertices)
    first = np.unique(embryo.faces.ravel(), return_index=True)[1]
    assert np.array_equal(ours.vertices, embryo.vertices.astype(np.float32)[
        embryo.faces.ravel()[np.sort(first)]])
    theirs = trimesh.load(path, process=False)
    assert len(theirs.vertices) == 3 * len(embryo.faces)  # unmerged, as stored
    assert np.array_equal(np.asarray(theirs.vertices)[np.asarray(theirs.faces)].reshape(-1, 9),
                          triangles(ours))
    theirs.merge_vertices()
    assert len(theirs.vertices) == len(ours.vertices)
    as_set = {tuple(t) for t in np.asarray(theirs.triangles).reshape(-1, 9).tolist()}
    assert as_set == {tuple(t) for t in triangles(ours).tolist()}
    stored_normals = np.asarray(trimesh.load(path, process=False).face_normals)
    assert np.allclose(stored_normals, embryo.face_normals, atol=1e-5)


def test_round_trip_merges_only_identical_float32_points(tmp_path):
    mesh = sphere(10.0, 2)
    # A duplicate of vertex 0 closer than float32 can tell apart: merged on reading.
    v = np.vstack([mesh.vertices, mesh.vertices[:1] * (1 + 1e-13)])
    f = np.array(mesh.faces)
    uses = np.flatnonzero((f == 0).any(axis=1))[:2]
    f[uses] = np.where(f[uses] == 0, len(v) - 1, f[uses])
    split = Mesh(v, f)
    back = read_stl(write_stl(split, tmp_path / "s.stl"))
    assert len(back.vertices) == len(mesh.vertices)
    assert np.array_equal(back.faces, float32_round_trip(split).faces)
    # A real 1 mm offset stays a separate vertex.
    far = Mesh(np.vstack([mesh.vertices, mesh.vertices[:1] + 1.0]), f)
    assert len(read_stl(write_stl(far, tmp_path / "f.stl")).vertices) == len(mesh.vertices) + 1


def test_bytes_are_deterministic_and_binary(embryo, tmp_path):
    a = write_stl(embryo, tmp_path / "a.stl").read_bytes()
    b = write_stl(embryo, tmp_path / "b.stl").read_bytes()
    assert a == b == stl_bytes(embryo)
    assert len(a) == 84 + 50 * len(embryo.faces)
    assert a[:80].rstrip() == b"embryo-toolkit"
    assert int.from_bytes(a[80:84], "little") == len(embryo.faces)
    header = stl_bytes(embryo, name="solid thing")[:80]
    assert not header.lower().startswith(b"solid")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.stl", "b.stl"]  # no temporaries


def test_missing_truncated_and_corrupt_files_are_input_errors(embryo, tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_stl(tmp_path / "missing.stl")
    data = stl_bytes(sphere(1.0, 0))  # 20 triangles: 1084 bytes
    (tmp_path / "cut.stl").write_bytes(data[:500])
    with pytest.raises(InputError, match=r"cut\.stl: file has 500 bytes; expected 84 \+ 50 x "
                                         r"20 = 1084 for 20 triangles"):
        read_stl(tmp_path / "cut.stl")
    (tmp_path / "long.stl").write_bytes(data + b"\0")
    with pytest.raises(InputError, match="1085 bytes"):
        read_stl(tmp_path / "long.stl")
    (tmp_path / "short.stl").write_bytes(b"x" * 40)
    with pytest.raises(InputError, match="expected at least 84"):
        read_stl(tmp_path / "short.stl")
    (tmp_path / "empty.stl").write_bytes(data[:80] + b"\0\0\0\0")
    with pytest.raises(InputError, match="no triangles"):
        read_stl(tmp_path / "empty.stl")
    ascii_stl = trimesh.creation.box().export(file_type="stl_ascii")
    (tmp_path / "ascii.stl").write_text(ascii_stl)
    with pytest.raises(InputError, match="ASCII STL is not supported; expected binary STL"):
        read_stl(tmp_path / "ascii.stl")
    bad = bytearray(data)
    bad[84 + 12:84 + 16] = np.array([np.nan], dtype="<f4").tobytes()
    (tmp_path / "nan.stl").write_bytes(bytes(bad))
    with pytest.raises(InputError, match="NaN"):
        read_stl(tmp_path / "nan.stl")
    with pytest.raises(InputError, match="does not exist"):
        write_stl(embryo, tmp_path / "no" / "such" / "x.stl")


def test_scale_to_gives_exactly_the_size_with_the_corner_at_the_origin(embryo):
    raw = seeded(5, cycles=20).mesh
    scaled = scale_to(raw, 60.0)
    assert scaled.extents.max() == pytest.approx(60.0, rel=1e-12, abs=0)
    assert np.allclose(scaled.vertices.min(axis=0), 0.0, atol=1e-12)
    assert np.allclose(scaled.extents / 60.0, raw.extents / raw.extents.max(), rtol=1e-12)
    assert scaled.corresponds(raw)
    assert float32_round_trip(scaled).extents.max() == pytest.approx(60.0, abs=1e-5)
    assert scale_to(raw, 25.0).extents.max() == pytest.approx(25.0, rel=1e-12)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="expected a positive"):
            scale_to(raw, bad)
    with pytest.raises(InputError, match="zero extent"):
        scale_to(Mesh(np.zeros((3, 3)), [[0, 1, 2]]))
