import json
import re
from dataclasses import replace

import numpy as np
import pytest

from conftest import run_embryo
from toolkit.io import read_mesh
from toolkit.meshcheck import check
from toolkit.morphogenesis import Genotype


def test_help_and_version(cli):
    status, out, _ = cli("--help")
    assert status == 0 and "grow" in out and "check" in out
    status, out, _ = cli("--version")
    assert status == 0 and out.startswith("embryo-toolkit ")
    status, out, _ = cli("grow", "--help")
    assert status == 0 and "--genotype" in out and "--cycles" in out


def test_grow_writes_the_mesh_and_its_provenance(cli, tmp_path):
    status, _, err = cli("grow", "--seed", "4", "--cycles", "25", "--out",
                         str(tmp_path / "e.obj"))
    assert status == 0, err
    mesh = read_mesh(tmp_path / "e.obj")
    record = json.loads((tmp_path / "e.json").read_text())
    assert record["seed"] == 4 and record["cycles"] == 25 and record["member"] is None
    assert record["cells"] == len(mesh.faces) and record["vertices"] == len(mesh.vertices)
    assert record["volume"] == pytest.approx(mesh.volume, rel=1e-6)
    assert record["checks"]["ok"] and record["checks"]["genus"] == 0
    assert Genotype.from_dict(record["genotype"]) == Genotype.from_dict(record["genotype"])
    assert check(mesh).ok


def test_same_seed_gives_identical_bytes_from_separate_processes(tmp_path):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        result = run_embryo("grow", "--seed", "9", "--out", "e.obj", cwd=tmp_path / name)
        assert result.returncode == 0, result.stderr
    for suffix in (".obj", ".json"):
        assert (tmp_path / "a" / f"e{suffix}").read_bytes() == (
            tmp_path / "b" / f"e{suffix}").read_bytes()
    other = run_embryo("grow", "--seed", "10", "--out", "f.obj", cwd=tmp_path / "a")
    assert other.returncode == 0
    assert (tmp_path / "a" / "f.obj").read_bytes() != (tmp_path / "a" / "e.obj").read_bytes()


def test_batch_grows_in_parallel_and_any_member_can_be_regrown(tmp_path):
    result = run_embryo("grow", "--count", "3", "--seed", "5", "--cycles", "20", "--jobs",
                        "2", "--out", str(tmp_path / "batch"))
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in (tmp_path / "batch").iterdir())
    assert names == ["contact-sheet.png", "embryo-000.json", "embryo-000.obj",
                     "embryo-001.json", "embryo-001.obj", "embryo-002.json", "embryo-002.obj"]
    alone = run_embryo("grow", "--seed", "5", "--member", "1", "--cycles", "20", "--out",
                       str(tmp_path / "one.obj"))
    assert alone.returncode == 0, alone.stderr
    assert (tmp_path / "one.obj").read_bytes() == (tmp_path / "batch" / "embryo-001.obj"
                                                   ).read_bytes()
    serial = run_embryo("grow", "--count", "3", "--seed", "5", "--cycles", "20", "--jobs",
                        "1", "--out", str(tmp_path / "serial"))
    assert serial.returncode == 0
    for i in range(3):
        assert (tmp_path / "serial" / f"embryo-00{i}.obj").read_bytes() == (
            tmp_path / "batch" / f"embryo-00{i}.obj").read_bytes()
    from PIL import Image
    with Image.open(tmp_path / "batch" / "contact-sheet.png") as sheet:
        assert sheet.size[0] >= 2 * 256


def test_grow_from_a_genotype_file_and_from_a_start_mesh(cli, tmp_path):
    g = Genotype.random(2)
    (tmp_path / "g.json").write_text(g.to_json())
    status, _, err = cli("grow", "--genotype", str(tmp_path / "g.json"), "--cycles", "10",
                         "--out", str(tmp_path / "e.obj"))
    assert status == 0, err
    record = json.loads((tmp_path / "e.json").read_text())
    assert Genotype.from_dict(record["genotype"]) == g
    status, _, err = cli("grow", "--start", str(tmp_path / "e.obj"), "--cycles", "5",
                         "--out", str(tmp_path / "f.obj"))
    assert status == 0, err
    assert json.loads((tmp_path / "f.json").read_text())["start"].endswith("e.obj")


