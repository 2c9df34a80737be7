"""Whole sessions in real PsychoPy windows under Xvfb, with real key events.

Each session runs as its own process, as in the lab (``embryo run`` or the study's run.py);
this test process presses keys with ``xdotool`` (XTEST, like a physical keyboard) when the
session's log says a screen or an image is up, or lets a simulated observer press them.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import signal
import subprocess
import sys
import time
from importlib import metadata

import numpy as np
import pandas as pd
import pytest
from experiment_helpers import (
    BACKGROUND,
    REPO,
    SIZE,
    add_fragments,
    embryo_run,
    environment,
    fields,
    finish,
    follow,
    rows,
    run,
    sidecar,
    start,
    stimulus_set,
    wait_for,
    write_config,
    xdotool_key,
)
from PIL import Image

from toolkit.experiment.config import Config, Simulate
from toolkit.experiment.responders import BayesianObserver, RandomObserver, observer_features
from toolkit.rendering.textures import srgb_to_linear
from toolkit.stimset import counterbalance as cb
from toolkit.stimset.manifest import load_set

pytestmark = pytest.mark.skipif(shutil.which("xdotool") is None, reason="needs xdotool")

SCHEDULE = ["block", "phase", "trial", "stimulus", "category", "image", "image_sha256"]
CHOICES = ["key", "response", "correct"]


def expected_order(stimset, participant):
    chosen = cb.assigned(stimset, participant)
    return [s for block in chosen.training for s in block] + list(chosen.test)


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def stimset(tmp_path_factory, tmp_path):
    return load_set(stimulus_set(tmp_path_factory, tmp_path / "set"))


def test_a_session_by_real_key_presses(stimset, tmp_path):
    config = write_config(tmp_path / "config.toml", stimulus={"size": 2.0 * SIZE})
    data, shots = tmp_path / "data", tmp_path / "shots"
    process = start(embryo_run("--participant", "P01", "--stimuli", str(stimset.root),
                               "--config", str(config), "--data", str(data),
                               "--screenshots", str(shots)), tmp_path / "proc")
    csv_path = data / "P01_session1.csv"
    pressed, screens, keys = [], [], None
    for line in follow(data / "P01_session1.log", process):
        event = line.split()[1]
        if event == "screen":
            screens.append(fields(line)["name"])
            xdotool_key("space")
        elif event == "onset":
            keys = keys or sidecar(csv_path)["assignment"]["keys"]
            stimulus = fields(line)["stimulus"]
            category = stimset.stimulus(stimulus).category
            other = next(c for c in stimset.categories if c != category)
            n = len(pressed) + 1
            key = None if n == 5 else keys[other] if n == 3 else keys[category]
            if n == 2:
                xdotool_key("x")  # a stray key: no response, but in the key file
            if key is not None:
                xdotool_key(key)
            pressed.append((stimulus, key))
    status, out, err = finish(process, tmp_path / "proc")
    assert status == 0, err
    assert "12 trials; session complete" in out
    assert screens == ["instructions", "block_break", "test", "end"]

    got = rows(csv_path)
    assert [r["stimulus"] for r in got] == [s for s, _ in pressed]
    assert [r["stimulus"] for r in got] == expected_order(stimset, "P01")
    assert [(r["block"], r["phase"]) for r in got] == (
        [("1", "training")] * 4 + [("2", "training")] * 4 + [("3", "test")] * 4)
    assert [r["trial"] for r in got] == ["1", "2", "3", "4"] * 3
    category_of = {k: c for c, k in keys.items()}
    for r, (_, key) in zip(got, pressed, strict=True):
        s = stimset.stimulus(r["stimulus"])
        assert (r["participant"], r["session"], r["part"]) == ("P01", "1", "1")
        assert (r["category"], r["image"]) == (s.category, s.image)
        assert r["image_sha256"] == stimset.files[s.image]
        assert r["key"] == (key or "")
        assert r["response"] == (category_of[key] if key else "")
        assert r["correct"] == str(int(key is not None and category_of[key] == s.category))
        if key is None:
            assert r["rt"] == ""
            assert int(r["frames"]) == 60  # the whole 1 s response window at 60 Hz
            assert float(r["duration"]) >= 1.0 - 1e-6
        else:
            assert 0.0 < float(r["rt"]) < 1.0
            assert 1 <= int(r["frames"]) < 60
    assert [r["correct"] for r in got][2] == "0" and [r["key"] for r in got][4] == ""
    onsets = [float(r["onset"]) for r in got]
    assert onsets == sorted(onsets) and onsets[0] > 1.6e9

    frame = pd.read_csv(csv_path)
    assert frame["correct"].dtype.kind == "i" and len(frame) == 12
    assert frame["rt"].isna().sum() == 1
    assert frame["session_trial"].tolist() == list(range(1, 13))
    record = sidecar(csv_path)
    # PsychoPy's per-row session facts
    assert set(frame["date"]) == {record["date"]} and set(frame["expName"]) == {
        "category-learning"}
    assert set(frame["psychopyVersion"]) == {metadata.version("psychopy")}
    assert set(frame["frameRate"]) == {60.0}

    # every key press, with what was on screen: the responses, the advances, the stray "x"
    presses = pd.read_csv(data / record["keys_file"])
    assert record["keys_file"] == "P01_session1_keys.csv"
    responses = presses[presses["during"].isin(["image", "blank"]) & (presses["used"] == 1)]
    answered = frame[frame["key"].notna()]
    assert responses["key"].tolist() == answered["key"].tolist()
    assert responses["session_trial"].tolist() == answered["session_trial"].tolist()
    assert np.allclose(responses["since_onset"], answered["rt"], atol=2e-6)
    assert np.allclose(responses["t"], answered["onset"] + answered["rt"], atol=1e-5)
    stray = presses[presses["used"] == 0]
    assert stray[["key", "during", "session_trial"]].values.tolist() == [["x", "image", 2]]
    assert 0 < stray["since_onset"].iloc[0] < answered["rt"].iloc[1]
    advances = presses[presses["during"].str.startswith("screen:") & (presses["used"] == 1)]
    assert advances["during"].tolist()[:3] == ["screen:instructions", "screen:block_break",
                                               "screen:test"]

    assert record["completed"] is True and record["trials_on_disk"] == 12
    assert record["assignment"] == cb.assigned(stimset, "P01").to_dict()
    assert record["stimulus_set"]["sha256"] == stimset.sha256
    assert Config.from_dict(record["config"]).stimulus.size == 2.0 * SIZE
    assert isinstance(record["seeds"]["session"], int)
    (part,) = record["parts"]
    assert part["ended_by"] == "completed" and part["responder"]["kind"] == "keyboard"
    assert part["screen"]["keyboard_backend"] == "ptb"
    assert part["screen"]["window_size"] == [800, 600]
    assert "llvmpipe" in part["screen"]["gl_renderer"]
    assert part["software"]["psychopy"] == metadata.version("psychopy")
    assert part["software"]["pyglet"] == metadata.version("pyglet")
    timing = part["timing"]
    assert timing["pacing"] == "clock"  # Xvfb's GL context cannot sync to a blank
    assert timing["refresh_hz"] == 60.0 and timing["frames_per_part"]["stimulus"] == 60
    assert timing["stimulus_frames"] == sum(int(r["frames"]) for r in got)
    assert timing["stimulus_dropped_frames"] == sum(int(r["dropped_frames"]) for r in got)
    assert timing["work_ms"]["median"] is not None

    # the back buffer of each onset: the image, twice its pixels, exactly, at the centre
    assert sorted(p.name for p in shots.glob("onset-*"))[:2] == ["onset-b01-t001.png",
                                                                 "onset-b01-t002.png"]
    # and the first of each screen and each kind of feedback
    assert sorted(p.name for p in shots.glob("[fs]*")) == [
        "feedback-correct.png", "feedback-incorrect.png", "feedback-timeout.png",
        "screen-block_break.png", "screen-end.png", "screen-instructions.png",
        "screen-test.png"]
    with Image.open(shots / "feedback-incorrect.png") as img:
        wrong = np.asarray(img.convert("RGB")).astype(int)
    assert (wrong == Config().feedback.incorrect_color).all(axis=2).sum() > 100
    for r in got[:3]:
        shot_name = f"onset-b{int(r['block']):02d}-t{int(r['trial']):03d}.png"
        with Image.open(shots / shot_name) as img:
            shot = np.asarray(img.convert("RGB")).astype(int)
        with Image.open(stimset.path(r["image"])) as img:
            png = np.asarray(img.convert("RGB")).astype(int)
        assert shot.shape == (600, 800, 3)
        # the key reminder under the image, in the text colour, while a response is taken
        ys, xs = np.nonzero(np.all(shot[430:] == 255, axis=2))
        assert 530 < 430 + ys.mean() < 590 and abs(xs.mean() - 400) < 40
        ys, xs = np.nonzero(np.any(shot[:430] != 128, axis=2))
        assert (ys.min(), ys.max() + 1, xs.min(), xs.max() + 1) == (172, 428, 272, 528)
        crop = shot[172:428, 272:528]
        assert np.abs(crop - np.kron(png, np.ones((2, 2, 1), int))).max() <= 1
        assert (crop[0, 0] == BACKGROUND).all()


def test_a_simulated_bayesian_session_follows_the_observer(stimset, tmp_path, cli):
    add_fragments(stimset.root)
    settings = {"beta": 20.0, "lapse": 0.0, "rt_s": 0.05, "rt_sd": 0.2}
    config = write_config(tmp_path / "config.toml", simulate=settings,
                          training={"criterion": 0.75, "max_blocks": 6},
                          fragments={"enabled": True})
    data = tmp_path / "data"
    status, _, err = run(embryo_run("--participant", "P01", "--stimuli", str(stimset.root),
                                    "--config", str(config), "--data", str(data),
                                    "--simulate", "bayes", "--seed", "11"), tmp_path / "proc")
    assert status == 0, err
    csv_path = data / "P01_session1.csv"
    got, record = rows(csv_path), sidecar(csv_path)
    assert record["completed"] and record["parts"][0]["responder"]["kind"] == "bayes"
    assert record["parts"][0]["responder"]["sender"] == "xdotool"
    assert all(r["key"] for r in got)  # every answer came in time

    # the same observer, replayed over the same trials, makes the same choices
    observer = BayesianObserver(stimset.categories, observer_features(stimset), 11,
                                Simulate(**settings))
    for r in got:
        trial = {"block": int(r["block"]), "trial": int(r["trial"]), "phase": r["phase"],
                 "stimulus": r["stimulus"], "category": r["category"]}
        assert observer.decide(trial)[0] == r["response"], r
        observer.learn(trial)

    # the learning criterion ended training at the first block that reached it
    training = [r for r in got if r["phase"] == "training"]
    blocks = sorted({int(r["block"]) for r in training})
    accuracy = {b: np.mean([r["correct"] == "1" for r in training if int(r["block"]) == b])
                for b in blocks}
    assert accuracy[blocks[-1]] >= 0.75 and all(accuracy[b] < 0.75 for b in blocks[:-1])
    assert len(blocks) < 6 and record["training"]["reached_at_block"] == blocks[-1]
    test = [r for r in got if r["phase"] == "test"]
    assert {int(r["block"]) for r in test} == {blocks[-1] + 1} and len(test) == 4
    assert np.mean([r["correct"] == "1" for r in test]) >= 0.75
    fragments = {r["stimulus"]: r for r in got if r["phase"] == "fragment"}
    assert set(fragments) == {"fragment:K/f1", "fragment:L/f1", "fragment:corner"}
    assert {int(r["block"]) for r in fragments.values()} == {blocks[-1] + 2}
    assert fragments["fragment:corner"]["category"] == ""
    assert fragments["fragment:corner"]["correct"] == ""
    assert fragments["fragment:K/f1"]["image"] == "K/f1.png"
    assert set(record["fragments"]["files"]) == {"K/f1.png", "L/f1.png", "corner.png"}

    # the id is taken now: a second session 1 for P01 is refused before anything is written
    before = csv_path.read_bytes()
    status, _, err = cli("run", "--participant", "P01", "--stimuli", str(stimset.root),
                         "--config", str(config), "--data", str(tmp_path / "other"),
                         "--simulate", "bayes")
    assert status == 2 and "participant 'P01' already has slot 0" in one_line(err)
    assert not (tmp_path / "other" / "P01_session1.csv").exists()
    assert csv_path.read_bytes() == before


def test_killed_mid_session_loses_nothing_and_resume_finishes_it(tmp_path_factory,
                                                                   stimset, tmp_path, cli):
    config = write_config(tmp_path / "config.toml", training={"repetitions": 2})
    data = tmp_path / "data"
    args = ["--participant", "P01", "--config", str(config), "--data", str(data),
            "--simulate", "bayes"]
    csv_path, log_path = data / "P01_session1.csv", data / "P01_session1.log"
    process = start(embryo_run(*args, "--stimuli", str(stimset.root), "--seed", "5"),
                    tmp_path / "killed")
    wait_for(lambda: csv_path.exists() and len(rows(csv_path)) >= 4, 60, "4 rows", process)
    status, _, err = cli("run", *args, "--stimuli", str(stimset.root), "--resume")
    assert status == 2 and "still running" in one_line(err)  # no second writer
    wait_for(lambda: len(rows(csv_path)) >= 6, 60, "6 rows", process)
    process.send_signal(signal.SIGKILL)
    assert process.wait(timeout=10) == -signal.SIGKILL

    kept = rows(csv_path)
    saved = [(f["block"], f["trial"]) for line in log_path.read_text().splitlines()
             if line.split()[1] == "saved" for f in [fields(line)]]
    on_disk = [(r["block"], r["trial"]) for r in kept]
    assert on_disk[: len(saved)] == saved and len(on_disk) - len(saved) <= 1
    assert all(None not in r.values() and r["image_sha256"] for r in kept)
    record = sidecar(csv_path)
    assert record["completed"] is False and record["parts"][0]["ended_by"] is None

    status, _, err = run(embryo_run(*args, "--stimuli", str(stimset.root), "--resume"),
                         tmp_path / "resumed")
    assert status == 0, err
    joined = rows(csv_path)
    assert len(joined) == 20 and joined[: len(kept)] == kept
    assert [r["part"] for r in joined] == ["1"] * len(kept) + ["2"] * (20 - len(kept))
    record = sidecar(csv_path)
    assert record["completed"] is True and len(record["parts"]) == 2
    assert record["parts"][1]["first_trial"] == len(kept) + 1
    assert record["parts"][1]["ended_by"] == "completed"

    # an uninterrupted run of the same slot and seed (a fresh copy of the same set)
    twin = stimulus_set(tmp_path_factory, tmp_path / "twin")
    status, _, err = run(embryo_run(*args[:4], "--data", str(tmp_path / "twin-data"),
                                    "--simulate", "bayes", "--stimuli", str(twin),
                                    "--seed", "5"), tmp_path / "whole")
    assert status == 0, err
    whole = rows(tmp_path / "twin-data" / "P01_session1.csv")
    columns = SCHEDULE + CHOICES
    assert [[r[c] for c in columns] for r in joined] == [[r[c] for c in columns]
                                                          for r in whole]


def test_escape_ends_the_session_and_resume_redoes_the_block(stimset, tmp_path, cli):
    config = write_config(tmp_path / "config.toml", session={"resume_at": "block"})
    data = tmp_path / "data"
    common = ["--participant", "P01", "--stimuli", str(stimset.root), "--config",
              str(config), "--data", str(data)]
    process = start(embryo_run(*common), tmp_path / "first")
    csv_path = data / "P01_session1.csv"
    onsets, keys = 0, None
    for line in follow(data / "P01_session1.log", process):
        event = line.split()[1]
        if event == "screen":
            xdotool_key("space")
        elif event == "onset":
            onsets += 1
            keys = keys or sidecar(csv_path)["assignment"]["keys"]
            category = stimset.stimulus(fields(line)["stimulus"]).category
            xdotool_key("Escape" if onsets == 3 else keys[category])
    status, _, err = finish(process, tmp_path / "first")
    assert status == 1
    assert "2 trials saved; the session ended early (escape); continue it with --resume" in err
    before = rows(csv_path)
    assert len(before) == 2 and all(r["correct"] == "1" for r in before)
    record = sidecar(csv_path)
    assert record["completed"] is False and record["parts"][0]["ended_by"] == "escape"
    assert record["trials_on_disk"] == 2

    status, _, err = cli("run", *common)
    assert status == 2 and "already exist" in one_line(err)
    status, _, err = run(embryo_run(*common, "--resume", "--simulate", "random"),
                         tmp_path / "second")
    assert status == 0, err
    # block 1 starts again; the two trials already seen stay in the file (they were exposures)
    joined = rows(csv_path)
    assert [r["part"] for r in joined] == ["1"] * 2 + ["2"] * 12
    assert [r["stimulus"] for r in joined[2:]] == expected_order(stimset, "P01")
    assert [(r["block"], r["trial"]) for r in joined[:4]] == [("1", "1"), ("1", "2")] * 2
    assert joined[:2] == before
    record = sidecar(csv_path)
    assert [p["responder"]["kind"] for p in record["parts"]] == ["keyboard", "random"]
    assert record["completed"] is True and record["parts"][1]["first_trial"] == 1
    observer = RandomObserver(stimset.categories, record["seeds"]["session"],
                              Config.from_dict(record["config"]).simulate)
    for r in joined[2:]:
        trial = {"block": int(r["block"]), "trial": int(r["trial"])}
        assert observer.decide(trial)[0] == r["response"]

    status, _, err = cli("run", *common, "--resume")
    assert status == 2 and "already complete" in one_line(err)


def test_bad_input_is_one_line_and_writes_nothing(stimset, tmp_path, cli):
    config = write_config(tmp_path / "config.toml")
    data = tmp_path / "data"

    def attempt(*extra, stimuli=stimset.root, participant="P01"):
        return cli("run", "--participant", participant, "--stimuli", str(stimuli),
                   "--data", str(data), *extra)

    registry = stimset.root / "assignments" / "registry.json"
    cases = [
        (attempt("--config", str(config), stimuli=tmp_path / "none"),
         "stimulus set folder not found"),
        (attempt("--config", str(tmp_path / "none.toml")), "config file not found"),
        (attempt("--config", str(write_config(tmp_path / "bad.toml",
                                              stimulus={"duraton_s": 1.0}))),
         "unknown setting 'stimulus.duraton_s'"),
        (attempt("--config", str(write_config(tmp_path / "frag.toml",
                                              fragments={"enabled": True}))),
         "fragment folder not found"),
        (attempt("--config", str(write_config(tmp_path / "screen.toml", window={"screen": 3}))),
         "'window.screen' = 3; this computer has 1 screen(s)"),
        (attempt("--config", str(config), participant="P 1"), "participant id 'P 1'"),
        (attempt("--config", str(config), "--resume"), "nothing to resume"),
        (attempt("--config", str(config), "--session", "0"), "session 0"),
    ]
    for (status, out, err), message in cases:
        assert status == 2 and out == ""
        line = one_line(err)
        assert line.startswith("embryo run: error: ") and message in line, line
    assert not registry.exists() and not any(data.glob("*"))

    data.mkdir(exist_ok=True)
    (data / "P07_session1.csv").write_text("someone else's\n")
    status, _, err = attempt("--config", str(config), participant="P07")
    assert status == 2 and "data for participant 'P07' session 1 already exist" in one_line(err)
    assert not registry.exists()

    cb.claim(stimset, "P02")
    status, _, err = attempt("--config", str(config), participant="P02")
    assert status == 2 and "participant 'P02' already has slot 0" in one_line(err)

    image = stimset.path(stimset.stimuli[3].image)
    image.write_bytes(image.read_bytes()[:-1] + b"\x00")
    status, _, err = attempt("--config", str(config), participant="P03")
    line = one_line(err)
    assert status == 2 and f"changed: {stimset.stimuli[3].image}" in line
    assert "P03" not in json.loads(registry.read_text())["participants"]
    assert sorted(p.name for p in data.iterdir()) == ["P07_session1.csv"]


def test_without_a_display(stimset, tmp_path):
    config = write_config(tmp_path / "config.toml",
                          stimulus={"size": 5.0, "units": "deg", "interpolate": True},
                          monitor={"width_cm": 53.0, "distance_cm": 57.0})
    data, shots = tmp_path / "data", tmp_path / "shots"
    common = ["--stimuli", str(stimset.root), "--config", str(config), "--data", str(data)]
    headless = environment(DISPLAY=None, WAYLAND_DISPLAY=None)
    status, _, err = run(embryo_run("--participant", "P01", *common), tmp_path / "keyboard",
                         env=headless)
    assert status == 2 and "no display" in one_line(err)
    assert not data.exists() and not (stimset.root / "assignments" / "registry.json").exists()

    # a simulated session re-runs itself under xvfb-run; here through the study's run.py
    script = REPO / "experiments" / "category_learning" / "run.py"
    status, out, err = run([sys.executable, str(script), "--participant", "P01", *common,
                            "--simulate", "random", "--screenshots", str(shots)],
                           tmp_path / "sim", env=headless)
    assert status == 0, err
    assert "12 trials; session complete" in out
    record = sidecar(data / "P01_session1.csv")
    screen = record["parts"][0]["screen"]
    assert record["completed"] and screen["window_size"] == [800, 600]
    assert screen["screen_px"] == [1280, 1024]  # xvfb-run's screen
    # 5 degrees at 57 cm on a 53 cm wide screen of 1280 pixels
    expected = 2 * 57.0 * math.tan(math.radians(2.5)) * 1280 / 53.0
    with Image.open(shots / "onset-b01-t001.png") as img:
        shot = np.asarray(img.convert("RGB")).astype(int)
    ys, xs = np.nonzero(np.any(shot[:430] != 128, axis=2))  # above the key reminder
    assert abs(xs.max() - xs.min() + 1 - expected) <= 1.5
    assert abs(ys.max() - ys.min() + 1 - expected) <= 1.5
    # a non-integer scale, filtered as asked: said on stderr and in the record
    warning = record["parts"][0]["display"]["warning"]
    assert "at 0.939 x 0.939 screen pixels per image pixel, filtered" in warning
    assert f"warning: {warning}" in err


def test_a_run_refused_before_its_first_trial_makes_no_data_folder(stimset, tmp_path, cli):
    data = tmp_path / "data"
    clash = write_config(tmp_path / "clash.toml", keys={"quit": ["f", "escape"]})
    status, _, err = cli("run", "--participant", "P01", "--stimuli", str(stimset.root),
                         "--data", str(data), "--config", str(clash))
    line = one_line(err)
    assert status == 2 and "participant 'P01'" in line and "'None'" not in line
    assert not data.exists()
    assignments = stimset.root / "assignments"
    assignments.mkdir()
    (assignments / "design.json").write_text('{"format": "embryo-assignment/1", '
                                             '"manifest_sha256": "0000", "design": {}}\n')
    status, _, err = cli("run", "--participant", "P01", "--stimuli", str(stimset.root),
                         "--data", str(data), "--config", str(write_config(tmp_path / "c.toml")))
    assert status == 2 and "belongs to another stimulus set" in one_line(err)
    assert not data.exists()


def test_a_slot_stranded_by_a_session_killed_before_its_record_is_resumed(stimset, tmp_path,
                                                                          cli):
    cb.claim(stimset, "P01")  # what a session killed right after taking its slot leaves
    data, config = tmp_path / "data", write_config(tmp_path / "config.toml")
    status, _, err = cli("run", "--participant", "P01", "--stimuli", str(stimset.root),
                         "--data", str(data), "--config", str(config))
    assert status == 2 and "use --resume" in one_line(err)
    status, _, err = run(embryo_run("--participant", "P01", "--stimuli", str(stimset.root),
                                    "--data", str(data), "--config", str(config),
                                    "--simulate", "random", "--resume"), tmp_path / "log")
    assert status == 0, err
    assert sidecar(data / "P01_session1.json")["assignment"]["slot"] == 0


def test_a_calibrated_monitor_linearises_what_is_shown(stimset, tmp_path, cli):
    # A monitor calibrated in PsychoPy's Monitor Center (saved where Monitor Center saves it,
    # under this HOME): gamma 2.5 on every gun.
    save = ("from psychopy import monitors; m = monitors.Monitor('lab-crt', width=40.0, "
            "distance=70.0); m.setSizePix([1280, 1024]); "
            "m.setGammaGrid([[0.5, 100.0, 2.5, 0, 0, 0]] * 4); m.setLineariseMethod(1); "
            "m.save()")
    subprocess.run([sys.executable, "-W", "ignore", "-c", save], check=True,
                   capture_output=True)
    config = write_config(tmp_path / "config.toml", stimulus={"size": 2.0 * SIZE},
                          monitor={"name": "lab-crt", "linearize": True},
                          experiment={"data_file": "{participant}_{expName}_{date}"})
    data, shots = tmp_path / "data", tmp_path / "shots"
    common = ["--stimuli", str(stimset.root), "--data", str(data)]
    status, _, err = run(embryo_run("--participant", "P01", *common, "--config", str(config),
                                    "--simulate", "random", "--screenshots", str(shots)),
                         tmp_path / "sim")
    assert status == 0, err

    # files named as PsychoPy Builder names them: participant, expName, getDateStr()
    names = sorted(p.name for p in data.iterdir())
    stem = names[0].removesuffix(".csv")
    assert re.fullmatch(r"P01_category-learning_\d{4}-\d\d-\d\d_\d\dh\d\d\.\d\d\.\d{3}", stem)
    assert names == [f"{stem}{end}" for end in (".csv", ".json", ".log", "_keys.csv")]
    record = sidecar(data / names[0])
    assert stem.endswith(record["date"]) and record["data_file"] == names[0]

    display = record["parts"][0]["display"]
    assert display["monitor"]["name"] == "lab-crt" and display["monitor"]["linearized"]
    assert display["monitor"]["gamma"] == [2.5, 2.5, 2.5]
    assert display["monitor"]["calibration_date"].startswith(time.strftime("%Y-%m-%d"))
    assert display["scales"] == [[2.0, 2.0]] and not display["pixel_for_pixel"]

    # the back buffer: each sRGB value v shows as the value whose luminance on this monitor
    # is the intended one, (v decoded) ** (1 / 2.5)
    decoded = srgb_to_linear(np.arange(256) / 255.0)
    lut = np.rint(255.0 * decoded ** (1 / 2.5)).astype(int)
    assert lut[128] == 138
    with Image.open(shots / "onset-b01-t001.png") as img:
        shot = np.asarray(img.convert("RGB")).astype(int)
    first = rows(data / names[0])[0]
    with Image.open(stimset.path(first["image"])) as img:
        png = np.asarray(img.convert("RGB")).astype(int)
    assert (shot[0, 0] == lut[128]).all()  # the window's grey
    ys, xs = np.nonzero(np.any(shot[:430] != lut[128], axis=2))  # above the key reminder
    crop = shot[ys.min(): ys.max() + 1, xs.min(): xs.max() + 1]
    assert crop.shape == (2 * SIZE, 2 * SIZE, 3)
    assert np.abs(crop - np.kron(lut[png], np.ones((2, 2, 1), int))).max() <= 1
    assert (crop[0, 0] == lut[list(BACKGROUND)]).all()

    # the same participant and session again, on another date, is the same session
    status, _, err = cli("run", "--participant", "P01", *common, "--config", str(config))
    assert status == 2 and f"already exist ({data / names[1]})" in one_line(err)

    # refused before anything is written, each in one line
    bad = [({"monitor": {"name": "no-such"}}, "Monitor Center has no such monitor"),
           ({"monitor": {"linearize": True}}, "needs the display's gamma"),
           ({"stimulus": {"size": 1.5 * SIZE}},
            "at 1.500 x 1.500 screen pixels per image pixel; nearest-neighbour sampling")]
    for n, (settings, message) in enumerate(bad):
        status, _, err = run(embryo_run("--participant", f"Q{n}", *common, "--config",
                                        str(write_config(tmp_path / f"bad{n}.toml",
                                                         **settings))), tmp_path / f"b{n}")
        assert status == 2 and message in one_line(err), err
    assert sorted(p.name for p in data.iterdir()) == names
    assert list(cb.registry(stimset)) == ["P01"]



HOOKED = """
import json, sys
from toolkit.experiment import run_session
from toolkit.experiment.hooks import Hooks
events = []
hooks = Hooks(
    onset=lambda trial, t: events.append(["onset", trial["session_trial"], t]),
    offset=lambda trial, t: events.append(["offset", trial["session_trial"], t]),
    response=lambda trial, key, t: events.append(["response", trial["session_trial"], t, key]))
