"""Building stimulus sets: determinism across executors, resuming, verifying, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from stimset_recipes import write_tiny

from conftest import crossing_pair, run_embryo
from toolkit.io import read_mesh
from toolkit.stimset.build import build
from toolkit.stimset.executors import Dask, Local
from toolkit.stimset.manifest import load_set, verify
from toolkit.stimset.recipe import RecipeError, read_recipe


def unpack(files: dict[str, bytes], folder: Path) -> None:
    """Write a :func:`snapshot` back into ``folder``."""
    for name, data in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file of a folder by relative path (the whole set, byte for byte)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, bytes]]:
    """The tiny set built once in this process (1 worker)."""
    base = tmp_path_factory.mktemp("reference")
    recipe = write_tiny(base)
    with Local(1) as executor:
        build(read_recipe(recipe), base / "set", executor)
    return recipe, snapshot(base / "set")


def test_set_holds_every_file_with_its_hash(reference):
    _, files = reference
    manifest = json.loads(files["manifest.json"])
    assert manifest["categories"] == ["K", "L"]
    assert len(manifest["exemplars"]) == 8
    roles = [e["role"] for e in manifest["exemplars"]]
    assert roles.count("train") == 6 and roles.count("test") == 2
    assert len(manifest["stimuli"]) == 6 * 2 + 2 * 1
    for relative in manifest["files"]:
        assert relative in files
    assert {"sheets/K.png", "sheets/L.png", "lineage/lineage.json",
            "lineage/family-tree.png"} <= set(manifest["files"])
    # the recipe and its lineage recipe travel with the set, and every image has its seed
    assert manifest["recipe"]["set"]["name"] == "tiny"
    assert manifest["recipe"]["lineage"]["seed"] == 3
    assert all(s["seed"][:2] == [7, 3] for s in manifest["stimuli"])
    assert not any(name.startswith(".build") for name in files)


def test_views_differ_and_follow_the_ranges(reference):
    _, files = reference
    stimuli = json.loads(files["manifest.json"])["stimuli"]
    azimuths = [s["scene"]["view"]["azimuth"] for s in stimuli]
    fills = [s["scene"]["size"]["fill"] for s in stimuli]
    assert len(set(azimuths)) == len(stimuli)
    assert all(0.0 <= a <= 360.0 for a in azimuths) and all(0.6 <= f <= 0.75 for f in fills)
    images = [files[s["image"]] for s in stimuli]
    assert len(set(images)) == len(images)


@pytest.mark.slow
def test_same_set_with_two_workers_and_on_dask(reference, tmp_path):
    recipe, files = reference
    with Local(2) as executor:
        build(read_recipe(recipe), tmp_path / "two", executor)
    assert snapshot(tmp_path / "two") == files
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client, \
            Dask(client) as executor:
        assert executor.workers == 2
        build(read_recipe(recipe), tmp_path / "dask", executor)
    assert snapshot(tmp_path / "dask") == files


def _profiling(dask_worker):  # runs on the worker
    from toolkit.stimset.daskworker import glibc_thresholds

    return (sorted(k for k in dask_worker.periodic_callbacks if "profile" in k),
            dask_worker.periodic_callbacks["tick"].callback_time, glibc_thresholds())


def test_the_preload_quiets_every_server_stops_the_profiler_and_sets_the_trim_threshold():
    from distributed import Client, LocalCluster

    for preload, profilers, tick in (([], ["profile", "profile-cycle"], 20.0),
                                     (["toolkit.stimset.daskworker"], [], 1000.0)):
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, preload=preload,
                          preload_nanny=preload,
                          scheduler_kwargs={"preload": preload}, dashboard_address=None
                          ) as cluster, Client(cluster) as client:
            (callbacks, worker_tick, trimmed), = client.run(_profiling).values()
            nanny, = cluster.workers.values()
            servers = {"scheduler": cluster.scheduler, "nanny": nanny}
            ticks = {name: s.periodic_callbacks["tick"].callback_time
                     for name, s in servers.items()}
        assert callbacks == profilers
        assert {"worker": worker_tick, **ticks} == dict.fromkeys(
            ("worker", "scheduler", "nanny"), tick)
        assert trimmed  # glibc took the settings


def test_rebuild_of_a_finished_set_changes_nothing(reference, tmp_path):
    recipe, files = reference
    out = tmp_path / "set"
    unpack(files, out)
    (out / "images" / "K-00-v0.png").unlink()
    with Local(1) as executor:
        build(read_recipe(recipe), out, executor)
    assert snapshot(out) == files


def test_verify_names_a_changed_and_a_missing_file(reference, tmp_path):
    _, files = reference
    out = tmp_path / "set"
    unpack(files, out)
    status, _, _ = run_embryo("verify", str(out)).returncode, None, None
    assert status == 0
    stimuli = json.loads(files["manifest.json"])["stimuli"]
    changed = out / stimuli[3]["image"]
    data = bytearray(changed.read_bytes())
    data[len(data) // 2] ^= 0x01
    changed.write_bytes(bytes(data))
    (out / stimuli[5]["mask"]).unlink()
    result = run_embryo("verify", str(out))
    assert result.returncode == 1
    assert f"changed: {stimuli[3]['image']}" in result.stderr
    assert f"missing: {stimuli[5]['mask']}" in result.stderr
    assert len(verify(load_set(out))) == 2


@pytest.mark.slow
def test_build_killed_halfway_ends_identical(reference, tmp_path):
    recipe, files = reference
    out = tmp_path / "set"
    command = [sys.executable, "-m", "toolkit.cli.main", "build", str(recipe), "--out",
               str(out), "--workers", "1", "--no-observer"]
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    done = out / ".build" / "done"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if done.is_dir() and len(list(done.glob("*.json"))) >= 2:
            break
        time.sleep(0.01)
    assert process.poll() is None, "the build finished before it could be killed"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert not (out / "manifest.json").exists()
    finished = len(list(done.glob("*.json")))
    assert 2 <= finished < 8
    result = run_embryo("build", str(recipe), "--out", str(out), "--workers", "2",
                        "--no-observer")
    assert result.returncode == 0, result.stderr
    assert snapshot(out) == files


def test_other_sources_pca_morph_meshes(tmp_path):
    from toolkit.io import write_mesh
    from toolkit.mesh import icosahedron

    meshes = tmp_path / "shapes"
    meshes.mkdir()
    for i in range(3):
        ico = icosahedron()
        write_mesh(ico.with_vertices(ico.vertices * (1.0 + 0.2 * i)), meshes / f"m{i}.obj")
    body = """\
