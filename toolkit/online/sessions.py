"""What the study server does with each participant, in the PsychoPy session's own files.

A :class:`Study` serves one site over one data folder. Its three calls are the page's:

- :meth:`Study.start`: a new participant id claims the next counterbalanced slot under the
  set's assignment lock (the lock ``embryo run`` takes, so browser and lab sessions of one
  set never share a slot); the sidecar (``completed: false``) and the data file's header are
  on disk before the page gets its schedule (a server stopped between the claim and the
  record takes the claim up again, from its journal in ``DATA/.claims/``). An id whose
  session is incomplete (a closed tab) resumes it as a new part, from the first trial not
  on disk (or its block, ``session.resume_at``); an id whose session is complete, or that
  holds a slot from elsewhere, is refused.
- :meth:`Study.save_trial`: one finished trial. The row is made here from the schedule (the
  trial's identity, image and sha256; the response and correctness from the key and the
  participant's key mapping), with the page's timing, and appended and ``fsync``-ed before
  the answer; a trial posted again (a retry after a lost answer) is recognised and not
  written twice; any other trial than the next is refused.
- :meth:`Study.end`: the part's end (completed, or the quit key), and the page's frame
  timing.

Nothing is kept in memory that is not on disk: a server killed at any point and started
again goes on from the files, and the page's queued trials land where they belong.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from toolkit.errors import InputError
from toolkit.experiment import datafile, design
from toolkit.experiment.config import Config
from toolkit.stimset import counterbalance
from toolkit.stimset.counterbalance import Assignment
from toolkit.stimset.manifest import StimulusSet, load_set, require_intact


class Rejected(InputError):
    """A request the server refuses, with the HTTP status it answers."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


def _text(body: Mapping[str, Any], name: str, limit: int = 200) -> str:
    value = body.get(name)
    if not isinstance(value, str) or len(value) > limit:
        raise Rejected(f"field '{name}' = {value!r}; expected text of at most {limit} "
                       "characters")
    return value


def _number(body: Mapping[str, Any], name: str, low: float, high: float,
            optional: bool = False, whole: bool = False) -> float | int | None:
    value = body.get(name)
    if value is None and optional:
        return None
    kind = int if whole else (int, float)
    if (isinstance(value, bool) or not isinstance(value, kind)
            or not math.isfinite(value) or not low <= value <= high):
        raise Rejected(f"field '{name}' = {value!r}; expected a {'whole ' if whole else ''}"
                       f"number {low:g}..{high:g}")
    return value


def _participant(body: Mapping[str, Any]) -> tuple[str, int]:
    participant = _text(body, "participant", 64)
    if not participant or not participant.replace("-", "").replace("_", "").isalnum():
        raise Rejected(f"participant id {participant!r}; expected letters, digits, '-' or "
                       "'_'")
    session = _number(body, "session", 1, 1000, whole=True)
    assert isinstance(session, int)
    return participant, session


CLAIMS = ".claims"
"""The data folder's journal of slots being claimed: an empty file per id, from just before
its claim until its record is on disk."""

BROWSER_FACTS = {"browser": 200, "os": 100, "screen": 20, "window": 20}
"""The page's facts about itself (text, with their longest length)."""


