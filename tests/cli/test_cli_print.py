import argparse
import json

import numpy as np
import pytest
import trimesh

import toolkit.cli.print as cli_print
from toolkit.errors import InputError, UnsoundOutputError
from toolkit.io import read_mesh, sha256_of, write_mesh
from toolkit.io.stl import read_stl
from toolkit.mesh import Mesh
from toolkit.morphogenesis import seeded


def run(*argv: str) -> int:
    top = argparse.ArgumentParser(prog="embryo")
    sub = top.add_subparsers(dest="command", required=True)
    cli_print.add_parser(sub)
    args = top.parse_args(["print", *argv])
    return int(args.run(args))


@pytest.fixture
def embryo_obj(tmp_path):
    return write_mesh(seeded(2, cycles=25).mesh, tmp_path / "embryo.obj")


def test_printable_embryo_exits_0_and_writes_stl_obj_and_sidecar(embryo_obj, tmp_path, capsys):
    out = tmp_path / "out"
    assert run(str(embryo_obj), "--size-mm", "60", "--smooth", "3", "--out", str(out)) == 0
    assert sorted(p.name for p in out.iterdir()) == ["embryo.json", "embryo.obj", "embryo.stl"]
    stl = read_stl(out / "embryo.stl")
    assert stl.extents.max() == pytest.approx(60.0, abs=1e-5)
    obj = read_mesh(out / "embryo.obj")
    assert np.allclose(obj.vertices[obj.faces], stl.vertices[stl.faces], atol=1e-5)
    record = json.loads((out / "embryo.json").read_text())
    assert record["sha256"] == sha256_of(out / "embryo.stl")
    assert record["obj_sha256"] == sha256_of(out / "embryo.obj")
    assert record["settings"] == {"size_mm": 60.0, "smooth_iterations": 3,
                                  "preserve_volume": True, "min_wall_mm": 1.0}
    assert record["report"]["printable"] and record["report"]["problems"] == []
    line = capsys.readouterr().out.strip()
    assert line.endswith(": printable") and "embryo.stl" in line
    first = (out / "embryo.stl").read_bytes()
    assert run(str(embryo_obj), "--smooth", "3", "--out", str(out)) == 0
    assert (out / "embryo.stl").read_bytes() == first  # deterministic


def test_a_thin_plate_or_an_open_mesh_exits_1(embryo_obj, tmp_path, capsys):
    plate = trimesh.creation.box(extents=(60.0, 60.0, 0.3))
    plate_obj = write_mesh(Mesh(plate.vertices, plate.faces), tmp_path / "plate.obj")
    assert run(str(embryo_obj), str(plate_obj), "--out", str(tmp_path / "o")) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and lines[0].endswith(": printable")
    assert "NOT printable: thinnest wall 0.3 mm" in lines[1]
    ball = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    open_obj = write_mesh(Mesh(ball.vertices, ball.faces[1:]), tmp_path / "open.obj",
                          refuse_unsound=False)
    # An open mesh is no solid: refused before anything is written, with the reason.
    with pytest.raises(UnsoundOutputError, match=r"open\.obj: not closed"):
        run(str(embryo_obj), str(open_obj), "--out", str(tmp_path / "p"))
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize("extra, message", [
    (["--size-mm", "0"], "--size-mm"),
    (["--size-mm", "-5"], "--size-mm"),
    (["--size-mm", "nan"], "--size-mm"),
    (["--smooth", "-1"], "--smooth"),
    (["--min-wall-mm", "-1"], "--min-wall-mm"),
])
def test_bad_settings_are_input_errors(embryo_obj, tmp_path, extra, message):
    with pytest.raises(InputError, match=message):
        run(str(embryo_obj), *extra, "--out", str(tmp_path / "o"))
    assert not (tmp_path / "o").exists()


def test_bad_files_are_input_errors_and_nothing_is_written(embryo_obj, tmp_path):
    with pytest.raises(InputError, match="not found"):
        run(str(embryo_obj), str(tmp_path / "missing.obj"), "--out", str(tmp_path / "o"))
    assert not (tmp_path / "o").exists()
    (tmp_path / "sub").mkdir()
    twin = write_mesh(seeded(1, cycles=10).mesh, tmp_path / "sub" / "embryo.obj")
    with pytest.raises(InputError, match="would both be written"):
        run(str(embryo_obj), str(twin), "--out", str(tmp_path / "o"))
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="is a file"):
        run(str(embryo_obj), "--out", str(tmp_path / "file"))


def test_print_refuses_to_overwrite_its_input_mesh_and_genotype_record(cli, tmp_path):
    from toolkit.io import write_mesh
    from toolkit.mesh import icosahedron

    mesh = write_mesh(icosahedron(), tmp_path / "e.obj", {"genotype": {"g": 1}})
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    status, _, err = cli("print", str(mesh), "--out", str(tmp_path))
    assert status == 2 and "would overwrite the input" in err and "e." in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
