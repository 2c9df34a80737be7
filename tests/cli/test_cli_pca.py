import json

import numpy as np
import pytest
import trimesh

from toolkit.io import read_mesh, write_mesh
from toolkit.mesh import Mesh


@pytest.fixture
def meshes(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=2)
    rng = np.random.default_rng(1)
    paths = []
    for i in range(8):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        v = s.vertices * (1 + 0.4 * np.exp(3 * (s.vertices @ d - 1)))[:, None]
        paths.append(write_mesh(Mesh(v, s.faces), tmp_path / f"m{i}.obj"))
    return paths


def test_fit_then_strip_grid_and_sample(cli, tmp_path, meshes):
    space = tmp_path / "space.npz"
    status, _, err = cli("pca", "fit", *map(str, meshes), "--scale", "sd", "--out",
                         str(space))
    assert status == 0, err
    summary = json.loads(space.with_suffix(".json").read_text())
    assert summary["components"] == 7 and summary["scale"] == "sd"
    assert sum(summary["explained_variance_ratio"]) == pytest.approx(1.0)
    mean = read_mesh(tmp_path / "space-mean.obj")
    expected = np.mean([read_mesh(p).vertices for p in meshes], axis=0)
    assert np.allclose(mean.vertices, expected)
    status, _, err = cli("pca", "sample", str(space), "--strip", "1", "--out",
                         str(tmp_path / "s"))
    assert status == 0, err
    objs = sorted((tmp_path / "s").glob("pc1-*.obj"))
    assert len(objs) == 21 and (tmp_path / "s" / "strip.png").is_file()
    assert np.allclose(read_mesh(objs[10]).vertices, mean.vertices)  # weight 0 is the mean
    record = json.loads((tmp_path / "s" / "pc1-00.json").read_text())
    assert record["weight"] == 2.0 and record["scale"] == "sd"
    status, _, err = cli("pca", "sample", str(space), "--grid", "1", "2", "--weights", "1",
                         "0", "-1", "--out", str(tmp_path / "g"))
    assert status == 0 and len(list((tmp_path / "g").glob("grid-*.obj"))) == 9, err
    status, _, err = cli("pca", "sample", str(space), "--count", "4", "--seed", "3", "--out",
                         str(tmp_path / "r"))
    assert status == 0 and len(list((tmp_path / "r").glob("sample-*.obj"))) == 4, err


def test_bad_pca_requests(cli, tmp_path, meshes):
    other = trimesh.creation.icosphere(subdivisions=1)
    odd = write_mesh(Mesh(other.vertices, other.faces), tmp_path / "odd.obj")
    status, _, err = cli("pca", "fit", str(meshes[0]), str(odd), "--out",
                         str(tmp_path / "x.npz"))
    assert status == 2 and "does not correspond" in err
    status, _, err = cli("pca", "sample", str(tmp_path / "none.npz"), "--strip", "1",
                         "--out", str(tmp_path / "y"))
    assert status == 2 and "none.npz" in err
    space = tmp_path / "space.npz"
    assert cli("pca", "fit", *map(str, meshes), "--out", str(space))[0] == 0
    status, _, err = cli("pca", "sample", str(space), "--strip", "9", "--out",
                         str(tmp_path / "z"))
    assert status == 2 and "components 1..7" in err


def test_print_through_the_command_line(cli, tmp_path):
    from toolkit.morphogenesis import seeded

    path = write_mesh(seeded(1, cycles=25).mesh, tmp_path / "e.obj")
    status, out, err = cli("print", str(path), "--size-mm", "60", "--out", str(tmp_path / "p"))
    assert status == 0, err
    assert (tmp_path / "p" / "e.stl").is_file() and "printable" in out
    status, _, err = cli("print", str(tmp_path / "missing.obj"), "--out", str(tmp_path / "q"))
    assert status == 2 and "missing.obj" in err


@pytest.fixture
def space(cli, tmp_path, meshes):
    path = tmp_path / "space.npz"
    assert cli("pca", "fit", *map(str, meshes), "--out", str(path))[0] == 0
    return path