class Study:
    """The server's side of the sessions of one site (see the module docstring).

    Parameters
    ----------
    site : dict
        The site's ``study.json`` (:func:`toolkit.online.site.load_site`).
    data : path
        The data folder (made if missing): the sessions' files, as ``embryo run`` writes
        them, which ``embryo analyze --data`` reads as they are.
    stimuli : path, optional
        The stimulus set, where it is on this machine; default the folder the site was
        built from. Its slots are the ones claimed.
    """

    def __init__(self, site: Mapping[str, Any], data: str | os.PathLike[str],
                 stimuli: str | os.PathLike[str] | None = None) -> None:
        from toolkit.experiment.session import fragments_of

        self.site = dict(site)
        root = Path(stimuli) if stimuli is not None else Path(site["stimulus_set"]["root"])
        self.stimset: StimulusSet = load_set(root)
        if self.stimset.sha256 != site["stimulus_set"]["sha256"]:
            raise InputError(f"stimulus set {root} has changed since the site was built "
                             f"(manifest sha256 {self.stimset.sha256[:12]}..., the site's "
                             f"{site['stimulus_set']['sha256'][:12]}...); rebuild the site")
        require_intact(self.stimset)
        self.cfg = Config.from_dict(site["config"], "config")
        self.fragment_root, self.fragments = fragments_of(self.cfg, self.stimset)
        self.data = Path(data)
        if self.data.exists() and not self.data.is_dir():
            raise InputError(f"--data {self.data} is a file; expected a folder")
        self.data.mkdir(parents=True, exist_ok=True)
        self._guard = threading.Lock()
        self._locks: dict[tuple[str, int], threading.Lock] = {}

    def _lock(self, key: tuple[str, int]) -> threading.Lock:
        with self._guard:
            return self._locks.setdefault(key, threading.Lock())

    # -- start ------------------------------------------------------------------------------

    def start(self, body: Mapping[str, Any]) -> dict[str, Any]:
        """Start or resume a session; returns what the page runs (see :meth:`_plan`)."""
        participant, session = _participant(body)
        facts = self._facts(body)
        info = body.get("info", {})
        if not isinstance(info, dict) or not all(
                isinstance(k, str) and isinstance(v, str) and len(v) <= 200
                for k, v in info.items()):
            raise Rejected(f"field 'info' = {info!r}; expected names and texts")
        with self._lock((participant, session)):
            existing = datafile.find(self.data, participant, session)
            if existing is None:
                return self._new(participant, session, facts, info)
            return self._resume(existing, participant, session, facts)

    def _facts(self, body: Mapping[str, Any]) -> dict[str, Any]:
        given = body.get("browser")
        if not isinstance(given, dict):
            raise Rejected("field 'browser' is missing; expected the page's facts about "
                           "itself")
        facts: dict[str, Any] = {k: _text(given, k, n) for k, n in BROWSER_FACTS.items()}
        facts["user_agent"] = _text(given, "user_agent", 500)
        facts["pixel_ratio"] = _number(given, "pixel_ratio", 0.1, 20.0)
        facts["refresh_hz"] = _number(given, "refresh_hz", 1.0, 1000.0)
        facts["jspsych"] = _text(given, "jspsych", 40)
        return facts

    def _new(self, participant: str, session: int, facts: dict[str, Any],
             info: dict[str, str]) -> dict[str, Any]:
        from dataclasses import replace

        from toolkit.experiment.session import fresh_seed, new_record, session_date

        cfg, stimset = self.cfg, self.stimset
        taken = counterbalance.registry(stimset)
        # Claimed here, but the server stopped before the record was written: taken up again.
        journal = self.data / CLAIMS / participant
        stranded = participant in taken and journal.is_file()
        if participant in taken and session == 1 and not stranded:
            raise Rejected(f"participant '{participant}' already has slot "
                           f"{taken[participant]} of this study; expected a new id", 409)
        date = session_date()
        csv_path, json_path, log_path = datafile.paths(self.data, datafile.stem(
            cfg.experiment.data_file, participant, session, cfg.experiment.name, date))
        for path in (csv_path, json_path, datafile.keys_path(csv_path)):
            if path.exists():
                raise Rejected(f"data file {path.name} already exists; expected a new "
                               "participant id", 409)
        if participant in taken:  # a later session (or a stranded claim) keeps the slot
            chosen = counterbalance.assigned(stimset, participant)
        else:
            plan = counterbalance.load_design(stimset) or counterbalance.recipe_design(stimset)
            would_be = replace(counterbalance.assignment(stimset, plan, len(taken)),
                               participant=participant)
            design.check_assignment(stimset, would_be, cfg)
            journal.parent.mkdir(exist_ok=True)
            journal.touch()
            try:
                chosen = counterbalance.claim(stimset, participant)
            except BaseException:  # not claimed (another process took the id first)
                journal.unlink(missing_ok=True)
                raise
        design.check_assignment(stimset, chosen, cfg)
        seed = fresh_seed()
        trials = design.schedule(stimset, chosen, cfg, seed, self.fragments)
        record = new_record(participant, session, date, stimset, chosen, cfg,
                            self.site.get("config_file"), seed, trials, self.fragment_root,
                            self.fragments, csv_path, log_path)
        record["columns"] = list(datafile.WEB_COLUMNS)
        record["info"] = info
        record["site"] = {"format": self.site["format"], "seed": self.site["seed"]}
        point = design.Resume(trials, 0)
        self._add_part(record, point, facts)
        datafile.write_sidecar(json_path, record)  # first: with it, a resume always works
        datafile.DataFile.create(csv_path, datafile.WEB_COLUMNS).close()
        datafile.DataFile.create(datafile.keys_path(csv_path), datafile.KEY_COLUMNS).close()
        journal.unlink(missing_ok=True)
        self._log(json_path, record, "start", part=1, first_trial=1)
        return self._plan(record, chosen, point, [])

    def _resume(self, json_path: Path, participant: str, session: int,
                facts: dict[str, Any]) -> dict[str, Any]:
        record = datafile.read_sidecar(json_path)
        if record.get("completed"):
            raise Rejected(f"participant '{participant}' has completed session {session}; "
                           "expected a new id", 409)
        chosen, trials, rows = self._session(json_path, record)
        # Every trial on disk but not ended (the tab closed on the end screen): the new part
        # shows the end screen alone, and its end completes the session.
        point = design.resume_point(trials, rows, self.cfg, str(json_path))
        part = self._add_part(record, point, facts)
        datafile.write_sidecar(json_path, record)
        self._log(json_path, record, "start", part=part, first_trial=point.position + 1)
        return self._plan(record, chosen, point, rows)

    def _add_part(self, record: dict[str, Any], point: design.Resume,
                  facts: dict[str, Any]) -> int:
        from toolkit import __version__

        part = len(record["parts"]) + 1
        examples = []
        if self.cfg.text.examples:  # shown on the instructions, as embryo run shows them
            keys = Assignment.from_dict(record["assignment"]).keys
            for category in keys:
                first = next((t for t in point.trials if t["phase"] == "training"
                              and t["category"] == category), None)
                if first is not None:
                    examples.append({"category": category, "stimulus": first["stimulus"],
                                     "image": first["image"],
                                     "image_sha256": first["image_sha256"], "shown": 0})
        record["parts"].append({
            "part": part, "started": _iso(), "ended": None, "ended_by": None,
            "first_trial": point.position + 1, "trials": 0,
            "responder": {"kind": "keyboard", "device": "browser"},
            "software": {"toolkit": __version__, "jspsych": facts["jspsych"],
                         "browser": facts["browser"], "user_agent": facts["user_agent"]},
            "screen": {"screen": facts["screen"], "window": facts["window"],
                       "pixel_ratio": facts["pixel_ratio"], "os": facts["os"],
                       "refresh_hz": facts["refresh_hz"]},
            "display": None, "timing": None, "examples": examples})
        return part

    def _session(self, json_path: Path, record: Mapping[str, Any]
                 ) -> tuple[Assignment, list[design.Trial], list[dict[str, str]]]:
        """The session's assignment, its schedule rebuilt from the record, and its rows."""
        participant, session = str(record["participant"]), int(record["session"])
        if record.get("stimulus_set", {}).get("sha256") != self.stimset.sha256:
            raise Rejected(f"{json_path.name} was recorded with another stimulus set", 409)
        chosen = counterbalance.assigned(self.stimset, participant)
        if chosen.to_dict() != record["assignment"]:
            raise Rejected(f"participant '{participant}''s assignment no longer matches "
                           f"{json_path.name}", 409)
        trials = design.schedule(self.stimset, chosen, self.cfg,
                                 int(record["seeds"]["session"]), self.fragments)
        if design.schedule_sha256(trials) != record["schedule"]["sha256"]:
            raise Rejected(f"the schedule rebuilt from {json_path.name} differs from the one "
                           "recorded", 409)
        csv_path = json_path.with_name(record["data_file"])
        rows = datafile.read_rows(csv_path, participant, session)
        return chosen, trials, rows

    def _plan(self, record: Mapping[str, Any], chosen: Assignment, point: design.Resume,
              rows: list[dict[str, str]]) -> dict[str, Any]:
        """What the page runs: its trials from ``point.position`` on, with what it needs to
        build each row and to judge the blocks already begun."""
        return {"participant": record["participant"], "session": record["session"],
                "part": len(record["parts"]), "slot": chosen.slot, "keys": chosen.keys,
                "date": record["date"], "expName": record["expName"],
                "stem": Path(record["data_file"]).stem, "trials": point.trials,
                "position": point.position,
                "training_blocks": record["schedule"]["training_blocks"],
                "done": [{"block": int(r["block"]), "trial": int(r["trial"]),
                          "phase": r["phase"], "correct": r["correct"]} for r in rows]}

    # -- trials -----------------------------------------------------------------------------

    def save_trial(self, body: Mapping[str, Any]) -> dict[str, Any]:
        """Append one finished trial (see the module docstring); returns ``saved``: whether
        it was written now (false: it was on disk already)."""
        participant, session = _participant(body)
        part = _number(body, "part", 1, 10000, whole=True)
        index = _number(body, "session_trial", 1, 10**6, whole=True)
        assert isinstance(index, int)
        with self._lock((participant, session)):
            json_path, record = self._open(participant, session, part)
            chosen, trials, rows = self._session(json_path, record)
            point = design.resume_point(trials, rows, self.cfg, str(json_path))
            first = record["parts"][-1]["first_trial"]
            this_part = [r for r in rows if r["part"] == str(part)]
            expected = first + len(this_part)
            if index < expected:
                same = next((r for r in this_part if r["session_trial"] == str(index)), None)
                if same is not None and same["key"] == body.get("key"):
                    return {"saved": False, "trials_on_disk": len(rows)}
                raise Rejected(f"trial {index} of part {part} is on disk with another "
                               "response; expected it once", 409)
            if index != expected or index > len(point.trials):
                raise Rejected(f"trial {index} posted; expected trial {expected} of "
                               f"session {session} of '{participant}'", 409)
            trial = point.trials[index - 1]
            row = self._row(record, chosen, trial, index, part, body)
            csv_path = json_path.with_name(record["data_file"])
            with datafile.DataFile.append_to(csv_path, datafile.WEB_COLUMNS) as out:
                out.append(row)
            self._presses(csv_path, participant, session, part, body)
            self._examples_shown(record, body)
            rows.append(row)
            self._update(record, rows, trial, trials)
            datafile.write_sidecar(json_path, record)
            self._log(json_path, record, "saved", block=trial["block"], trial=trial["trial"],
                      key=row["key"] or "-")
            return {"saved": True, "trials_on_disk": len(rows)}

    def _open(self, participant: str, session: int, part: Any
              ) -> tuple[Path, dict[str, Any]]:
        json_path = datafile.find(self.data, participant, session)
        if json_path is None:
            raise Rejected(f"no session {session} of participant '{participant}' was "
                           "started here; expected the page to start it first", 404)
        record = datafile.read_sidecar(json_path)
        if record.get("completed"):
            raise Rejected(f"session {session} of '{participant}' is complete; nothing more "
                           "is saved", 409)
        if part != len(record["parts"]):
            raise Rejected(f"part {part} of session {session} of '{participant}' is over; "
                           f"expected part {len(record['parts'])} (reload the page)", 409)
        return json_path, record

    def _row(self, record: Mapping[str, Any], chosen: Assignment, trial: design.Trial,
             index: int, part: Any, body: Mapping[str, Any]) -> dict[str, str]:
        for name in ("block", "phase", "trial", "stimulus", "image", "image_sha256"):
            if body.get(name) != trial[name]:
                raise Rejected(f"trial {index}: field '{name}' = {body.get(name)!r}; the "
                               f"schedule has {trial[name]!r}", 409)
        key = _text(body, "key", 40)
        by_key = {k: c for c, k in chosen.keys.items()}
        if key and key not in by_key:
            raise Rejected(f"field 'key' = {key!r}; expected one of the response keys "
                           f"{sorted(by_key)} or '' (no response)")
        response = by_key.get(key)
        rt = _number(body, "rt", 0.0, 3600.0, optional=not key)
        if not key and rt is not None:
            raise Rejected("field 'rt' is set without a key; expected null")
        facts = record["parts"][-1]
        row = {
            "participant": record["participant"], "session": record["session"],
            "part": part, "block": trial["block"], "phase": trial["phase"],
            "trial": trial["trial"], "session_trial": index, "stimulus": trial["stimulus"],
            "category": trial["category"], "morph_level": trial.get("morph_level"),
            "image": trial["image"], "image_sha256": trial["image_sha256"], "key": key,
            "response": response,
            "correct": None if not trial["category"] else response == trial["category"],
            "rt": None if rt is None else float(rt),
            "onset": float(_number(body, "onset", 0.0, 1e11) or 0.0),
            "duration": float(_number(body, "duration", 0.0, 3600.0) or 0.0),
            "frames": _number(body, "frames", 0, 10**7, whole=True),
            "dropped_frames": _number(body, "dropped_frames", 0, 10**7, whole=True),
            "date": record["date"], "expName": record["expName"],
            "psychopyVersion": f"jspsych-{facts['software']['jspsych']}",
            "frameRate": round(float(facts["screen"]["refresh_hz"]), 3),
            "browser": facts["software"]["browser"], "os": facts["screen"]["os"],
            "screen": facts["screen"]["screen"], "window": _text(body, "window", 20),
            "pixel_ratio": facts["screen"]["pixel_ratio"],
            "fullscreen": bool(body.get("fullscreen")),
            "frame_sd_ms": float(_number(body, "frame_sd_ms", 0.0, 1e6) or 0.0)}
        return datafile.format_row(row, datafile.WEB_COLUMNS)

    def _examples_shown(self, record: dict[str, Any], body: Mapping[str, Any]) -> None:
        """Count the instruction screens with the example images since the last post."""
        shown = _number(body, "examples_shown", 0, 1000, optional=True, whole=True) or 0
        for example in record["parts"][-1].get("examples", []):
            example["shown"] += shown

    def _presses(self, csv_path: Path, participant: str, session: int, part: Any,
                 body: Mapping[str, Any]) -> None:
        presses = body.get("presses", [])
        if not isinstance(presses, list) or len(presses) > 1000:
            raise Rejected("field 'presses'; expected a list of key presses")
        out = []
        for p in presses:
            if not isinstance(p, dict):
                raise Rejected("field 'presses'; expected a list of key presses")
            since = p.get("since_onset")
            out.append(datafile.format_row({
                "participant": participant, "session": session, "part": part,
                "session_trial": _number(p, "session_trial", 1, 10**6, True, True),
                "during": _text(p, "during", 40), "key": _text(p, "key", 40),
                "t": float(_number(p, "t", 0.0, 1e11) or 0.0),
                "since_onset": None if since is None else float(
                    _number(p, "since_onset", -3600.0, 3600.0) or 0.0),
                "used": bool(p.get("used"))}, datafile.KEY_COLUMNS))
        if out:
            with datafile.open_keys(csv_path) as keys:
                keys.extend(out)

    def _update(self, record: dict[str, Any], rows: list[dict[str, str]],
                trial: design.Trial, trials: list[design.Trial]) -> None:
        part = record["parts"][-1]
        part["trials"] = sum(r["part"] == str(part["part"]) for r in rows)
        record["trials_on_disk"] = len(rows)
        record["training"]["blocks_run"] = len({r["block"] for r in rows
                                                if r["phase"] == "training"})
        done = design.latest(rows)
        block = [done.get((trial["block"], t["trial"])) for t in trials
                 if t["block"] == trial["block"] and t["phase"] == trial["phase"]]
        if (trial["phase"] == "training" and all(b is not None for b in block)
                and design.criterion_reached(self.cfg, [b for b in block if b is not None])
                and record["training"]["reached_at_block"] is None):
            record["training"]["reached_at_block"] = trial["block"]

    # -- end --------------------------------------------------------------------------------

    def end(self, body: Mapping[str, Any]) -> dict[str, Any]:
        """End the current part: ``ended_by`` "completed" (every trial on disk) or
        "escape"; records the page's frame timing."""
        participant, session = _participant(body)
        part = _number(body, "part", 1, 10000, whole=True)
        ended_by = body.get("ended_by")
        if ended_by not in ("completed", "escape"):
            raise Rejected(f"field 'ended_by' = {ended_by!r}; expected 'completed' or "
                           "'escape'")
        timing = body.get("timing")
        if not isinstance(timing, dict) or len(str(timing)) > 5000:
            raise Rejected("field 'timing'; expected the page's frame timing")
        with self._lock((participant, session)):
            json_path, record = self._open(participant, session, part)
            _, trials, rows = self._session(json_path, record)
            point = design.resume_point(trials, rows, self.cfg, str(json_path))
            missing = [t for t in point.trials
                       if (t["block"], t["trial"]) not in design.latest(rows)]
            if ended_by == "completed" and missing:
                raise Rejected(f"session {session} of '{participant}' cannot be complete: "
                               f"{len(missing)} trials are not on disk", 409)
            self._presses(json_path.with_name(record["data_file"]), participant, session,
                          part, body)
            self._examples_shown(record, body)
            record["parts"][-1].update(ended=_iso(), ended_by=ended_by, timing=timing)
            record["completed"] = ended_by == "completed"
            datafile.write_sidecar(json_path, record)
            self._log(json_path, record, "end", ended_by=ended_by, trials_on_disk=len(rows))
            return {"completed": record["completed"], "trials_on_disk": len(rows)}

    def _log(self, json_path: Path, record: Mapping[str, Any], event: str,
             **details: Any) -> None:
        log = datafile.Log(json_path.with_name(record["log_file"]))
        try:
            log.write(event, **details)
        finally:
            log.close()


def _iso() -> str:
    import time

    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime())


__all__ = ["Rejected", "Study"]
