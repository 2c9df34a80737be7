import json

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
        (lambda p: ["--start", str(_open_mesh(p))], r"open.obj: mesh is not closed: edge"),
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
    return write_mesh(Mesh(ico.vertices, ico.faces[1:]), tmp_path / "open.obj")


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
    bad = write_mesh(Mesh(ico.vertices, ico.faces[:, ::-1]), tmp_path / "bad.obj")
    status, out, _ = cli("check", str(good))
    assert status == 0 and "ok" in out
    status, out, _ = cli("check", str(good), str(bad))
    assert status == 1 and "inward" in out
    status, out, _ = cli("check", "--json", str(good))
    assert json.loads(out)[str(good)]["ok"] is True
    assert np.isfinite(json.loads(out)[str(good)]["min_angle"])
