"""The crash-safe data file: header, durable rows, no overwriting, reading back to resume."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pandas as pd
import pytest

from toolkit.experiment import datafile
from toolkit.experiment.datafile import COLUMNS, DataError, DataFile, read_rows


def row(trial: int, correct: bool | None = True, **changes):
    values = {"participant": "P01", "session": 1, "part": 1, "block": 1, "phase": "training",
              "trial": trial, "stimulus": f"K-{trial:02d}-v0", "category": "K", "morph_level": None,
              "image": f"images/K-{trial:02d}-v0.png", "image_sha256": "ab" * 32, "key": "f",
              "response": "K", "correct": correct, "rt": 0.4321234, "onset": 1.7e9 + trial,
              "duration": 0.5, "frames": 30, "dropped_frames": 0, "session_trial": trial,
              "date": "2026-12-20_10h03.27.415", "expName": "category-learning",
              "psychopyVersion": "2026.2.5", "frameRate": 60.0}
    values.update(changes)
    return datafile.format_row(values)


def test_rows_are_on_disk_when_append_returns(tmp_path):
    path = tmp_path / "P01_session1.csv"
    out = DataFile.create(path)
    out.append(row(1))
    # another process sees the row while the file is still open
    code = "import sys; print(open(sys.argv[1], encoding='utf-8').read(), end='')"
    seen = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                          text=True, check=True).stdout
    assert seen.splitlines() == [",".join(COLUMNS), ",".join(row(1).values())]
    out.close()


def test_pandas_reads_the_file_as_it_is(tmp_path):
    path = tmp_path / "P01_session1.csv"
    with DataFile.create(path) as out:
        out.append(row(1))
        out.append(row(2, correct=False, key=None, response=None, rt=None))
        out.append(row(3, stimulus='odd, "quoted" id'))
    data = path.read_bytes()
    assert not data.startswith(b"\xef\xbb\xbf") and b"\r" not in data
    assert not any(line.endswith(b",") for line in data.splitlines())
    frame = pd.read_csv(path)
    assert list(frame.columns) == list(COLUMNS)
    assert frame["correct"].tolist() == [1, 0, 1] and frame["correct"].dtype.kind == "i"
    assert frame["rt"].isna().tolist() == [False, True, False]
    assert frame["rt"][0] == pytest.approx(0.432123)
    assert frame["key"].isna().tolist() == [False, True, False]
    assert frame["stimulus"][2] == 'odd, "quoted" id'
    assert frame["trial"].dtype.kind == "i" and frame["onset"].dtype.kind == "f"
    assert frame["date"].tolist() == ["2026-12-20_10h03.27.415"] * 3
    assert frame["frameRate"].tolist() == [60.0] * 3


def test_r_reads_the_file_as_it_is(tmp_path):
    # R users read data with read.csv: correct must come out numeric (1/0, NA unknown)
    rscript = shutil.which("Rscript")
    assert rscript, "Rscript not found: scripts/setup.sh installs r-base-core"
    path = tmp_path / "P01_category-learning_2026-12-20_10h03.27.415.csv"
    with DataFile.create(path) as out:
        out.append(row(1))
        out.append(row(2, correct=False, key=None, response=None, rt=None))
        out.append(row(3, correct=None, category=""))
    script = ("d <- read.csv(commandArgs(TRUE)[1]); "
              "cat(class(d$correct), class(d$rt), class(d$session_trial), "
              "paste(d$correct, collapse='/'), sum(is.na(d$rt)), nrow(d), "
              "as.character(d$expName[1]), sep=';')")
    out = subprocess.run([rscript, "-e", script, str(path)], capture_output=True, text=True,
                         check=True).stdout
    assert out.split(";") == ["integer", "numeric", "integer", "1/0/NA", "1", "3",
                              "category-learning"]


def test_an_existing_file_is_never_overwritten(tmp_path):
    path = tmp_path / "P01_session1.csv"
    with DataFile.create(path) as out:
        out.append(row(1))
    before = path.read_bytes()
    with pytest.raises(DataError, match="already exists"):
        DataFile.create(path)
    assert path.read_bytes() == before


def test_one_writer_at_a_time(tmp_path):
    path = tmp_path / "P01_session1.csv"
    with DataFile.create(path) as out:
        out.append(row(1))
        with pytest.raises(DataError, match="still running"):
            DataFile.append_to(path)
    with DataFile.append_to(path) as out:  # the lock went with the first writer
        out.append(row(2))
    with pytest.raises(DataError, match="nothing to resume"):
        DataFile.append_to(tmp_path / "none.csv")


def test_read_back_cuts_a_row_a_kill_interrupted(tmp_path):
    path = tmp_path / "P01_session1.csv"
    with DataFile.create(path) as out:
        out.append(row(1))
        out.append(row(2))
    whole = path.read_bytes()
    path.write_bytes(whole + b"P01,1,1,1,training,3,K-0")
    assert [r["trial"] for r in read_rows(path, "P01", 1)] == ["1", "2"]
    assert path.read_bytes().endswith(b"K-0")  # only read
    rows = read_rows(path, "P01", 1, repair=True)
    assert [r["trial"] for r in rows] == ["1", "2"] and path.read_bytes() == whole
    with DataFile.append_to(path) as out:
        out.append(row(3))
    assert [r["trial"] for r in read_rows(path, "P01", 1)] == ["1", "2", "3"]


def test_read_back_refusals(tmp_path):
    path = tmp_path / "x.csv"
    with pytest.raises(DataError, match="not found"):
        read_rows(path, "P01", 1)
    path.write_bytes(b"\xef\xbb\xbf" + ",".join(COLUMNS).encode() + b"\n")
    with pytest.raises(DataError, match="byte-order mark"):
        read_rows(path, "P01", 1)
    path.write_text("a,b\n")
    with pytest.raises(DataError, match="has columns"):
        read_rows(path, "P01", 1)
    with DataFile.create(tmp_path / "y.csv") as out:
        out.append(row(1))
    with pytest.raises(DataError, match="belongs to participant 'P01' session 1"):
        read_rows(tmp_path / "y.csv", "P02", 1)
    empty = tmp_path / "z.csv"
    empty.write_bytes(b"")
    assert read_rows(empty, "P01", 1, repair=True) == []
    assert empty.read_text() == ",".join(COLUMNS) + "\n"


def test_sidecar_round_trip_and_refusals(tmp_path):
    path = tmp_path / "P01_session1.json"
    datafile.write_sidecar(path, {"format": datafile.FORMAT, "completed": False})
    assert datafile.read_sidecar(path) == {"format": datafile.FORMAT, "completed": False}
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".part")]
    path.write_text(json.dumps({"format": "other"}))
    with pytest.raises(DataError, match="not a session record"):
        datafile.read_sidecar(path)
    path.write_text("{")
    with pytest.raises(DataError, match="not valid JSON"):
        datafile.read_sidecar(path)


def test_paths_and_format_row():
    stem = datafile.stem("{participant}_{expName}_{date}", "P-7", 2, "cat",
                         "2026-12-20_10h03.27.415")
    assert stem == "P-7_cat_2026-12-20_10h03.27.415"
    csv_path, json_path, log_path = datafile.paths("d", stem)
    assert (csv_path.name, json_path.name, log_path.name) == (
        f"{stem}.csv", f"{stem}.json", f"{stem}.log")
    assert datafile.keys_path(csv_path).name == f"{stem}_keys.csv"
    with pytest.raises(ValueError, match="lacks columns"):
        datafile.format_row({"participant": "P01"})
    assert datafile.format_row({"used": True, "t": 1.5}, ("used", "t")) == {
        "used": "1", "t": "1.500000"}


def test_a_session_is_found_by_its_record(tmp_path):
    assert datafile.find(tmp_path / "none", "P01", 1) is None
    for name, participant, session in (("a", "P01", 1), ("b", "P01", 2), ("c", "P02", 1)):
        datafile.write_sidecar(tmp_path / f"{name}.json", {
            "format": datafile.FORMAT, "participant": participant, "session": session})
    assert datafile.find(tmp_path, "P01", 2) == tmp_path / "b.json"
    assert datafile.find(tmp_path, "P02", 2) is None
    (tmp_path / "notes.json").write_text("{")
    with pytest.raises(DataError, match=r"notes\.json: not valid JSON"):
        datafile.find(tmp_path, "P01", 1)


def test_the_key_file_survives_a_kill(tmp_path):
    csv_path = tmp_path / "P01_x.csv"
    press = {"participant": "P01", "session": 1, "part": 1, "session_trial": 3,
             "during": "fixation", "key": "x", "t": 1.7e9, "since_onset": -0.2, "used": False}
    with datafile.open_keys(csv_path) as out:
        out.extend([datafile.format_row(press, datafile.KEY_COLUMNS)] * 2)
    path = datafile.keys_path(csv_path)
    with open(path, "a", encoding="utf-8") as fh:
        fh.write("P01,1,1,4,ima")  # a kill while a press was written
    with datafile.open_keys(csv_path) as out:
        out.extend([datafile.format_row({**press, "session_trial": None, "since_onset": None,
                                         "during": "screen:end", "used": True},
                                        datafile.KEY_COLUMNS)])
    frame = pd.read_csv(path)
    assert list(frame.columns) == list(datafile.KEY_COLUMNS)
    assert frame["used"].tolist() == [0, 0, 1]
    assert frame["during"].tolist() == ["fixation", "fixation", "screen:end"]
    assert frame["session_trial"].isna().tolist() == [False, False, True]