def test_a_grown_embryos_sidecar_serves_as_its_genotype(cli, tmp_path):
    status, _, err = cli("grow", "--seed", "6", "--cycles", "8", "--out",
                         str(tmp_path / "e.obj"))
    assert status == 0, err
    sidecar = json.loads((tmp_path / "e.json").read_text())
    status, _, err = cli("grow", "--genotype", str(tmp_path / "e.json"), "--seed", "6",
                         "--cycles", "8", "--out", str(tmp_path / "again.obj"))
    assert status == 0, err
    # the same genotype and seed: the same embryo, byte for byte
    assert (tmp_path / "again.obj").read_bytes() == (tmp_path / "e.obj").read_bytes()
    assert json.loads((tmp_path / "again.json").read_text())["genotype"] == sidecar["genotype"]
    sidecar["genotype"]["growth"]["speeed"] = 1
    (tmp_path / "bad.json").write_text(json.dumps(sidecar))
    status, _, err = cli("grow", "--genotype", str(tmp_path / "bad.json"), "--out",
                         str(tmp_path / "no.obj"))
    assert status == 2 and len(err.splitlines()) == 1
    assert "bad.json: \"genotype\": unknown gene 'growth.speeed'" in err
    assert not (tmp_path / "no.obj").exists()


def _genotype_with(tmp_path, edit):
    data = Genotype().to_dict()
    edit(data)
    path = tmp_path / "g.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda p: ["--genotype", str(_write(p / "g.json", "{bad json"))],
         r"g.json: not valid JSON"),
        (lambda p: ["--genotype", str(_genotype_with(p, lambda d: d["growth"].update(
            {"speeed": 1})))], r"unknown gene 'growth.speeed'"),
        (lambda p: ["--genotype", str(_genotype_with(p, lambda d: d["division"].update(
            {"cell_size": -1})))], r"gene 'division.cell_size' = -1.0 is out of range"),
        (lambda p: ["--genotype", str(p / "missing.json")], r"genotype file not found"),
        (lambda p: ["--start", str(_write(p / "m.obj", "v 0 0 nan?\n"))], r"m.obj: line 1"),
        (lambda p: ["--start", str(_open_mesh(p))], r"open.obj: not closed"),
        (lambda p: ["--start", str(p / "nothing.obj")], r"mesh file not found"),
        (lambda p: ["--cycles", "-3"], r"--cycles -3 is out of range"),
    ],
)
def test_bad_input_gives_one_line_exit_2_and_writes_nothing(cli, tmp_path, make_args,
                                                           message):
    import re

    args = make_args(tmp_path)
    before = set(tmp_path.iterdir())
    status, _, err = cli("grow", *args, "--out", str(tmp_path / "x.obj"))
    assert status == 2
    assert err.count("\n") == 1 and re.search(message, err), err
    assert "Traceback" not in err
    assert set(tmp_path.iterdir()) == before


def _write(path, text):
    path.write_text(text)
    return path


def _open_mesh(tmp_path):
    from toolkit.io import write_mesh
    from toolkit.mesh import Mesh, icosahedron

    ico = icosahedron()
    return write_mesh(Mesh(ico.vertices, ico.faces[1:]), tmp_path / "open.obj",
                      refuse_unsound=False)


def test_usage_errors_exit_2(cli, tmp_path):
    assert cli("grow")[0] == 2  # --out is required
    assert cli("grow", "--out", str(tmp_path / "x.png"))[0] == 2
    assert cli("grow", "--count", "0", "--out", str(tmp_path / "d"))[0] == 2
    assert cli("frobnicate")[0] == 2


def test_check_reports_sound_and_broken_meshes(cli, tmp_path):
    from toolkit.io import write_mesh
    from toolkit.mesh import Mesh, icosahedron

    ico = icosahedron()
    good = write_mesh(ico, tmp_path / "good.obj")
    bad = write_mesh(Mesh(ico.vertices, ico.faces[:, ::-1]), tmp_path / "bad.obj",
                     refuse_unsound=False)
    status, out, _ = cli("check", str(good))
    assert status == 0 and "ok" in out
    status, out, _ = cli("check", str(good), str(bad))
    assert status == 1 and "inward" in out
    status, out, _ = cli("check", "--json", str(good))
    assert json.loads(out)[str(good)]["ok"] is True
    assert np.isfinite(json.loads(out)[str(good)]["min_angle"])


