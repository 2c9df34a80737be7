"""The session in a real browser: Debian's Chromium, real key events, a real study server.

A browser session must save what a PsychoPy session of the same slot saves, trial for
trial, when the same answers are given; eight browsers at once must each get their own slot
and lose or double no row; a server killed with SIGKILL mid-session must lose no finished
trial and let the session go on; bad input must stop with one line and write nothing.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from pathlib import Path

import httpx
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiment"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiment_helpers import (
    add_fragments,
    embryo_run,
    run,
    stimulus_set,
    wait_for,
    write_config,
)
from experiment_helpers import rows as csv_rows
from online_helpers import (
    Participant,
    Server,
    chromium,
    run_all,
    server,
    static_host,
)

from conftest import run_embryo
from toolkit.experiment import datafile
from toolkit.online.site import build_site

TIMING = ("rt", "onset", "duration", "frames", "dropped_frames", "date", "psychopyVersion",
          "frameRate")
"""Columns measured by each system for itself; every other column must be equal."""


@pytest.fixture
def study(tmp_path, tmp_path_factory):
    """A fresh set, its session config and its site."""
    stimuli = stimulus_set(tmp_path_factory, tmp_path / "set")
    config = write_config(tmp_path / "config.toml")
    site = build_site(stimuli, tmp_path / "site", config=config)
    return stimuli, config, site


def part_way(browser, url: str, participant: str, data: Path, rows: int
             ) -> tuple[Participant, Path]:
    """A participant's page, answered until ``rows`` trials are on the server's disk and the
    server has finished writing them; with the data file."""
    person = Participant(browser, f"{url}?participant={participant}")
    person.run(until=lambda s: s.get("saved", 0) >= rows)
    (csv_path,) = [p for p in data.glob(f"{participant}_*.csv")
                   if not p.name.endswith("_keys.csv")]
    # The log line is the last thing the server writes for a trial: once it is there, the
    # row, the key presses and the sidecar are all on disk.
    log_path = csv_path.with_suffix(".log")
    wait_for(lambda: log_path.exists()
             and log_path.read_text(encoding="utf-8").count(" saved ") >= rows, 10,
             f"{rows} trials saved in {log_path.name}")
    return person, csv_path


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()} if folder.exists() else {}


def test_a_browser_session_saves_what_a_psychopy_session_saves(tmp_path, tmp_path_factory):
    lab = stimulus_set(tmp_path_factory, tmp_path / "lab")
    web = stimulus_set(tmp_path_factory, tmp_path / "web")
    config = write_config(tmp_path / "config.toml")
    status, _, err = run(embryo_run("--participant", "S01", "--stimuli", str(lab), "--config",
                                    str(config), "--data", str(tmp_path / "lab-data"),
                                    "--simulate", "bayes", "--seed", "11"),
                         tmp_path / "psychopy")
    assert status == 0, err
    (lab_csv,) = (tmp_path / "lab-data").glob("*_session1.csv")
    lab_rows = csv_rows(lab_csv)
    assert {r["key"] for r in lab_rows} >= {"f", "j"}  # the observer answered both ways

    site = build_site(web, tmp_path / "site", config=config)
    with server(site, tmp_path / "web-data") as srv, chromium() as browser:
        person = Participant(browser, srv.url + "?participant=S01",
                             choose=lambda i: lab_rows[i]["key"])
        assert person.run().get("completed") is True
    (web_csv,) = (tmp_path / "web-data").glob("*_session1.csv")
    with open(web_csv, encoding="utf-8") as fh:
        assert fh.readline().rstrip("\n").split(",") == list(datafile.WEB_COLUMNS)
    web_rows = datafile.read_rows(web_csv, "S01", 1)
    assert len(web_rows) == len(lab_rows) == 12
    for lab_row, web_row in zip(lab_rows, web_rows, strict=True):
        for column in datafile.COLUMNS:
            if column not in TIMING:
                assert web_row[column] == lab_row[column], (column, lab_row, web_row)
        assert float(web_row["frameRate"]) > 20 and int(web_row["frames"]) >= 1
        assert float(web_row["duration"]) > 0 and web_row["browser"].strip()
        assert web_row["psychopyVersion"] == "jspsych-8.3.0"
        # rt from the onset frame to the key press, as the key file has it
        assert (float(web_row["rt"]) > 0) == bool(web_row["key"])
    record = json.loads(web_csv.with_suffix(".json").read_text())
    assert record["completed"] and record["slot"] == 0 and record["trials_on_disk"] == 12
    assert record["parts"][0]["timing"]["measured_by"] == "requestAnimationFrame"
    presses = csv_rows(datafile.keys_path(web_csv))
    used = [p for p in presses if p["used"] == "1" and p["during"] in ("image", "blank")]
    assert [p["key"] for p in used] == [r["key"] for r in web_rows if r["key"]]

    # The analysis of both data folders gives the same numbers (response times aside: those
    # are each system's own measurements).
    fragments = tmp_path / "fragments"
    picked = run_embryo("fragments", "select", str(lab), "--out", str(fragments), "--sizes",
                        "24,32", "--k", "4", "--no-controls")
    assert picked.returncode == 0, picked.stderr
    reports = {}
    for name, stimuli in (("lab", lab), ("web", web)):
        done = run_embryo("analyze", "--data", str(tmp_path / f"{name}-data"), "--stimuli",
                          str(stimuli), "--fragments", str(fragments), "--out",
                          str(tmp_path / f"{name}-report"))
        assert done.returncode == 0, done.stderr
        reports[name] = tmp_path / f"{name}-report"
    for table in ("likelihoods", "test-trials", "learning", "confusion", "items", "models"):
        lab_table = pd.read_csv(reports["lab"] / f"{table}.csv")
        web_table = pd.read_csv(reports["web"] / f"{table}.csv")
        keep = [c for c in lab_table.columns if "rt" not in c.split("_") and c not in TIMING]
        pd.testing.assert_frame_equal(lab_table[keep], web_table[keep])
    lab_subjects = pd.read_csv(reports["lab"] / "subjects.csv")
    web_subjects = pd.read_csv(reports["web"] / "subjects.csv")
    for column in ("accuracy", "model_accuracy", "agreement", "kappa", "beta", "lapse"):
        if column in lab_subjects:
            pd.testing.assert_series_equal(lab_subjects[column], web_subjects[column])


def correct(state: dict) -> str:
    """The right key for what the page shows (a fragment of no category: the first key)."""
    stimulus = state["stimulus"].removeprefix("fragment:")
    category = stimulus.split("/")[0].split("-")[0]
    keys = state["keys"]
    return keys.get(category, next(iter(keys.values())))


def test_the_criterion_ends_training_and_fragments_follow_as_in_the_lab_task(
        tmp_path, tmp_path_factory):
    from toolkit.experiment import design
    from toolkit.experiment.config import load_config
    from toolkit.stimset import counterbalance
    from toolkit.stimset.manifest import load_set

    stimuli = stimulus_set(tmp_path_factory, tmp_path / "set")
    add_fragments(stimuli)
    config = write_config(tmp_path / "config.toml",
                          training={"criterion": 0.75, "max_blocks": 4},
                          fragments={"enabled": True}, text={"examples": True})
    site = build_site(stimuli, tmp_path / "site", config=config)
    data = tmp_path / "data"
    with server(site, data) as srv, chromium() as browser:
        person = Participant(browser, srv.url + "?participant=C01")
        person.choose = lambda index: correct(person.state)
        assert person.run().get("completed") is True
    ((sidecar, record),) = datafile.sidecars(data)
    rows = datafile.read_rows(sidecar.with_name(record["data_file"]), "C01", 1)
    stimset = load_set(stimuli)
    trials = design.schedule(stimset, counterbalance.assigned(stimset, "C01"),
                             load_config(config), int(record["seeds"]["session"]),
                             design.load_fragments(stimuli / "fragments", ("K", "L")))
    expected = design.truncate_training(trials, 1)  # block 1 all correct: criterion reached
    assert [design.identity(r) for r in rows] == [design.identity(t) for t in expected]
    assert [r["phase"] for r in rows] == ["training"] * 4 + ["test"] * 4 + ["fragment"] * 3
    assert all(r["correct"] == "1" for r in rows if r["category"])
    assert record["training"]["reached_at_block"] == 1
    assert [e["shown"] for e in record["parts"][0]["examples"]] == [1, 1]
    fragment = next(r for r in rows if r["phase"] == "fragment")
    assert fragment["image_sha256"] == hashlib.sha256(
        (stimuli / "fragments" / fragment["image"]).read_bytes()).hexdigest()


def test_eight_browsers_at_once_get_eight_slots_and_lose_no_row(study, tmp_path):
    _, _, site = study
    data = tmp_path / "data"
    with server(site, data) as srv, chromium() as browser:
        people = [Participant(browser, f"{srv.url}?PROLIFIC_PID=W{n}",
                              choose=lambda i, n=n: "fj"[(i + n) % 2]) for n in range(8)]
        run_all(people)
        assert all(p.state.get("completed") for p in people)
    records = datafile.sidecars(data)
    assert len(records) == 8
    assert sorted(r["slot"] for _, r in records) == list(range(8))
    registry = json.loads((site.parent / "set" / "assignments" / "registry.json").read_text())
    assert sorted(registry["participants"].values()) == list(range(8))
    for sidecar, record in records:
        rows = datafile.read_rows(sidecar.with_name(record["data_file"]),
                                  record["participant"], 1)
        assert [int(r["session_trial"]) for r in rows] == list(range(1, 13))
        assert record["completed"] and record["trials_on_disk"] == 12


def test_a_killed_server_loses_no_finished_trial_and_the_session_goes_on(study, tmp_path):
    _, _, site = study
    data = tmp_path / "data"
    srv = Server(site, data)
    try:
        with chromium() as browser:
            person, csv_path = part_way(browser, srv.url, "K01", data, 5)
            srv.kill()
            on_disk = csv_rows(csv_path)  # every trial the server took is there
            assert len(on_disk) >= 5
            # The participant goes on while the server is down; the page keeps the rows.
            person.run(until=lambda s: s.get("saved", 0) >= 8)
            assert len(csv_rows(csv_path)) == len(on_disk)
            srv = Server(site, data, port=srv.port)
            assert person.run().get("completed") is True
    finally:
        srv.stop()
    rows = datafile.read_rows(csv_path, "K01", 1)
    assert [int(r["session_trial"]) for r in rows] == list(range(1, 13))
    record = json.loads(csv_path.with_suffix(".json").read_text())
    assert record["completed"] and len(record["parts"]) == 1


def test_a_closed_tab_resumes_where_it_stopped(study, tmp_path):
    _, _, site = study
    data = tmp_path / "data"
    with server(site, data) as srv, chromium() as browser:
        first, csv_path = part_way(browser, srv.url, "R01", data, 6)
        first.close()
        done = len(csv_rows(csv_path))
        again = Participant(browser, srv.url + "?participant=R01")
        state = again.run()
        assert state.get("completed") is True and state["part"] == 2
        assert state["position"] == done
    rows = datafile.read_rows(csv_path, "R01", 1)
    assert [int(r["session_trial"]) for r in rows] == list(range(1, 13))
    assert [r["part"] for r in rows] == ["1"] * done + ["2"] * (12 - done)
    record = json.loads(csv_path.with_suffix(".json").read_text())
    assert record["completed"] and [p["first_trial"] for p in record["parts"]] == [1, done + 1]


def test_bad_input_in_the_browser_stops_with_a_message_and_writes_nothing(study, tmp_path):
    stimuli, _, site = study
    data = tmp_path / "data"
    with server(site, data) as srv, chromium() as browser:
        done = Participant(browser, srv.url + "?participant=U01").run()
        assert done.get("completed")
        before = snapshot(data), snapshot(stimuli / "assignments")
        # a reused id
        reused = Participant(browser, srv.url + "?participant=U01")
        state = reused.run()
        assert "has completed session 1" in state["stopped"]
        assert "has completed session 1" in reused.message()
        # no id, or a malformed one
        for query, words in (("", "No participant id"), ("?participant=a%20b", "expected "
                                                         "letters")):
            page = Participant(browser, srv.url + query)
            assert words in page.run()["stopped"]
        assert (snapshot(data), snapshot(stimuli / "assignments")) == before
        # a tampered image: refused before anything is claimed or written
        image = next((site / "stimuli" / "images").glob("*.png"))
        image.write_bytes(image.read_bytes() + b"\0")
        tampered = Participant(browser, srv.url + "?participant=U02")
        message = tampered.run()["stopped"]
        assert "has been changed" in message and image.name in message
        assert (snapshot(data), snapshot(stimuli / "assignments")) == before


def test_malformed_posts_get_a_4xx_line_and_change_nothing(study, tmp_path):
    stimuli, _, site = study
    data = tmp_path / "data"
    with server(site, data) as srv, chromium() as browser:
        person, _ = part_way(browser, srv.url, "M01", data, 2)
        person.close()
        before = snapshot(data), snapshot(stimuli / "assignments")
        good = {"participant": "M01", "session": 1, "part": 1, "session_trial": 3}
        cases = [
            (b"{not json", 400, "not JSON"),
            (b"[1, 2]", 400, "not a JSON object"),
            ({**good, "participant": "nobody"}, 404, "no session 1 of participant 'nobody'"),
            ({**good, "session_trial": 9}, 409, "expected trial 3"),
            ({**good, "part": 7}, 409, "part 7"),
            ({**good, "participant": "../etc"}, 400, "participant id"),
            ({**good, "stimulus": "K-00-v0", "block": 1, "phase": "training", "trial": 3,
              "image": "x.png", "image_sha256": "0" * 64}, 409, "the schedule has"),
        ]
        with httpx.Client(base_url=srv.url, timeout=10) as client:
            for body, status, words in cases:
                content = body if isinstance(body, bytes) else json.dumps(body).encode()
                answer = client.post("api/trial", content=content,
                                     headers={"Content-Type": "application/json"})
                assert answer.status_code == status, (body, answer.text)
                error = answer.json()["error"]
                assert words in error and "\n" not in error
            start = client.post("api/start", json={"participant": "Z9", "session": 1})
            assert start.status_code == 400 and "browser" in start.json()["error"]
            huge = client.post("api/trial", content=b"x" * (300 * 1024))
            assert huge.status_code == 413
        assert (snapshot(data), snapshot(stimuli / "assignments")) == before


def test_a_participant_of_the_lab_task_cannot_take_a_second_slot_online(study, tmp_path):
    from toolkit.stimset import counterbalance
    from toolkit.stimset.manifest import load_set

    stimuli, _, site = study
    # What `embryo run` does first for a new id: claim the next slot under the set's lock.
    assert counterbalance.claim(load_set(stimuli), "L01").slot == 0
    with server(site, tmp_path / "data") as srv, chromium() as browser:
        state = Participant(browser, srv.url + "?participant=L01").run()
        assert "already has slot 0" in state["stopped"]
        # and the next new id gets the next slot, after the lab's
        Participant(browser, srv.url + "?participant=L02").run()
    ((_, record),) = datafile.sidecars(tmp_path / "data")
    assert record["participant"] == "L02" and record["slot"] == 1


def test_standalone_the_page_offers_the_data_files_analyze_reads(study, tmp_path):
    stimuli, _, site = study
    with static_host(site) as url, chromium() as browser:
        served = Participant(browser, url + "?participant=A1")  # no &standalone: says so
        assert "No study server answers" in served.run()["stopped"]
        missing = Participant(browser, url + "?participant=A1&standalone")
        assert "needs the URL parameter slot" in missing.run()["stopped"]
        beyond = Participant(browser, url + "?participant=A1&slot=99&standalone")
        assert "Slot 99 is not in this site" in beyond.run()["stopped"]
        local = Participant(browser, (site / "index.html").as_uri() + "?participant=A1")
        assert "must be served over HTTP" in local.run()["stopped"]
        person = Participant(browser, url + "?participant=A1&slot=2&standalone")
        assert person.run().get("completed") is True
        links = person.page.eval_on_selector_all(
            "a[download]", "els => els.map(a => [a.download, a.href])")
        data = tmp_path / "data"
        data.mkdir()
        for name, href in links:
            text = person.page.evaluate("u => fetch(u).then(r => r.text())", href)
            (data / name).write_text(text, encoding="utf-8")
    assert sorted(p.name for p in data.iterdir()) == ["A1_session1.csv", "A1_session1.json",
                                                      "A1_session1_keys.csv"]
    from toolkit.inference.study import read_data
    from toolkit.stimset.manifest import load_set

    table = read_data(data, load_set(stimuli))
    assert len(table) == 12 and set(table["participant"]) == {"A1"}
    for row in datafile.read_rows(data / "A1_session1.csv", "A1", 1):  # as the server writes
        for column in ("rt", "onset", "duration", "frameRate", "frame_sd_ms"):
            assert re.fullmatch(r"\d+\.\d{6}", row[column]) or (
                column == "rt" and row[column] == ""), (column, row[column])
        assert row["correct"] in ("0", "1") and row["fullscreen"] == "0"
    slot = json.loads((site / "slots" / "slot-002.json").read_text())
    assert table["stimulus"].tolist() == [t["stimulus"] for t in slot["trials"]]
    record = json.loads((data / "A1_session1.json").read_text())
    assert record["slot"] == 2 and record["completed"]


FAKE_JATOS = """
window.jatosCalls = [];
window.jatos = {
  urlQueryParameters: {}, _batch: {}, _conflicts: 1,
  batchSession: {
    get(name) { return window.jatos._batch[name]; },
    add(path, value) {
      if (window.jatos._conflicts-- > 0) {  // another participant claimed first
        window.jatos._batch.registry = {O1: 0};
        return Promise.reject(new Error('batch session conflict'));
      }
      const [, a, b] = path.split('/');
      if (b === undefined) window.jatos._batch[a] = value;
      else window.jatos._batch[a][b] = value;
      window.jatosCalls.push(['batch', path, value]);
      return Promise.resolve();
    }},
  appendResultData(text) { window.jatosCalls.push(['append', text]); return Promise.resolve(); },
  uploadResultFile(text, name) { window.jatosCalls.push(['upload', name, text]);
                                 return Promise.resolve(); },
  endStudy(ok, message) { window.jatosCalls.push(['end', ok, message]);
                          return Promise.resolve(); },
  onLoad(callback) { callback(); }
};
"""
"""jatos.js's calls as JATOS documents them, recorded (no JATOS server runs here)."""