name = "sources"
seed = 2
lineage = "lineage.toml"
[[categories]]
name = "P"
source = "pca"
category = "K"
exemplars = 3
train = 2
[[categories]]
name = "M"
source = "morph"
between = ["G2-0", "G2-5"]
t = [0.2, 0.8]
exemplars = 3
train = 2
[[categories]]
name = "F"
source = "meshes"
paths = ["shapes/m*.obj"]
exemplars = 3
train = 2
[rendering.scene]
width = 32
height = 32
samples = 0
[counterbalance]
keys = ["a", "s", "d"]
"""
    recipe = write_tiny(tmp_path, body=body, name="sources.toml")
    with Local(1) as executor:
        stimset = build(read_recipe(recipe), tmp_path / "set", executor)
    origins = {e.id: e.origin for e in stimset.exemplars}
    assert [origins[f"M-0{i}"]["t"] for i in range(3)] == [0.2, 0.5, 0.8]
    assert origins["P-01"]["pca"] == "K" and origins["F-02"]["file"] == "m2.obj"
    p = [read_mesh(stimset.path(f"meshes/P-0{i}.obj")) for i in range(3)]
    assert np.array_equal(p[0].faces, p[1].faces)
    assert not np.allclose(p[0].vertices, p[1].vertices)
    f = read_mesh(stimset.path("meshes/F-02.obj"))
    assert np.allclose(f.vertices, icosahedron().vertices * 1.4)
    assert verify(stimset) == []


def test_a_continuum_morphs_test_exemplars_into_each_other(tmp_path):
    from toolkit.experiment.config import Config
    from toolkit.experiment.design import schedule
    from toolkit.stimset import counterbalance as cb

    body = Path(write_tiny(tmp_path)).read_text().replace("views_train = 2", "views_train = 1")
    recipe = write_tiny(tmp_path, "folds = 2\n[continuum]\nbetween = [\"K\", \"L\"]\n"
                                  "levels = 4\npairs = 1\n", body=body)
    with Local(1) as executor:
        stimset = build(read_recipe(recipe), tmp_path / "set", executor)
    morphs = [e for e in stimset.exemplars if e.morph_level is not None]
    assert [e.id for e in morphs] == [f"KL-00-0{j}" for j in range(4)]
    assert [e.morph_level for e in morphs] == [0.0, 1 / 3, 2 / 3, 1.0]
    assert [e.category for e in morphs] == ["K", "K", "L", "L"]  # the nearer end's
    k, l_ = (next(e for e in stimset.exemplars if e.id == i) for i in morphs[0].origin["morph"])
    assert (k.category, k.role, l_.category, l_.role) == ("K", "test", "L", "test")
    # The ends are the exemplars themselves; the levels between lie on the line joining them.
    ends = [read_mesh(stimset.path(e.mesh)) for e in (k, l_)]
    for e in morphs:
        mesh = read_mesh(stimset.path(e.mesh))
        expected = (1 - e.morph_level) * ends[0].vertices + e.morph_level * ends[1].vertices
        assert np.allclose(mesh.vertices, expected, atol=1e-6)
    # Every level is seen from the same views, so along the continuum only the shape changes.
    scenes = [[s.scene for s in stimset.stimuli if s.exemplar == e.id] for e in morphs]
    assert scenes[0] and all(views == scenes[0] for views in scenes)
    assert len({str(s.seed) for s in stimset.stimuli if s.exemplar in {k.id, morphs[0].id}}
               ) == 2 * len(scenes[0])
    assert verify(stimset) == []
    # Folds rotate the other exemplars' roles; morphs are test items under every rotation.
    design = read_recipe(recipe).recipe.counterbalance
    for rotation in range(2):
        roles = cb.roles(stimset, design, rotation)
        assert all(roles[e.id] == "test" for e in morphs)
        assert {roles[e.id] for e in stimset.exemplars if e.morph_level is None} == {
            "train", "test"}
    cb.prepare(stimset, design, 1)
    trials = schedule(stimset, cb.claim(stimset, "P01"), Config(), 1)
    levels = {t["stimulus"].rsplit("-v", 1)[0]: t["morph_level"] for t in trials}
    assert all(levels[e.id] == e.morph_level for e in morphs)
    assert {levels[e.id] for e in stimset.exemplars if e.morph_level is None} == {None}


@pytest.mark.parametrize(("extra", "message"), [
    ("colour = 3\n", "unknown setting 'counterbalance.colour'"),
    ("folds = 2\n", "each needs as many images; expected views_train = views_test"),
    ("folds = 1\n", "'counterbalance.folds' = 1; expected 0"),
    ("[[categories]]\nname = \"L\"\n", "category names"),
    ("[[categories]]\nname = \"Q\"\nsource = \"meshes\"\npaths = [\"nope.obj\"]\n"
     "exemplars = 1\ntrain = 1\n", "mesh file not found"),
    ("[[categories]]\nname = \"Q\"\nexemplars = 3\ntrain = 4\n", "train = 4 exceeds"),
    ("[[categories]]\nname = \"Q\"\nfeature = \"size\"\ndistinct = 0.1\n",
     "category 'Q': 'distinct' chooses lineage members by shape; it needs source 'lineage' "
     "without 'feature'"),
    ("[continuum]\nbetween = [\"K\", \"Q\"]\n", "'continuum.between' names category 'Q'"),
    ("[continuum]\nbetween = [\"K\", \"K\"]\n", "expected two different categories"),
    ("[continuum]\nbetween = [\"K\", \"L\"]\nlevels = 5\npairs = 1\n",
     "'continuum.levels' = 5; expected an even number"),
    ("[continuum]\nbetween = [\"K\", \"L\"]\nviews = \"same\"\n",
     "setting 'continuum.views' = 'same'; expected one of shared, own"),
    ("[continuum]\nbetween = [\"K\", \"L\"]\npairs = 2\n",
     "category 'K' has 1 test exemplars; expected at least one per continuum"),
])
def test_bad_recipes_give_one_line_and_status_2(tmp_path, extra, message):
    recipe = write_tiny(tmp_path, extra)
    result = run_embryo("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not (tmp_path / "out" / "manifest.json").exists()


def test_an_impossible_distribution_target_is_refused(tmp_path):
    recipe = write_tiny(tmp_path, body=Path(write_tiny(tmp_path)).read_text().replace(
        'name = "L"\n', 'name = "L"\nfeature = "size"\ntolerance = 0.05\n'
                        'target = { kind = "normal", mean = 100.0, sd = 0.01 }\n'))
    result = run_embryo("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")
    # The input was fine; the result falls short: exit 1, saying what was reached.
    assert result.returncode == 1, result.stderr
    line, = result.stderr.strip().splitlines()
    assert "no 4 members reach the normal target for 'size': KS distance 1.000" in line
    assert "the pool spanning" in line and "the target 99.98 to 100" in line
    assert not (tmp_path / "out").exists()


def test_exemplars_that_cannot_be_made_distinct_are_refused(tmp_path):
    recipe = write_tiny(tmp_path, body=Path(write_tiny(tmp_path)).read_text().replace(
        'name = "L"\n', 'name = "L"\ndistinct = 9.0\n'))
    result = run_embryo("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")
    assert result.returncode == 1, result.stderr
    line, = result.stderr.strip().splitlines()
    assert "category 'L': only 1 of " in line and "are at least 9.0 apart" in line
    assert not (tmp_path / "out").exists()


def test_a_folder_holding_another_set_is_refused(reference, tmp_path):
    recipe, files = reference
    out = tmp_path / "set"
    unpack(files, out)
    result = run_embryo("build", str(recipe), "--out", str(out), "--seed", "8")
    assert result.returncode == 2
    assert "holds a different stimulus set" in result.stderr
    assert snapshot(out) == files
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    result = run_embryo("build", str(recipe), "--out", str(other))
    assert result.returncode == 2 and "not empty" in result.stderr


def test_recipe_errors_name_the_setting(tmp_path):
    recipe = write_tiny(tmp_path, "[rendering.vary]\nfill = [0.9, 0.5]\n")
    with pytest.raises(RecipeError, match=r"rendering.vary.fill"):
        read_recipe(recipe)


def test_a_missing_recipe_file(tmp_path):
    result = run_embryo("build", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and "not found" in result.stderr


def test_the_demo_recipe_is_valid():
    source = read_recipe(Path(__file__).parents[2] / "stimuli" / "recipes" / "demo.toml")
    assert [c.exemplars for c in source.recipe.categories] == [30, 30]
    assert all(c.train < c.exemplars for c in source.recipe.categories)


def test_every_committed_set_recipe_and_its_lineage_read():
    from toolkit.params import read_toml

    folder = Path(__file__).parents[2] / "stimuli" / "recipes"
    sets = [p for p in sorted(folder.glob("*.toml")) if "lineage" in read_toml(p, "recipe")]
    assert len(sets) >= 5
    for path in sets:
        assert read_recipe(path).record["lineage"], path


def test_a_malformed_manifest_is_one_clear_line(reference, tmp_path):
    _, files = reference
    out = tmp_path / "set"
    unpack(files, out)
    manifest = json.loads(files["manifest.json"])
    manifest["seed"] = "x"
    (out / "manifest.json").write_text(json.dumps(manifest))
    result = run_embryo("verify", str(out))
    assert result.returncode == 2 and "malformed record" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


_REFUSED = {
    "glob matching nothing": ('[[categories]]\nname = "Q"\nsource = "meshes"\n'
                              'paths = ["none/*.obj"]\nexemplars = 1\ntrain = 1\n',
                              "no mesh file matches"),
    "open mesh as a category": ('[[categories]]\nname = "Q"\nsource = "meshes"\n'
                                'paths = ["open.obj"]\nexemplars = 1\ntrain = 1\n',
                                "open.obj: not closed"),
    "self-intersecting mesh as a category": ('[[categories]]\nname = "Q"\nsource = "meshes"\n'
                                             'paths = ["crossing.obj"]\nexemplars = 1\n'
                                             'train = 1\n', "self-intersecting face pairs"),
    "more exemplars than the lineage has": None,
    "morph of an unknown specimen": ('[[categories]]\nname = "Q"\nsource = "morph"\n'
                                     'between = ["G2-0", "G9-9"]\nexemplars = 2\ntrain = 1\n',
                                     "specimen 'G9-9' is not in the lineage"),
}


@pytest.mark.parametrize("case", list(_REFUSED))
def test_a_refused_build_leaves_nothing_and_the_corrected_recipe_builds(tmp_path, cli, case):
    from toolkit.io import write_mesh
    from toolkit.mesh import Mesh, icosahedron

    ico = icosahedron()
    write_mesh(Mesh(ico.vertices, ico.faces[1:]), tmp_path / "open.obj", refuse_unsound=False)
    write_mesh(crossing_pair(), tmp_path / "crossing.obj", refuse_unsound=False)
    if _REFUSED[case] is None:
        recipe = write_tiny(tmp_path, body=Path(write_tiny(tmp_path)).read_text().replace(
            "exemplars = 4\ntrain = 3\n[rendering]", "exemplars = 40\ntrain = 3\n[rendering]"))
        message = "expected at least exemplars = 40"
    else:
        extra, message = _REFUSED[case]
        recipe = write_tiny(tmp_path, extra)
    before = snapshot(tmp_path)
    status, _, err = cli("build", str(recipe), "--out", str(tmp_path / "out" / "set"),
                         "--workers", "1")
    assert status == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()
    (tmp_path / "out").mkdir()  # an existing empty folder stays as it was too
    assert cli("build", str(recipe), "--out", str(tmp_path / "out"), "--workers", "1")[0] == 2
    assert list((tmp_path / "out").iterdir()) == []
    corrected = write_tiny(tmp_path)
    status, out, err = cli("build", str(corrected), "--out", str(tmp_path / "out"),
                           "--workers", "1")
    assert status == 0, err
    # The set's own page shows the fragment ideal observer, and the manifest hashes it.
    observer, = [line for line in out.splitlines() if line.startswith("ideal observer: ")]
    assert " of the test images (exact p(F|C): " in observer
    stimset = load_set(tmp_path / "out")
    assert "report/ideal-observer.csv" in stimset.files
    page = (tmp_path / "out" / "report" / "index.html").read_text()
    assert "The fragment ideal observer, with 8 fragments" in page


def test_a_second_build_into_a_locked_folder_gets_one_clear_line(reference, tmp_path, cli):
    recipe, _ = reference
    out = tmp_path / "set"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], "
         "os.O_RDONLY); fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); "
         "time.sleep(60)", str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"  # what a running build holds
        status, _, err = cli("build", str(recipe), "--out", str(out), "--workers", "1")
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    assert status == 2 and err.count("\n") == 1
    assert "locked by another process running a build" in err
    assert list(out.iterdir()) == []


_KILLER = """\
import os, shutil, signal, sys
from pathlib import Path