@pytest.mark.parametrize("options", [
    ["--strip", "0"], ["--strip", "999"], ["--strip", "1", "--weights", "nan"],
    ["--strip", "1", "--weights", "1e300"], ["--grid", "1", "99"], ["--count", "0"],
    ["--count", "3", "--spread", "-1"], ["--count", "3", "--spread", "nan"],
])
def test_pca_sample_refusals_leave_no_folder(cli, tmp_path, space, options):
    status, _, err = cli("pca", "sample", str(space), *options, "--out", str(tmp_path / "o"))
    assert status == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_pca_fit_and_sample_refuse_to_write_over_their_inputs(cli, tmp_path, meshes, space):
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    status, _, err = cli("pca", "fit", *map(str, meshes), "--out", str(tmp_path / "m0.npz"))
    assert status == 0, err  # m0.npz, m0.json, m0-mean.obj: m0.json is m0.obj's sidecar name
    (tmp_path / "m0.npz").unlink(), (tmp_path / "m0.json").unlink()
    (tmp_path / "m0-mean.obj").unlink(), (tmp_path / "m0-mean.json").unlink()
    write_mesh(read_mesh(meshes[1]), meshes[1], {"genotype": "record"})
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    status, _, err = cli("pca", "fit", *map(str, meshes), "--out", str(tmp_path / "m1.npz"))
    assert status == 2 and "would overwrite the input" in err and "m1.json" in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_a_sample_far_outside_the_space_that_crosses_itself_is_refused(cli, tmp_path, meshes):
    space = tmp_path / "space.npz"
    assert cli("pca", "fit", *map(str, meshes), "--scale", "sd", "--out", str(space))[0] == 0
    before = sorted(p.name for p in tmp_path.iterdir())
    status, _, err = cli("pca", "sample", str(space), "--strip", "1", "--weights", "0", "40",
                         "--out", str(tmp_path / "s"))
    assert status == 1 and len(err.strip().splitlines()) == 1, err
    assert "pc1-01.obj" in err and "not written" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_fit_aligns_on_request_and_warns_below_thirty_objects(cli, tmp_path, meshes):
    space = tmp_path / "space.npz"
    status, _, err = cli("pca", "fit", *map(str, meshes), "--align", "--out", str(space))
    assert status == 0
    assert json.loads(space.with_suffix(".json").read_text())["aligned"] is True
    assert err.count("\n") == 1 and "warning: a shape space of 8 objects" in err
    assert "at least 30" in err


def test_a_strip_that_would_cross_itself_can_be_clamped_instead(cli, tmp_path, meshes):
    from toolkit.meshcheck import check

    space = tmp_path / "space.npz"
    assert cli("pca", "fit", *map(str, meshes), "--scale", "sd", "--out", str(space))[0] == 0
    status, _, err = cli("pca", "sample", str(space), "--strip", "1", "--weights", "0", "40",
                         "-40", "--clamp", "--out", str(tmp_path / "s"))
    assert status == 0, err
    assert err.count("\n") == 1 and "warning: 2 weights clamped" in err
    records = [json.loads((tmp_path / "s" / f"pc1-{i:02d}.json").read_text()) for i in range(3)]
    assert records[0]["weight"] == 0.0 and "asked" not in records[0]
    assert records[1]["asked"] == 40.0 and 0 < records[1]["weight"] < 40
    assert records[2]["asked"] == -40.0 and -40 < records[2]["weight"] < 0
    for i in range(3):
        assert check(read_mesh(tmp_path / "s" / f"pc1-{i:02d}.obj")).sound


def test_grid_points_and_samples_that_would_cross_themselves_can_be_clamped(cli, tmp_path,
                                                                           meshes):
    from toolkit.meshcheck import check

    space = tmp_path / "space.npz"
    assert cli("pca", "fit", *map(str, meshes), "--scale", "sd", "--out", str(space))[0] == 0
    status, _, err = cli("pca", "sample", str(space), "--grid", "1", "2", "--weights", "30",
                         "0", "--out", str(tmp_path / "g"))
    assert status == 1 and "not written" in err and not (tmp_path / "g").exists()
    status, _, err = cli("pca", "sample", str(space), "--grid", "1", "2", "--weights", "30",
                         "0", "--clamp", "--out", str(tmp_path / "g"))
    assert status == 0 and err.count("\n") == 1 and "of 4 grid points brought toward" in err
    records = [json.loads((tmp_path / "g" / f"grid-{i:03d}.json").read_text())
               for i in range(4)]
    assert 0 < records[0]["scaled"] < 1 and "scaled" not in records[3]  # +30,+30; 0,0
    status, _, err = cli("pca", "sample", str(space), "--count", "6", "--spread", "20",
                         "--seed", "1", "--clamp", "--out", str(tmp_path / "n"))
    assert status == 0 and "samples brought toward the mean" in err, err
    for folder, count in (("g", 4), ("n", 6)):
        names = sorted((tmp_path / folder).glob("*.obj"))
        assert len(names) == count
        assert all(check(read_mesh(p)).sound for p in names)