def test_in_jatos_slots_come_from_the_batch_session_and_rows_go_to_the_result_data(study):
    _, _, site = study
    with static_host(site) as url, chromium() as browser:
        person = Participant(browser, url + "?PROLIFIC_PID=J7", init_script=FAKE_JATOS)
        assert person.run().get("completed") is True
        calls = person.page.evaluate("window.jatosCalls")
    assert calls[0] == ["batch", "/registry/J7", 1]  # O1 claimed slot 0 first: the next
    appended = "".join(c[1] for c in calls if c[0] == "append")
    lines = appended.splitlines()
    assert lines[0].split(",") == list(datafile.WEB_COLUMNS) and len(lines) == 13
    uploads = {c[1]: c[2] for c in calls if c[0] == "upload"}
    record = json.loads(uploads[next(n for n in uploads if n.endswith(".json"))])
    assert record["slot"] == 1 and record["completed"] and record["participant"] == "J7"
    assert calls[-1] == ["end", True, "completed"]


def test_embryo_web_refuses_what_a_browser_cannot_honour(cli, tmp_path, tmp_path_factory):
    stimuli = stimulus_set(tmp_path_factory, tmp_path / "set")
    before = snapshot(tmp_path)
    cases = [
        (write_config(tmp_path / "deg.toml", stimulus={"units": "deg", "size": 5.0}),
         "stimulus.units"),
        (write_config(tmp_path / "lin.toml", monitor={"linearize": True}), "linearize"),
    ]
    for config, words in cases:
        status, _, err = cli("web", str(stimuli), "--out", str(tmp_path / "site"), "--config",
                             str(config))
        assert status == 2 and words in err
        assert len(err.strip().splitlines()) == 1
    for args, words in ((["--id-param", "a b"], "--id-param"), (["--slots", "0"], "--slots"),
                        (["--completion-url", "ftp://x"], "--completion-url")):
        status, _, err = cli("web", str(stimuli), "--out", str(tmp_path / "site"), *args)
        assert status == 2 and words in err
    status, _, _ = cli("web", str(tmp_path / "nothing"), "--out", str(tmp_path / "site"))
    assert status == 2
    assert not (tmp_path / "site").exists()
    # a changed image of the set is refused too
    image = next((stimuli / "images").glob("*.png"))
    image.write_bytes(image.read_bytes() + b"\0")
    status, _, err = cli("web", str(stimuli), "--out", str(tmp_path / "site"))
    assert status == 2 and "changed" in err and not (tmp_path / "site").exists()
    after = {k: v for k, v in snapshot(tmp_path).items() if not k.endswith(".toml")}
    assert after == {k: v for k, v in before.items() if not k.endswith(".toml")} | {
        str(image.relative_to(tmp_path)): image.read_bytes()}