# The shape measures of a batch (issue 14).

def test_batch_prints_a_shape_table_and_records_the_shape_in_each_sidecar(cli, tmp_path):
    from toolkit.phylogenesis.features import FEATURES, measure

    status, out, err = cli("grow", "--count", "3", "--seed", "5", "--cycles", "10", "--jobs",
                           "1", "--out", str(tmp_path / "batch"))
    assert status == 0, err
    lines = out.splitlines()
    assert lines[0].split() == ["embryo", "cells", "sphericity", "convexity", "obb",
                                "elongation", "lobes"]
    rows = [line.split() for line in lines[1:4]]
    assert [r[0] for r in rows] == ["embryo-000", "embryo-001", "embryo-002"]
    assert lines[4].startswith("10th/50th/90th percentiles: sphericity ")
    assert "convexity" in lines[4] and "obb elongation" in lines[4] and "lobes" in lines[4]
    assert lines[5] == f"{tmp_path / 'batch'}: 3 embryos and contact-sheet.png"
    for row in rows:
        record = json.loads((tmp_path / "batch" / f"{row[0]}.json").read_text())
        shape = record["shape"]
        assert set(shape) == set(FEATURES) and isinstance(shape["lobes"], int)
        assert int(row[1]) == record["cells"]
        assert float(row[2]) == pytest.approx(shape["compactness"], abs=0.005)
        assert float(row[3]) == pytest.approx(shape["convexity"], abs=0.005)
        assert float(row[4]) == pytest.approx(shape["obb_elongation"], abs=0.005)
        assert int(row[5]) == shape["lobes"]
        measured = measure(read_mesh(tmp_path / "batch" / f"{row[0]}.obj"))
        for name in ("compactness", "convexity", "lobes"):
            assert shape[name] == pytest.approx(measured[name], rel=1e-4, abs=1e-6), name
        assert shape["obb_elongation"] == pytest.approx(measured["obb_elongation"], rel=0.01)
    spheric = sorted(float(r[2]) for r in rows)
    assert f"sphericity {np.percentile(spheric, 10):.2f}/{spheric[1]:.2f}/" in lines[4]


def test_one_embryo_prints_its_shape_and_records_it(cli, tmp_path):
    status, out, err = cli("grow", "--seed", "2", "--cycles", "8", "--out",
                           str(tmp_path / "e.obj"))
    assert status == 0, err
    assert re.fullmatch(r".*e\.obj: \d+ cells; sphericity [01]\.\d\d, convexity [01]\.\d\d, "
                        r"obb elongation \d+\.\d\d, lobes \d+\n", out), out
    assert "shape" in json.loads((tmp_path / "e.json").read_text())


# Issue 13's items that live in `embryo grow`: refused with one line, exit 2, nothing written.

def _refused(cli, tmp_path, *args, message, status=2):
    before = sorted(tmp_path.rglob("*"))
    code, _, err = cli("grow", *args)
    assert code == status, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert re.search(message, err), err
    assert sorted(tmp_path.rglob("*")) == before
    return err


def _obj(path, vertices, faces):
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in vertices)
    text += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    path.write_text(text)
    return path


@pytest.mark.parametrize("option", ["--seed", "--member"])
def test_grow_seed_or_member_minus_1_gives_one_line_and_exit_2(cli, tmp_path, option):
    _refused(cli, tmp_path, option, "-1", "--out", str(tmp_path / "e.obj"),
             message=rf"{option} -1 is out of range; expected 0\.\.")


def test_grow_start_with_coincident_vertices_gives_one_line_and_exit_2(cli, tmp_path):
    from toolkit.mesh import icosahedron

    faces = icosahedron().faces
    point = _obj(tmp_path / "point.obj", np.zeros((12, 3)), faces)
    _refused(cli, tmp_path, "--start", str(point), "--out", str(tmp_path / "e.obj"),
             message=r"point.obj: 20 of 20 faces have zero area")
    nan = _obj(tmp_path / "nan.obj", np.full((12, 3), np.nan), faces)
    _refused(cli, tmp_path, "--start", str(nan), "--out", str(tmp_path / "e.obj"),
             message=r"nan.obj: .*NaN")


