import json
import re

import pytest

from toolkit.io import write_mesh
from toolkit.mesh import Mesh, icosahedron

SMALL = """seed = 3
division_until = 1
[[generations]]
children = 2
cycles = 20
differentiate = 4
mutation = 6.0
[[generations]]
children = 4
cycles = 4
"""


@pytest.fixture
def lineage_dir(cli, tmp_path):
    recipe = tmp_path / "small.toml"
    recipe.write_text(SMALL)
    status, out, err = cli("evolve", str(recipe), "--out", str(tmp_path / "lin"), "--jobs",
                           "1")
    assert status == 0, err
    assert "categories K: 4, L: 4" in out
    return tmp_path / "lin"


def test_evolve_writes_lineage_meshes_and_family_tree(lineage_dir):
    data = json.loads((lineage_dir / "lineage.json").read_text())
    assert len(data["specimens"]) == 11
    assert all((lineage_dir / r["mesh"]).is_file() for r in data["specimens"])
    assert (lineage_dir / "family-tree.png").stat().st_size > 1000


def test_similarity_reports_categories_and_genealogy(cli, lineage_dir, tmp_path):
    status, out, err = cli("similarity", str(lineage_dir), "--out", str(tmp_path / "sim"))
    assert status == 0, err
    report = json.loads((tmp_path / "sim" / "similarity.json").read_text())
    assert report["method"] == "procrustes" and report["members"] == 8
    pair = report["pairs"]["K-L"]
    assert pair["merge_height"] >= max(c["merge_height"] for c in report["categories"].values())
    assert -1.0 <= report["genealogy_correlation"] <= 1.0
    assert (tmp_path / "sim" / "dendrogram.png").is_file()
    assert "genealogy correlation" in out


def test_similarity_refuses_a_tampered_lineage(cli, lineage_dir, tmp_path):
    mesh = lineage_dir / "meshes" / "G2-0.obj"
    mesh.write_text(mesh.read_text() + "# edited\n")
    status, _, err = cli("similarity", str(lineage_dir), "--out", str(tmp_path / "s"))
    assert status == 2 and "does not match the lineage file" in err


@pytest.mark.parametrize(
    ("recipe", "message"),
    [
        ("seed = 1\nspeed = 3\n", r"unknown setting 'speed'"),
        ("[[generations]]\nchildren = 0\n", r"setting 'generations\[0\].children' = 0 is out"),
        ('[ancestor]\nkind = "mesh"\npath = "nothing.obj"\n', r"mesh file not found"),
        ('[ancestor]\nkind = "mesh"\npath = "open.obj"\n', r"open.obj: not closed"),
        ("[mutation]\ngenes = [\"growth.speed\"]\n", r"unknown gene 'growth.speed'"),
        ("seed = [\n", r"not valid TOML"),
    ],
)
def test_bad_recipes_exit_2_with_one_line(cli, tmp_path, recipe, message):
    ico = icosahedron()
    write_mesh(Mesh(ico.vertices, ico.faces[2:]), tmp_path / "open.obj", refuse_unsound=False)
    path = tmp_path / "r.toml"
    path.write_text(recipe)
    status, _, err = cli("evolve", str(path), "--out", str(tmp_path / "out"), "--jobs", "1")
    assert status == 2 and err.count("\n") == 1 and re.search(message, err), err
    assert not (tmp_path / "out" / "lineage.json").exists()


def test_missing_recipe_and_missing_lineage(cli, tmp_path):
    assert cli("evolve", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o"))[0] == 2
    status, _, err = cli("similarity", str(tmp_path / "none"), "--out", str(tmp_path / "o"))
    assert status == 2 and "lineage file not found" in err


def test_select_writes_the_extended_lineage_selection_and_figure(cli, lineage_dir, tmp_path):
    status, _, err = cli("select", str(lineage_dir), "--category", "K", "--count", "6",
                         "--tolerance", "0.3", "--jobs", "1", "--out", str(tmp_path / "sel"))
    assert status == 0, err
    report = json.loads((tmp_path / "sel" / "selection.json").read_text())
    assert len(report["members"]) == 6 and report["feature"] == "size"
    assert report["pool"] >= 6 and report["selected_statistics"]["n"] == 6
    assert (tmp_path / "sel" / "distribution.png").is_file()
    extended = json.loads((tmp_path / "sel" / "lineage.json").read_text())
    assert set(report["members"]) <= set(extended["categories"]["K"])
    status, _, err = cli("select", str(lineage_dir), "--category", "Q", "--count", "3",
                         "--out", str(tmp_path / "s2"))
    assert status == 2 and "category 'Q' is not in the lineage" in err


def test_select_of_three_or_fewer_members_reports_without_a_bimodality_coefficient(
        cli, lineage_dir, tmp_path):
    status, out, err = cli("select", str(lineage_dir), "--category", "K", "--count", "3",
                           "--tolerance", "1", "--jobs", "1", "--out", str(tmp_path / "sel"))
    assert status == 0, err
    assert "bimodality coefficient n/a" in out
    report = json.loads((tmp_path / "sel" / "selection.json").read_text())
    assert report["selected_statistics"]["bimodality_coefficient"] is None


@pytest.mark.parametrize("command", ["select", "similarity"])
def test_a_binary_lineage_file_is_refused_in_one_line(cli, tmp_path, command):
    (tmp_path / "lin").mkdir()
    (tmp_path / "lin" / "lineage.json").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    extra = ["--category", "K", "--count", "3"] if command == "select" else []
    status, _, err = cli(command, str(tmp_path / "lin"), *extra, "--out", str(tmp_path / "o"))
    assert status == 2 and "not valid JSON" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_select_and_similarity_never_write_into_their_input_lineage(cli, lineage_dir):
    before = {p: p.read_bytes() for p in lineage_dir.rglob("*") if p.is_file()}
    status, _, err = cli("similarity", str(lineage_dir), "--out", str(lineage_dir / "meshes"))
    assert status == 0, err  # new names beside the inputs are fine
    status, _, err = cli("select", str(lineage_dir), "--category", "K", "--count", "3",
                         "--tolerance", "1", "--jobs", "1", "--out", str(lineage_dir))
    assert status == 2 and "would overwrite the input" in err
    assert all(p.read_bytes() == data for p, data in before.items())