def test_the_site_is_byte_identical_for_the_same_inputs_and_holds_pinned_jspsych(study,
                                                                                 tmp_path):
    stimuli, config, site = study
    again = build_site(stimuli, tmp_path / "again", config=config)
    assert snapshot(again) == {k: v for k, v in snapshot(site).items()}
    assert build_site(stimuli, site, config=config) == site  # the same site: nothing to do
    result = run_embryo("web", str(stimuli), "--out", str(site), "--seed", "2")
    assert result.returncode == 2 and "not empty" in result.stderr
    record = json.loads((site / "study.json").read_text())
    for relative, sha in record["files"].items():
        assert hashlib.sha256((site / relative).read_bytes()).hexdigest() == sha
    assert record["jspsych"] == "8.3.0"
    assert "jsPsych" in (site / "jspsych" / "jspsych.js").read_text()[:5000] or (
        site / "jspsych" / "LICENSE-jspsych").is_file()


def test_embryo_serve_refuses_a_folder_that_is_no_site(tmp_path):
    result = run_embryo("serve", str(tmp_path), "--data", str(tmp_path / "data"))
    assert result.returncode == 2 and "study.json not found" in result.stderr
    assert not (tmp_path / "data").exists()


def test_embryo_serve_refuses_data_it_would_serve_and_another_set(study, tmp_path,
                                                                  tmp_path_factory):
    _, _, site = study
    inside = run_embryo("serve", str(site), "--data", str(site / "data"))
    assert inside.returncode == 2 and "inside the site" in inside.stderr
    other = stimulus_set(tmp_path_factory, tmp_path / "other")
    (other / "manifest.json").write_text(
        (other / "manifest.json").read_text().replace('"blobs"', '"other"'))
    before = snapshot(tmp_path)
    changed = run_embryo("serve", str(site), "--data", str(tmp_path / "data"), "--stimuli",
                         str(other))
    assert changed.returncode == 2 and "has changed since the site was built" in changed.stderr
    assert len(changed.stderr.strip().splitlines()) == 1
    assert snapshot(tmp_path) == before