def test_grow_count_2_jobs_minus_2_gives_one_line_exit_2_and_no_folder(cli, tmp_path):
    _refused(cli, tmp_path, "--count", "2", "--jobs", "-2", "--out", str(tmp_path / "b"),
             message=r"--jobs -2; expected a positive number")


def test_grow_non_utf8_genotype_file_gives_one_line_and_exit_2(cli, tmp_path):
    (tmp_path / "g.json").write_bytes(b'{"growth": "\xff\xfe\x00"}')
    _refused(cli, tmp_path, "--genotype", str(tmp_path / "g.json"), "--out",
             str(tmp_path / "e.obj"), message=r"g.json: not a UTF-8 text file")


def test_grow_count_with_an_open_start_leaves_no_folder(cli, tmp_path):
    start = _open_mesh(tmp_path)
    _refused(cli, tmp_path, "--count", "2", "--start", str(start), "--out",
             str(tmp_path / "b"), message=r"open.obj: not closed")


def test_grow_start_non_manifold_is_refused_like_evolve(cli, tmp_path):
    # Two tetrahedra sharing one vertex: closed, every edge shared by two faces, yet the
    # surface pinches to a point at vertex 0.
    tetra = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    vertices = np.vstack([tetra, -tetra[1:]])
    second = np.where(faces > 0, faces + 3, 0)[:, ::-1]  # point reflection: reverse winding
    pinched = _obj(tmp_path / "pinched.obj", vertices, np.vstack([faces, second]))
    _refused(cli, tmp_path, "--start", str(pinched), "--out", str(tmp_path / "e.obj"),
             message=r"pinched.obj: not a 2-manifold")
    _refused(cli, tmp_path, "--count", "2", "--start", str(pinched), "--out",
             str(tmp_path / "b"), message=r"pinched.obj: not a 2-manifold")


def test_grow_output_never_replaces_its_start_mesh(cli, tmp_path):
    from toolkit.io import write_mesh
    from toolkit.mesh import icosahedron

    start = write_mesh(icosahedron(), tmp_path / "e.obj", {"note": "mine"})
    _refused(cli, tmp_path, "--start", str(start), "--cycles", "1", "--out", str(start),
             message=r"output .*e.obj would overwrite the input .*e.obj")


def _unsound_member(bad_members):
    """A stand-in for ``seeded`` whose members in ``bad_members`` self-intersect: an
    icosahedron with one vertex pushed through the far side."""
    from toolkit.mesh import icosahedron
    from toolkit.morphogenesis import seeded

    def fake(seed, member=None, genotype=None, cycles=40, start=None):
        embryo = seeded(seed, member, genotype, min(cycles, 3), start)
        if member not in bad_members:
            return embryo
        ico = icosahedron()
        vertices = ico.vertices.copy()
        vertices[0] *= -1.6
        return replace(embryo, mesh=ico.with_vertices(vertices),
                       concentration=np.zeros((20, embryo.concentration.shape[1])),
                       material=ico.vertices)

    return fake


def test_no_unsound_mesh_is_written_with_exit_status_0(cli, tmp_path, monkeypatch):
    import toolkit.cli.grow as grow

    monkeypatch.setattr(grow, "seeded", _unsound_member({None, 1}))
    _refused(cli, tmp_path, "--seed", "1", "--cycles", "80", "--out", str(tmp_path / "e.obj"),
             status=1, message=r"^embryo grow: error: e: 10 self-intersecting face pairs "
                               r"after 80 cycles; nothing written$")
    _refused(cli, tmp_path, "--count", "3", "--jobs", "1", "--out", str(tmp_path / "b"),
             status=1, message=r"embryo-001: 10 self-intersecting face pairs after 40 "
                               r"cycles; nothing written")
    monkeypatch.setattr(grow, "seeded", _unsound_member({0, 2}))
    _refused(cli, tmp_path, "--count", "3", "--jobs", "1", "--out", str(tmp_path / "b"),
             status=1, message=r"embryo-000: .* \(and 1 more unsound\); nothing written")
    # An existing folder keeps exactly what it had.
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "keep.txt").write_text("x")
    _refused(cli, tmp_path, "--count", "3", "--jobs", "1", "--out", str(tmp_path / "b"),
             status=1, message=r"embryo-000")
