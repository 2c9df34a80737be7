import json
import re

import numpy as np
import pytest
from PIL import Image

from conftest import run_embryo
from toolkit.io import sha256_of, write_mesh
from toolkit.mesh import Mesh, icosahedron


@pytest.fixture
def meshes(tmp_path):
    from toolkit.morphogenesis import seeded

    paths = []
    for seed in (1, 2):
        paths.append(write_mesh(seeded(seed, cycles=20).mesh, tmp_path / f"e{seed}.obj"))
    return paths


def test_render_writes_image_mask_and_provenance(cli, tmp_path, meshes):
    status, _, err = cli("render", *map(str, meshes), "--out", str(tmp_path / "img"),
                         "--size-px", "200", "--azimuth", "-40", "--material", "marble",
                         "--background", "noise", "--jobs", "1", "--sheet")
    assert status == 0, err
    folder = tmp_path / "img"
    assert sorted(p.name for p in folder.iterdir()) == [
        "contact-sheet.png", "e1-mask.png", "e1.json", "e1.png", "e2-mask.png", "e2.json",
        "e2.png"]
    record = json.loads((folder / "e1.json").read_text())
    assert record["sha256"] == sha256_of(folder / "e1.png")
    assert record["mesh_sha256"] == sha256_of(meshes[0])
    assert record["scene"]["view"]["azimuth"] == -40
    assert record["scene"]["material"]["kind"] == "marble"
    assert "GL_RENDERER" in record["opengl"]
    with Image.open(folder / "e1-mask.png") as mask:
        ys, xs = np.nonzero(np.asarray(mask) >= 128)
    assert abs(max(np.ptp(xs), np.ptp(ys)) + 1 - 200) <= 2


def test_scene_file_and_options_combine(cli, tmp_path, meshes):
    scene = tmp_path / "scene.toml"
    scene.write_text('width = 320\nheight = 240\n[background]\nkind = "leafy"\ntile = 64\n')
    status, _, err = cli("render", str(meshes[0]), "--out", str(tmp_path / "o"), "--scene",
                         str(scene), "--elevation", "60", "--jobs", "1")
    assert status == 0, err
    record = json.loads((tmp_path / "o" / "e1.json").read_text())
    assert (record["scene"]["width"], record["scene"]["view"]["elevation"]) == (320, 60)
    assert record["scene"]["background"]["kind"] == "leafy"
    with Image.open(tmp_path / "o" / "e1.png") as img:
        assert img.size == (320, 240)


def test_camouflage_option(cli, tmp_path, meshes):
    status, _, err = cli("render", str(meshes[0]), "--out", str(tmp_path / "c"),
                         "--camouflage", "leafy", "--distractors", "3", "--seed", "7",
                         "--fill", "0.3", "--position", "0.4", "-0.4", "--jobs", "1")
    assert status == 0, err
    scene = json.loads((tmp_path / "c" / "e1.json").read_text())["scene"]
    assert scene["material"]["kind"] == scene["background"]["kind"] == "leafy"
    assert scene["distractors"]["count"] == 3 and scene["material"]["seed"] == 7


def test_two_processes_and_any_job_count_give_identical_bytes(tmp_path, meshes):
    args = [*map(str, meshes), "--camouflage", "marble", "--seed", "3"]
    one = run_embryo("render", *args, "--out", str(tmp_path / "a"), "--jobs", "1")
    two = run_embryo("render", *args, "--out", str(tmp_path / "b"), "--jobs", "2")
    assert one.returncode == 0 and two.returncode == 0, one.stderr + two.stderr
    for name in ("e1.png", "e1-mask.png", "e2.png", "e1.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def _empty_obj(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    return path


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (lambda p: ["--material", "image", "--texture", str(p / "missing.png")],
         r"texture file not found: .*missing.png"),
        (lambda p: ["--bg-image", str(p / "nothere.jpg")], r"texture file not found"),
        (lambda p: ["--width", "0"], r"setting 'width' = 0 is out of range"),
        (lambda p: ["--elevation", "120"], r"setting 'view.elevation' = 120.0 is out of range"),
        (lambda p: ["--distance", "0.5"], r"setting 'view.distance' = 0.5 is out of range"),
        (lambda p: ["--size-px", "16000", "--distance", "1.1", "--fov", "120"],
         r"does not fit in front of a camera"),
        (lambda p: ["--scene", str(p / "none.toml")], r"scene file not found"),
        (lambda p: [str(_empty_obj(p))], r"empty.obj: mesh has no faces"),
        (lambda p: [str(p / "ghost.obj")], r"mesh file not found"),
    ],
)
def test_bad_input_gives_one_line_exit_2_and_writes_no_image(cli, tmp_path, meshes, extra,
                                                             message):
    args = extra(tmp_path)
    status, _, err = cli("render", str(meshes[0]), *args, "--out", str(tmp_path / "bad"),
                         "--jobs", "1")
    assert status == 2
    assert err.count("\n") == 1 and re.search(message, err), err
    assert not list((tmp_path / "bad").glob("*.png"))  # (a missing folder globs nothing)


def test_duplicate_names_are_refused(cli, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = write_mesh(icosahedron(), tmp_path / "a" / "x.obj")
    second = write_mesh(Mesh(icosahedron().vertices * 2, icosahedron().faces),
                        tmp_path / "b" / "x.obj")
    status, _, err = cli("render", str(first), str(second), "--out", str(tmp_path / "o"))
    assert status == 2 and "would both be written as x.png" in err


def test_meshes_whose_outputs_share_a_name_are_refused(cli, tmp_path):
    x = write_mesh(icosahedron(), tmp_path / "x.obj")
    x_mask = write_mesh(icosahedron(), tmp_path / "x-mask.obj")
    status, _, err = cli("render", str(x), str(x_mask), "--out", str(tmp_path / "r"))
    assert status == 2 and "would both be written as x-mask.png" in err
    assert not (tmp_path / "r").exists()


def test_render_refuses_to_replace_the_meshes_genotype_record(cli, tmp_path):
    mesh = write_mesh(icosahedron(), tmp_path / "e.obj", {"genotype": {"g": 1}})
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    status, _, err = cli("render", str(mesh), "--out", str(tmp_path), "--width", "64",
                         "--height", "64", "--jobs", "1")
    assert status == 2 and "would overwrite the input" in err and "e.json" in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_batch_failing_part_way_writes_no_image(cli, tmp_path):
    good = write_mesh(icosahedron(), tmp_path / "e.obj")
    point = tmp_path / "point.obj"
    point.write_text("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n")
    status, _, err = cli("render", str(good), str(point), "--out", str(tmp_path / "r"),
                         "--width", "64", "--height", "64", "--jobs", "1")
    assert status == 2 and err.count("\n") == 1, err
    assert not (tmp_path / "r").exists()


def test_a_garbage_texture_is_refused_in_one_line_leaving_nothing(cli, tmp_path):
    mesh = write_mesh(icosahedron(), tmp_path / "e.obj")
    (tmp_path / "garbage.png").write_bytes(b"not a png at all")
    status, _, err = cli("render", str(mesh), "--texture", str(tmp_path / "garbage.png"),
                         "--out", str(tmp_path / "r"), "--width", "64", "--height", "64",
                         "--jobs", "1")
    assert status == 2 and err.count("\n") == 1 and "garbage.png" in err, err
    assert not (tmp_path / "r").exists()
