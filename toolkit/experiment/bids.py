"""Sessions as a BIDS behavioural dataset (``embryo export bids``).

The Brain Imaging Data Structure is how labs share data; a behavioural session becomes an
events file of its trials, with a JSON sidecar that says what every column means::

    OUT/dataset_description.json        Name, BIDSVersion, DatasetType, GeneratedBy
    OUT/README                          what the dataset is, and where it came from
    OUT/participants.tsv (+ .json)      participant_id, slot, observer
    OUT/stimuli/manifest.json           the stimulus set's manifest (sha256 of every file)
    OUT/stimuli/<image>                 every image a participant saw
    OUT/sub-<p>/ses-<n>/beh/sub-<p>_ses-<n>_task-<task>_events.tsv (+ .json)

BIDS labels are letters and digits, so ``P-01`` becomes ``sub-P01`` (two ids that would
become one label are refused) and the experiment ``category-learning`` becomes
``task-categorylearning``. An events file has one row per trial: ``onset`` in seconds from
the session's first image onset, ``duration`` the time the image was on, ``trial_type`` the
phase, ``response_time`` in seconds, ``stim_file`` under ``stimuli/``, and the data file's
other columns; a missing value is ``n/a``.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from toolkit.errors import InputError

BIDS_VERSION = "1.10.0"
"""The BIDS specification the export follows."""

COLUMN_MEANINGS: dict[str, dict[str, Any]] = {
    "onset": {"Description": "Image onset (the flip that showed it), from the session's "
                             "first image onset", "Units": "s"},
    "duration": {"Description": "Time the image was on screen, onset to offset flip",
                 "Units": "s"},
    "trial_type": {"Description": "Phase of the session",
                   "Levels": {"training": "with feedback", "test": "novel exemplars, no "
                              "feedback", "fragment": "a fragment image, no feedback"}},
    "response_time": {"Description": "Key-down minus image onset; n/a when no response",
                      "Units": "s"},
    "stim_file": {"Description": "The image shown, under stimuli/"},
    "part": {"Description": "1, then 2 after the first resume of an interrupted session"},
    "block": {"Description": "Block number in the session"},
    "trial": {"Description": "Trial number in the block"},
    "session_trial": {"Description": "Trial number in the session's schedule"},
    "stimulus": {"Description": "Stimulus id in the stimulus set's manifest"},
    "category": {"Description": "True category (n/a for a fragment of no category)"},
    "morph_level": {"Description": "Position on a morph continuum, 0 (first category) to 1"},
    "image_sha256": {"Description": "sha256 of the image bytes shown"},
    "key": {"Description": "Key pressed (PsychoPy's name); n/a when none in time"},
    "response": {"Description": "Category of the key pressed"},
    "correct": {"Description": "1 correct, 0 not (a timeout is 0), n/a when the true "
                               "category is unknown"},
    "frames": {"Description": "Frames the image was drawn on"},
    "dropped_frames": {"Description": "Frame intervals of the image longer than 1.5 "
                                      "refresh periods"},
}
"""The events files' columns, in order, as their sidecars describe them."""

DATA_COLUMNS = ("part", "block", "trial", "session_trial", "stimulus", "category",
                "morph_level", "image_sha256", "key", "response", "correct", "frames",
                "dropped_frames")
"""The columns that come from the data file as they are (after the five BIDS ones)."""


def label(text: str, what: str) -> str:
    """``text`` as a BIDS label (letters and digits only)."""
    out = re.sub(r"[^A-Za-z0-9]", "", text)
    if not out:
        raise InputError(f"{what} {text!r} has no letter or digit; BIDS labels need one")
    return out