import toolkit.stimset.build as b
from toolkit.stimset.executors import Local
from toolkit.stimset.recipe import read_recipe

point, recipe, out = sys.argv[1:4]


def die(*args, **kwargs):
    os.killpg(0, signal.SIGKILL)


if point in ("lineage mesh", "family tree"):
    pattern = ".G1-0.obj." if point == "lineage mesh" else ".family-tree.png."
    real_replace = os.replace

    def replace(src, dst, *args, **kwargs):
        if pattern in Path(src).name:
            die()  # the file still has its temporary name
        return real_replace(src, dst, *args, **kwargs)

    os.replace = replace
elif point.startswith("cleanup"):
    real_rmtree = shutil.rmtree

    def rmtree(path, *args, **kwargs):
        if Path(path).name == ".build":
            if point == "cleanup halfway":
                real_rmtree(Path(path) / "done")
            die()
        return real_rmtree(path, *args, **kwargs)

    shutil.rmtree = rmtree
else:
    setattr(b, point, die)  # a stage boundary: killed as the stage begins
with Local(1) as executor:
    b.build(read_recipe(recipe), out, executor)
sys.exit(3)
"""


@pytest.mark.slow
@pytest.mark.parametrize("point", ["lineage mesh", "family tree", "_plan", "_sheets",
                                   "write_manifest", "cleanup", "cleanup halfway"])
def test_build_killed_at_every_stage_boundary_ends_byte_identical(reference, tmp_path, point):
    recipe, files = reference
    killer = tmp_path / "killer.py"
    killer.write_text(_KILLER)
    out = tmp_path / "set"
    process = subprocess.run([sys.executable, str(killer), point, str(recipe), str(out)],
                             start_new_session=True, capture_output=True, text=True,
                             timeout=300)
    assert process.returncode == -signal.SIGKILL, process.stderr
    left = snapshot(out)
    if point in ("lineage mesh", "family tree"):
        assert any(name.endswith(".part") for name in left)  # the fault happened as meant
    if point.startswith("cleanup"):
        assert "manifest.json" in left and any(n.startswith(".build/") for n in left)
    with Local(1) as executor:
        build(read_recipe(recipe), out, executor)
    assert snapshot(out) == files