FACTS = {"browser": "test", "os": "test", "screen": "800x600", "window": "800x600",
         "user_agent": "httpx", "pixel_ratio": 1, "refresh_hz": 60.0, "jspsych": "8.3.0"}
"""The page's facts about itself, for a session driven through the API alone."""


def test_a_session_whose_trials_are_all_on_disk_ends_when_the_page_comes_back(study,
                                                                              tmp_path):
    _, _, site = study
    data = tmp_path / "data"
    with server(site, data) as srv:
        with httpx.Client(base_url=srv.url, timeout=10) as client:
            plan = client.post("api/start", json={"participant": "E01", "session": 1,
                                                  "browser": FACTS}).json()
            for index, t in enumerate(plan["trials"], start=1):
                body = {"participant": "E01", "session": 1, "part": 1,
                        "session_trial": index, **{k: t[k] for k in (
                            "block", "phase", "trial", "stimulus", "image", "image_sha256")},
                        "key": "f", "rt": 0.5, "onset": 1.0e9, "duration": 0.5, "frames": 30,
                        "dropped_frames": 0, "window": "800x600", "frame_sd_ms": 0.1}
                answer = client.post("api/trial", json=body)
                assert answer.status_code == 200 and answer.json()["saved"], answer.text
                again = client.post("api/trial", json=body)  # a retry is not written twice
                assert again.status_code == 200 and not again.json()["saved"]
        # The tab closed before its end was posted: coming back shows the end, and ends it.
        with chromium() as browser:
            state = Participant(browser, srv.url + "?participant=E01").run()
    assert state.get("completed") is True and state["part"] == 2 and state["position"] == 12
    ((sidecar, record),) = datafile.sidecars(data)
    assert record["completed"] and [p["trials"] for p in record["parts"]] == [12, 0]
    assert len(datafile.read_rows(sidecar.with_name(record["data_file"]), "E01", 1)) == 12


def test_a_claim_the_server_never_recorded_is_taken_up_again(study, tmp_path):
    from toolkit.online.sessions import CLAIMS
    from toolkit.stimset import counterbalance
    from toolkit.stimset.manifest import load_set

    stimuli, _, site = study
    data = tmp_path / "data"
    # As a server leaves it when stopped between the claim and the record: a journal entry
    # and the claimed slot, no session files.
    (data / CLAIMS).mkdir(parents=True)
    (data / CLAIMS / "S7").touch()
    assert counterbalance.claim(load_set(stimuli), "S7").slot == 0
    with server(site, data) as srv, httpx.Client(base_url=srv.url, timeout=10) as client:
        plan = client.post("api/start", json={"participant": "S7", "session": 1,
                                              "browser": FACTS}).json()
        assert plan["slot"] == 0 and plan["position"] == 0
        again = client.post("api/start", json={"participant": "S7", "session": 1,
                                               "browser": FACTS})
        assert again.status_code == 200 and again.json()["part"] == 2  # now a resume
    assert not (data / CLAIMS / "S7").exists()
    assert len(datafile.sidecars(data)) == 1
