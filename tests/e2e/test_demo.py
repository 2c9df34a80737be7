"""The main job end to end on a small recipe: build, participants in PsychoPy, fragments,
analysis, and the report opened in headless Chromium; then the analysis's bad inputs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import run_embryo
from toolkit.experiment.datafile import find

ROOT = Path(__file__).resolve().parents[2]

LINEAGE = """\
seed = 5
division_until = 1
[ancestor]
kind = "icosahedron"
[[generations]]
children = 2
cycles = 12
differentiate = 4
mutation = 6.0
[[generations]]
children = 8
cycles = 2
"""

RECIPE = """\
name = "small"
seed = 3
lineage = "lineage.toml"
[[categories]]
name = "K"
exemplars = 8
train = 6
[[categories]]
name = "L"
exemplars = 8
train = 6
[rendering]
views_train = 2
views_test = 2
[rendering.scene]
width = 160
height = 160
[counterbalance]
blocks = 2
folds = 4
"""


def session_file(data: Path, participant: str, suffix: str = ".csv") -> Path:
    """A participant's session-1 data file (or its sidecar), found by its record."""
    sidecar = find(data, participant, 1)
    assert sidecar is not None, f"no session of {participant} in {data}"
    return sidecar.with_suffix(suffix)


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``embryo demo`` with 3 participants on the small recipe (run once for the module):
    the exemplars are dealt into 4 folds, so P03 (slot 2) tests on another fold than P01."""
    base = tmp_path_factory.mktemp("demo")
    (base / "lineage.toml").write_text(LINEAGE)
    (base / "small.toml").write_text(RECIPE)
    out = base / "out"
    result = run_embryo("demo", "--out", str(out), "--recipe", str(base / "small.toml"),
                        "--participants", "3", "--parallel", "2")
    assert result.returncode == 0, result.stderr
    assert f"report: {(out / 'report' / 'index.html').resolve()}" in result.stdout
    return out


@pytest.mark.slow
def test_the_demo_writes_every_part(demo):
    for part in ("stimuli/manifest.json", "fragments/selection.json", "fragments/fragments.png",
                 "report/index.html",
                 "report/subjects.csv", "report/test-trials.csv", "report/models.csv",
                 "report/population.csv"):
        assert (demo / part).is_file(), part
    for p in ("P01", "P02", "P03"):  # named as PsychoPy names them, found by their records
        assert session_file(demo / "data", p).name.startswith(f"{p}_category-learning_20")
    subjects = pd.read_csv(demo / "report" / "subjects.csv")
    assert subjects["participant"].tolist() == ["P01", "P02", "P03", "pooled"]
    # every training image once: 6 exemplars x 2 views x 2 categories = 24 exposures
    assert (subjects["n_train"] == [24, 24, 24, 72]).all()
    assert (subjects["n_test"] == [8, 8, 8, 24]).all()
    # simulated observers are labelled so, with their own beta beside the fitted one
    assert (subjects["observer"][:3] == "simulated bayes").all()
    configs = [(demo / "data" / "configs" / f"{p}.toml").read_text() for p in ("P01", "P02")]
    assert [f"beta = {b}" in c for b, c in zip(subjects["true_beta"][:2], configs,
                                                 strict=True)] == [True, True]
    for slot, p in enumerate(("P01", "P02", "P03")):
        sidecar = json.loads(session_file(demo / "data", p, ".json").read_text())
        assert sidecar["completed"] is True
        assert sidecar["slot"] == slot  # participants take slots in order, not by speed
    assert subjects["beta_pooled"][:3].notna().all()  # partially pooled beside their own
    models = pd.read_csv(demo / "report" / "models.csv")
    assert models["participant"].tolist() == ["P01", "P02", "P03"]
    assert models["best"].isin(["fragments", "prototype", "exemplar", "template"]).all()
    page = (demo / "report" / "index.html").read_text()
    for name in ("contact-sheet-category-K.png", "family-tree.png", "morph-strip.png",
                 "PCA-strip.png", "model-against-behaviour.png", "agreement-per-subject.png",
                 "learning-curves.png", "item-effects.png", "informative-fragments.png",
                 "recovery-of-the-simulated-observers.png", "confusion-matrices.png",
                 "response-time-against-uncertainty.png", "model-comparison.png",
                 "partial-pooling.png"):
        assert f'src="{name}"' in page, name


@pytest.mark.slow
def test_the_report_opens_in_chromium_with_every_figure(demo):
    if shutil.which("chromium") is None:
        pytest.fail("chromium is not installed (scripts/setup.sh installs it)")
    check = [sys.executable, str(ROOT / "scripts" / "check_report.py"),
             str(demo / "report" / "index.html")]
    done = subprocess.run(check, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "all 15 figures shown" in done.stdout
    broken = demo / "broken-report"
    shutil.copytree(demo / "report", broken)
    (broken / "PCA-strip.png").unlink()
    done = subprocess.run([*check[:2], str(broken / "index.html")], capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 1 and "figure did not load: PCA-strip.png" in done.stderr


@pytest.mark.slow
def test_participants_on_other_folds_learn_from_their_own_exposures(demo):
    """P01 and P03 train and test on different exemplars (rotated folds); each one's p(F|C)
    in the report is counted over exactly the images that participant was shown."""
    sets = {}
    for p in ("P01", "P03"):
        trials = pd.read_csv(session_file(demo / "data", p))
        exemplar = trials["stimulus"].str.rsplit("-", n=1).str[0]
        sets[p] = (set(exemplar[trials["phase"] == "training"]),
                   set(exemplar[trials["phase"] == "test"]))
        assert not sets[p][0] & sets[p][1]  # never tested on an exemplar it trained on
        sidecar = json.loads(session_file(demo / "data", p, ".json").read_text())
        roles = sidecar["assignment"]["roles"]
        assert {e for e, r in roles.items() if r == "test"} == sets[p][1]
    assert sets["P01"][1] != sets["P03"][1] and sets["P01"][1] & sets["P03"][0]
    likelihoods = pd.read_csv(demo / "report" / "likelihoods.csv")
    mine = {p: likelihoods[likelihoods["participant"] == p].drop(columns="participant")
            .reset_index(drop=True) for p in ("P01", "P03")}
    assert not mine["P01"].equals(mine["P03"])
    items = pd.read_csv(demo / "report" / "items.csv")
    # 8 exemplars a category over 4 folds: P01 and P02 test on one fold, P03 on the next
    assert len(items) == 8 and sorted(items["participants"]) == [1] * 4 + [2] * 4
    assert "Item effects: 8 test exemplars" in (demo / "report" / "index.html").read_text()


@pytest.mark.slow
def test_a_rerun_reuses_everything(demo):
    before = {p: p.stat().st_mtime_ns for p in (demo / "stimuli").rglob("*.png")}
    data = session_file(demo / "data", "P01").read_bytes()
    result = run_embryo("demo", "--out", str(demo), "--recipe",
                        str(demo.parent / "small.toml"), "--participants", "3")
    assert result.returncode == 0, result.stderr
    assert "P01: complete (kept)" in result.stderr
    assert {p: p.stat().st_mtime_ns for p in (demo / "stimuli").rglob("*.png")} == before
    assert session_file(demo / "data", "P01").read_bytes() == data


@pytest.mark.slow
def test_analysis_refuses_bad_data(demo, tmp_path):
    args = ["--stimuli", str(demo / "stimuli"), "--fragments", str(demo / "fragments")]
    data = tmp_path / "data"
    shutil.copytree(demo / "data", data, ignore=shutil.ignore_patterns("configs"))

    def analyze() -> subprocess.CompletedProcess[str]:
        return run_embryo("analyze", "--data", str(data), *args, "--out", str(tmp_path / "r"))

    assert analyze().returncode == 0
    csv = session_file(data, "P01")
    original = csv.read_text()
    before = pd.read_csv(tmp_path / "r" / "subjects.csv")
    # a last line cut short by a kill is not a trial
    csv.write_text(original + "P01,1,1,2,test,9,K-0")
    assert analyze().returncode == 0
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "r" / "subjects.csv"), before)
    rows = original.splitlines()
    sha = rows[1].split(",")[rows[0].split(",").index("image_sha256")]
    csv.write_text(original.replace(sha, "0" * 64, 1))
    result = analyze()
    assert result.returncode == 2 and "was logged with sha256 000000000000" in result.stderr
    csv.write_text(original.replace("image_sha256", "image_hash", 1))
    result = analyze()
    assert result.returncode == 2 and "columns ['image_sha256'] are missing" in result.stderr
    csv.write_text(original)
    sidecar = session_file(data, "P02", ".json")
    record = json.loads(sidecar.read_text())
    record["stimulus_set"]["sha256"] = "f" * 64
    sidecar.write_text(json.dumps(record))
    result = analyze()
    assert result.returncode == 2 and "comes from another stimulus set" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    result = run_embryo("analyze", "--data", str(empty), *args, "--out", str(tmp_path / "r2"))
    assert result.returncode == 2 and "holds no data files" in result.stderr


@pytest.mark.slow
def test_a_session_that_did_not_finish_is_left_out_and_named(demo, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(demo / "data", data, ignore=shutil.ignore_patterns("configs", "logs"))
    sidecar = session_file(data, "P02", ".json")
    record = json.loads(sidecar.read_text())
    sidecar.write_text(json.dumps({**record, "completed": False}))
    args = ["--stimuli", str(demo / "stimuli"), "--fragments", str(demo / "fragments")]
    result = run_embryo("analyze", "--data", str(data), *args, "--out", str(tmp_path / "r"))
    assert result.returncode == 0, result.stderr
    lines = [x for x in result.stderr.splitlines() if "left out" in x]
    assert len(lines) == 1 and "P02 session 1 did not finish" in lines[0]
    subjects = pd.read_csv(tmp_path / "r" / "subjects.csv")
    assert subjects["participant"].tolist() == ["P01", "P03", "pooled"]
    assert "Left out: P02 session 1" in (tmp_path / "r" / "index.html").read_text()
    # asked to, the analysis takes what it has; a participant with no test trial is named
    csv = session_file(data, "P03")
    rows = csv.read_text().splitlines()
    csv.write_text("\n".join(r for r in rows if ",test," not in r) + "\n")
    sidecar = session_file(data, "P03", ".json")
    sidecar.write_text(json.dumps({**json.loads(sidecar.read_text()), "completed": False}))
    result = run_embryo("analyze", "--data", str(data), *args, "--out", str(tmp_path / "r2"),
                        "--incomplete")
    assert result.returncode == 0, result.stderr
    assert "P03 has no test trial; left out" in result.stderr
    subjects = pd.read_csv(tmp_path / "r2" / "subjects.csv")
    assert subjects["participant"].tolist() == ["P01", "P02", "pooled"]


@pytest.mark.slow
def test_the_sessions_export_as_a_bids_dataset_that_validates(demo, tmp_path):
    import hashlib

    from bids import BIDSLayout, BIDSValidator

    out = tmp_path / "bids"
    result = run_embryo("export", "bids", str(demo / "data"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    files = sorted(p for p in out.rglob("*") if p.is_file())
    validator = BIDSValidator()
    assert all(validator.is_bids(f"/{p.relative_to(out).as_posix()}") for p in files)
    layout = BIDSLayout(out, validate=True)
    assert layout.get_subjects() == ["P01", "P02", "P03"]
    assert layout.get_tasks() == ["categorylearning"]
    events = layout.get(suffix="events", extension=".tsv")
    assert len(events) == 3
    participants = pd.read_csv(out / "participants.tsv", sep="\t")
    assert participants["participant_id"].tolist() == ["sub-P01", "sub-P02", "sub-P03"]
    assert (participants["observer"] == "simulated bayes").all()
    for p in ("P01", "P02", "P03"):
        (file,) = layout.get(subject=p, suffix="events", extension=".tsv")
        got = pd.read_csv(file.path, sep="\t", na_values="n/a", keep_default_na=False)
        rows = pd.read_csv(session_file(demo / "data", p))
        assert len(got) == len(rows) and got["onset"].iloc[0] == 0.0
        assert np.allclose(got["onset"], rows["onset"] - rows["onset"].min(), atol=2e-6)
        assert got["trial_type"].tolist() == rows["phase"].tolist()
        assert np.allclose(got["response_time"], rows["rt"], equal_nan=True)
        assert got["correct"].tolist() == rows["correct"].tolist()
        for image, sha in zip(got["stim_file"], got["image_sha256"], strict=True):
            assert hashlib.sha256((out / image).read_bytes()).hexdigest() == sha
        meta = file.get_metadata()
        assert meta["TaskName"] == "categorylearning" and meta["onset"]["Units"] == "s"
        assert meta["SessionCompleted"] is True
    assert json.loads((out / "stimuli" / "manifest.json").read_text())["format"]
    # refused, in one line, before anything is written
    again = run_embryo("export", "bids", str(demo / "data"), "--out", str(out))
    assert again.returncode == 2 and "is not empty" in again.stderr
    missing = run_embryo("export", "bids", str(tmp_path / "none"), "--out", str(tmp_path / "b"))
    assert missing.returncode == 2 and "data folder not found" in missing.stderr
    assert not (tmp_path / "b").exists()
