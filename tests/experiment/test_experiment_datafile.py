"""The crash-safe data file: header, durable rows, no overwriting, reading back to resume."""

from __future__ import annotations

import json
import os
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
              "duration": 0.5, "frames": 30, "dropped_frames": 0}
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
    assert frame["correct"].tolist() == [True, False, True]
    assert frame["rt"].isna().tolist() == [False, True, False]
    assert frame["rt"][0] == pytest.approx(0.432123)
    assert frame["key"].isna().tolist() == [False, True, False]
    assert frame["stimulus"][2] == 'odd, "quoted" id'
    assert frame["trial"].dtype.kind == "i" and frame["onset"].dtype.kind == "f"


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
    csv_path, json_path, log_path = datafile.paths("d", "P-7", 2)
    assert (csv_path.name, json_path.name, log_path.name) == (
        "P-7_session2.csv", "P-7_session2.json", "P-7_session2.log")
    with pytest.raises(ValueError, match="lacks columns"):
        datafile.format_row({"participant": "P01"})