run_session("P01", sys.argv[1], config=sys.argv[2], data=sys.argv[3], simulate="random",
            seed=3, screenshots=sys.argv[4], hooks=hooks)
with open(sys.argv[5], "w") as fh:
    json.dump(events, fh)
"""


def test_hooks_and_the_photodiode_patch_mark_each_onset(stimset, tmp_path):
    config = write_config(tmp_path / "config.toml", feedback={"duration_s": 0.1, "sound": True},
                          photodiode={"enabled": True, "size_px": 40, "corner": "bottom-left"},
                          text={"end_s": 0.2, "examples": True})
    data, shots, events = tmp_path / "data", tmp_path / "shots", tmp_path / "events.json"
    status, _, err = run([sys.executable, "-c", HOOKED, str(stimset.root), str(config),
                          str(data), str(shots), str(events)], tmp_path / "proc")
    assert status == 0, err
    got = pd.read_csv(data / "P01_session1.csv")
    hooked = json.loads(events.read_text())
    onset = {n: t for kind, n, t, *_ in hooked if kind == "onset"}
    offset = {n: t for kind, n, t, *_ in hooked if kind == "offset"}
    response = {n: (t, key) for kind, n, t, *rest in hooked if kind == "response"
                for key in rest}
    assert sorted(onset) == sorted(offset) == got["session_trial"].tolist()
    for r in got.itertuples():
        # the hooks ran at the very flips (and key-downs) the data file records
        assert onset[r.session_trial] == pytest.approx(r.onset, abs=1e-6)
        assert offset[r.session_trial] - onset[r.session_trial] == pytest.approx(
            r.duration, abs=2e-6)
        if isinstance(r.key, str):
            t, key = response[r.session_trial]
            assert key == r.key and t - onset[r.session_trial] == pytest.approx(r.rt, abs=2e-6)
    assert len(response) == got["key"].notna().sum()
    # the onset frame's back buffer: the patch white in its corner, the window grey beside it
    with Image.open(shots / "onset-b01-t001.png") as img:
        shot = np.asarray(img.convert("RGB")).astype(int)
    assert (shot[-40:, :40] == 255).all()
    assert (shot[-41, :40] == 128).all() and (shot[-40:, 40] == 128).all()
    # the instructions' examples: each category's first training image, listed as exposures
    part = sidecar(data / "P01_session1.csv")["parts"][0]
    first = {c: got[(got["phase"] == "training") & (got["category"] == c)].iloc[0]
             for c in ("K", "L")}
    assert [(e["category"], e["image"], e["image_sha256"], e["shown"]) for e in
            part["examples"]] == [(c, first[c]["image"], first[c]["image_sha256"], 1)
                                  for c in ("K", "L")]
    with Image.open(shots / "screen-instructions.png") as img:
        screen = np.asarray(img.convert("RGB")).astype(int)
    below = np.all(np.abs(screen[300:] - BACKGROUND) <= 2, axis=2)  # the images' own ground
    assert below[:, :400].sum() > 1000 and below[:, 400:].sum() > 1000
    assert not np.all(np.abs(screen[:300] - BACKGROUND) <= 2, axis=2).any()
    # feedback tones asked for: played where an audio device works, else silent and said so
    sound = part["screen"]["sound"]
    assert sound.startswith("on (") or sound.startswith("unavailable (")
    if sound.startswith("unavailable"):
        assert "sound status=unavailable" in (data / "P01_session1.log").read_text()


def _dialog_window(process, timeout=30.0):
    """The start-up dialog's X window, once it is mapped."""
    def found():
        out = subprocess.run(["xdotool", "search", "--onlyvisible", "--name",
                              "^category-learning$"], capture_output=True, text=True)
        return out.stdout.split()[:1]
    (window,) = wait_for(found, timeout, "the start-up dialog", process)
    subprocess.run(["xdotool", "windowactivate", "--sync", window], check=False, timeout=10)
    time.sleep(0.3)  # Qt gives the first field the focus once the window is active


