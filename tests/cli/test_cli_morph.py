import json

import numpy as np

from toolkit.io import read_mesh, write_mesh
from toolkit.mesh import Mesh, icosahedron


def test_morph_writes_the_series_with_normals_and_a_strip(cli, tmp_path):
    from toolkit.morphogenesis import grow

    base = grow(rng=0, cycles=15).mesh
    other = base.with_vertices(base.vertices * [1.2, 0.9, 1.0])
    a, b = write_mesh(base, tmp_path / "a.obj"), write_mesh(other, tmp_path / "b.obj")
    status, out, err = cli("morph", str(a), str(b), "--steps", "5", "--schedule",
                           "ease-in-out", "--out", str(tmp_path / "m"))
    assert status == 0, err
    first, last = read_mesh(tmp_path / "m" / "morph-000.obj"), read_mesh(
        tmp_path / "m" / "morph-004.obj")
    assert np.array_equal(first.vertices, base.vertices)
    assert np.array_equal(last.vertices, read_mesh(b).vertices)
    record = json.loads((tmp_path / "m" / "morph-002.json").read_text())
    assert record["t"] == 0.5 and record["spacing"] == "ease-in-out schedule"
    assert (tmp_path / "m" / "strip.png").is_file() and "5 morphs" in out


def test_morph_refuses_meshes_that_do_not_correspond(cli, tmp_path):
    a = write_mesh(icosahedron(), tmp_path / "a.obj")
    ico = icosahedron()
    b = write_mesh(Mesh(ico.vertices, ico.faces[:, ::-1]), tmp_path / "b.obj", refuse_unsound=False)
    status, _, err = cli("morph", str(a), str(b), "--out", str(tmp_path / "m"))
    assert status == 2 and "faces differ" in err and "embryo evolve" in err
    assert not (tmp_path / "m").exists()


def test_morph_region_nan_is_refused_leaving_no_folder(cli, tmp_path):
    a = write_mesh(icosahedron(), tmp_path / "a.obj")
    b = write_mesh(icosahedron().with_vertices(icosahedron().vertices * 1.1), tmp_path / "b.obj")
    for region in (["nan", "0", "0", "1"], ["0", "0", "0", "nan"], ["0", "0", "0", "inf"]):
        status, _, err = cli("morph", str(a), str(b), "--region", *region,
                             "--out", str(tmp_path / "m"))
        assert status == 2 and "region" in err and len(err.splitlines()) == 1
        assert not (tmp_path / "m").exists()


def test_morph_refuses_to_write_over_its_inputs(cli, tmp_path):
    a = write_mesh(icosahedron(), tmp_path / "morph-000.obj")
    b = write_mesh(icosahedron().with_vertices(icosahedron().vertices * 1.1), tmp_path / "b.obj")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    status, _, err = cli("morph", str(a), str(b), "--steps", "3", "--out", str(tmp_path))
    assert status == 2 and "would overwrite the input" in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_morph_that_is_no_solid_is_refused_and_nothing_is_written(cli, tmp_path):
    # Halfway between a mesh and its half-turned copy every vertex lies on the axis: the
    # morph collapses to a line, and must not be written as if it were an object.
    ico = icosahedron()
    a = write_mesh(ico, tmp_path / "a.obj")
    b = write_mesh(ico.with_vertices(ico.vertices * [-1.0, -1.0, 1.0]), tmp_path / "b.obj")
    status, _, err = cli("morph", str(a), str(b), "--steps", "3", "--out", str(tmp_path / "m"))
    assert status == 1 and len(err.strip().splitlines()) == 1, err
    assert "morph-001.obj" in err and "not written" in err
    assert not (tmp_path / "m").exists()