def export_bids(data: str | Path, stimset: Any, out: str | Path, incomplete: bool = False
                ) -> list[str]:
    """Write the sessions in ``data`` (recorded with ``stimset``) as a BIDS dataset in the
    empty folder ``out``; returns a line for each session left out.

    Sessions that did not finish are left out unless ``incomplete``. Raises
    :class:`~toolkit.errors.InputError` for data of another stimulus set, an image whose
    sha256 differs from the manifest, or participant ids that map to one BIDS label.
    """
    from toolkit import __version__
    from toolkit.experiment.datafile import sidecars
    from toolkit.inference.study import finished_sessions, observers, read_data

    trials = read_data(data, stimset)  # every check the analysis makes
    records = {(str(r["participant"]), int(r["session"])): r for _, r in sidecars(data)}
    left_out: list[str] = []
    if not incomplete:
        trials, left_out = finished_sessions(trials, "exports")
    if trials.empty:
        raise InputError(f"{data}: no session to export" + ("" if incomplete else
                         " (--incomplete includes sessions that did not finish)"))
    subjects: dict[str, str] = {}
    for participant in sorted(set(trials["participant"])):
        sub = label(participant, "participant id")
        if sub in subjects.values():
            other = next(p for p, s in subjects.items() if s == sub)
            raise InputError(f"participant ids {other!r} and {participant!r} are both "
                             f"sub-{sub} in BIDS; expected ids that differ in letters or "
                             "digits")
        subjects[participant] = sub
    names = {str(records[k].get("expName") or "category-learning") for k in records}
    task = label(sorted(names)[0], "experiment name")
    out = Path(out)
    _description(out, stimset, __version__)
    _participants(out, subjects, records, observers(data))
    (out / "stimuli").mkdir()
    shutil.copyfile(stimset.root / "manifest.json", out / "stimuli" / "manifest.json")
    for (participant, session), rows in trials.groupby(["participant", "session"]):
        base = (out / f"sub-{subjects[participant]}" / f"ses-{session}" / "beh" /
                f"sub-{subjects[participant]}_ses-{session}_task-{task}_events")
        base.parent.mkdir(parents=True)
        events = _events(rows, stimset)
        events.to_csv(base.with_suffix(".tsv"), sep="\t", index=False, na_rep="n/a",
                      lineterminator="\n")
        record = records[(participant, int(session))]
        _json(base.with_suffix(".json"), {
            **COLUMN_MEANINGS, "TaskName": task,
            "InstitutionName": "n/a", "SoftwareName": "embryo-toolkit (PsychoPy "
            f"{record['parts'][0]['software'].get('psychopy', '?')})",
            "SessionDate": record.get("date"), "SessionCompleted": bool(record["completed"]),
            "StimulusSetSha256": stimset.sha256})
        for image in events["stim_file"].dropna().unique():
            target = out / image
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(stimset.root / image.removeprefix("stimuli/"), target)
    return left_out


def _events(rows: pd.DataFrame, stimset: Any) -> pd.DataFrame:
    shown = set(stimset.files)
    first = float(rows["onset"].astype(float).min())
    images = [f"stimuli/{i}" if i in shown else None for i in rows["image"]]
    table = pd.DataFrame({
        "onset": (rows["onset"].astype(float) - first).round(6),
        "duration": rows["duration"].astype(float).round(6),
        "trial_type": rows["phase"], "response_time": rows["rt"].round(6),
        "stim_file": images})
    for column in DATA_COLUMNS:
        values = rows[column].replace("", None)
        table[column] = values.map({True: 1, False: 0}) if column == "correct" else values
    return table.reset_index(drop=True)


def _description(out: Path, stimset: Any, version: str) -> None:
    _json(out / "dataset_description.json", {
        "Name": f"Category learning with digital embryos: stimulus set {stimset.name}",
        "BIDSVersion": BIDS_VERSION, "DatasetType": "raw",
        "GeneratedBy": [{"Name": "embryo-toolkit", "Version": version,
                         "Description": "embryo export bids"}]})
    (out / "README").write_text(
        f"Category-learning sessions run with the embryo toolkit (PsychoPy) on the stimulus "
        f"set '{stimset.name}' (manifest sha256 {stimset.sha256}), exported by "
        "`embryo export bids`. Each events file holds one row per trial; stimuli/ holds the "
        "manifest and every image shown, each named in the events' stim_file column.\n",
        encoding="utf-8")


def _participants(out: Path, subjects: Mapping[str, str],
                  records: Mapping[tuple[str, int], Mapping[str, Any]],
                  who: pd.DataFrame) -> None:
    observer = dict(zip(who["participant"], who["observer"], strict=True))
    slot = {p: r.get("slot") for (p, _), r in records.items()}
    info: dict[str, dict[str, str]] = {}  # the start-up dialog's fields, first session first
    for (p, _), r in sorted(records.items(), reverse=True):
        info[p] = {**info.get(p, {}), **(r.get("info") or {})}
    fields = sorted({f for values in info.values() for f in values})
    table = pd.DataFrame({"participant_id": [f"sub-{s}" for s in subjects.values()],
                          "source_id": list(subjects),
                          "slot": [slot.get(p) for p in subjects],
                          "observer": [observer.get(p, "n/a") for p in subjects],
                          **{f: [info.get(p, {}).get(f) or None for p in subjects]
                             for f in fields}})
    table.to_csv(out / "participants.tsv", sep="\t", index=False, na_rep="n/a",
                 lineterminator="\n")
    _json(out / "participants.json", {
        **{f: {"Description": f"'{f}', as given in the session's start-up dialog"}
           for f in fields},
        "source_id": {"Description": "The participant id in the experiment's data files"},
        "slot": {"Description": "Counterbalanced slot of the stimulus set's assignment"},
        "observer": {"Description": "Who answered: a person, or a simulated observer",
                     "Levels": {"person": "the keyboard", "simulated bayes": "embryo run "
                                "--simulate bayes", "simulated random": "embryo run "
                                "--simulate random", "mixed": "parts by different observers"}}})


def _json(path: Path, record: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