def test_the_start_up_dialog_asks_for_participant_session_and_fields(stimset, tmp_path):
    config = write_config(tmp_path / "config.toml", experiment={
        "data_file": "{participant}_session{session}", "fields": ["age", "handedness"]})
    data = tmp_path / "data"
    common = ["--stimuli", str(stimset.root), "--config", str(config), "--data", str(data),
              "--simulate", "random", "--dialog"]
    process = start(embryo_run(*common), tmp_path / "ok")
    _dialog_window(process)
    for text in ("D01", "\t", "2", "\t", "31", "\t", "left"):
        if text == "\t":
            xdotool_key("Tab")
        else:
            if text == "2":
                xdotool_key("ctrl+a")  # the session field comes filled in with 1
            subprocess.run(["xdotool", "type", "--delay", "20", text], check=True, timeout=10)
    xdotool_key("Return")
    status, _, err = finish(process, tmp_path / "ok")
    assert status == 0, err
    record = sidecar(data / "D01_session2.csv")
    assert (record["participant"], record["session"]) == ("D01", 2)
    assert record["info"] == {"age": "31", "handedness": "left"}

    # cancelled: nothing written, no slot taken, exit 1
    process = start(embryo_run(*common), tmp_path / "cancel")
    _dialog_window(process)
    xdotool_key("Escape")
    status, _, err = finish(process, tmp_path / "cancel")
    assert status == 1 and "start-up dialog was cancelled; nothing was written" in err
    assert sorted(p.name for p in data.glob("*.json")) == ["D01_session2.json"]
    assert list(cb.registry(stimset)) == ["D01"]
