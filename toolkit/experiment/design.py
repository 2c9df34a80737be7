"""Trial schedules: what each participant sees, in order, as a list of trial dicts.

No PsychoPy here: a schedule is a pure function of the stimulus set, the participant's
:class:`~toolkit.stimset.counterbalance.Assignment`, the session :class:`Config`, the
session seed and the fragment images, so it can be rebuilt exactly to resume a session or
to check a data file.

Each trial is a dict (PsychoPy-demo style) with

``block``
    1-based number of the block in the session;
``phase``
    ``"training"`` (with feedback), ``"test"`` (novel exemplars, no feedback) or
    ``"fragment"`` (fragment images, no feedback);
``trial``
    1-based number of the trial in its block;
``stimulus``, ``category``, ``image``, ``image_sha256``
    the stimulus id, its true category (``""`` for a fragment of no known category), its
    image file (relative to the set's folder, or to the fragment folder) and that file's
    sha256;
``morph_level``
    the position of its exemplar along a morph continuum of the set (0 to 1), else None;
``feedback``
    whether the trial gives feedback; ``source``: ``"set"`` or ``"fragments"``.

Training blocks are the assignment's blocks in its order; a later pass through them
reshuffles each block with the session's schedule stream. With a learning criterion the
schedule holds ``max_blocks`` training blocks, and :func:`truncate_training` drops those after
the block that reached the criterion (renumbering the test blocks that follow).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.experiment.config import Config
from toolkit.stimset.counterbalance import Assignment
from toolkit.stimset.manifest import StimulusSet

PHASES = ("training", "test", "fragment")
STREAMS = {"schedule": 0, "observer": 1}
"""Child seed streams of the session seed: ``SeedSequence(seed, spawn_key=(n,))``."""

Trial = dict[str, Any]


class ScheduleError(InputError):
    """An assignment, fragment folder or data file that does not fit the session."""


def stream(seed: int, name: str) -> np.random.SeedSequence:
    """The seed sequence of one named stream of the session seed."""
    return np.random.SeedSequence(seed, spawn_key=(STREAMS[name],))


@dataclass(frozen=True)
class Fragment:
    """One fragment image of the fragment test."""

    id: str
    category: str
    image: str
    """Path relative to the fragment folder."""
    path: Path
    sha256: str


def load_fragments(folder: str | Path, categories: Sequence[str]) -> tuple[Fragment, ...]:
    """The PNG files of a fragment folder, sorted; see :class:`~toolkit.experiment.config.
    Fragments` for the layout."""
    from toolkit.io import sha256_of

    root = Path(folder)
    if not root.is_dir():
        raise ScheduleError(f"fragment folder not found: {root}")
    found = []
    for path in sorted(root.rglob("*")):
        if path.is_dir() or path.suffix.lower() != ".png":
            continue
        relative = path.relative_to(root)
        if len(relative.parts) > 2:
            raise ScheduleError(f"fragment {path} is nested too deep; expected FOLDER/*.png "
                                "or FOLDER/<category>/*.png")
        category = relative.parts[0] if len(relative.parts) == 2 else ""
        if category and category not in categories:
            raise ScheduleError(f"fragment folder {root} has a subfolder '{category}'; "
                                f"expected one of the categories {list(categories)}")
        name = relative.with_suffix("").as_posix()
        found.append(Fragment(f"fragment:{name}", category, relative.as_posix(), path,
                              sha256_of(path)))
    if not found:
        raise ScheduleError(f"fragment folder {root} holds no PNG images")
    return tuple(found)


def check_assignment(stimset: StimulusSet, assignment: Assignment, config: Config) -> None:
    """Refuse an assignment that does not belong to ``stimset`` or clashes with ``config``."""
    who = f"assignment of participant '{assignment.participant}' (slot {assignment.slot})"
    if assignment.manifest_sha256 != stimset.sha256:
        raise ScheduleError(f"{who} belongs to another stimulus set (manifest sha256 "
                            f"{assignment.manifest_sha256[:12]}..., expected "
                            f"{stimset.sha256[:12]}...)")
    if sorted(assignment.keys) != sorted(stimset.categories):
        raise ScheduleError(f"{who} gives keys to categories {sorted(assignment.keys)}; "
                            f"expected the set's categories {sorted(stimset.categories)}")
    keys = list(assignment.keys.values())
    if len(set(keys)) != len(keys):
        raise ScheduleError(f"{who} gives one key to two categories ({assignment.keys})")
    clash = sorted(set(keys) & {*config.keys.quit, config.keys.advance})
    if clash:
        raise ScheduleError(f"response key '{clash[0]}' of the {who} is also a quit or advance "
                            "key in the config; expected distinct keys")
    exemplars = {e.id for e in stimset.exemplars}
    odd = sorted(exemplars ^ set(assignment.roles)) or sorted(
        e for e, role in assignment.roles.items() if role not in ("train", "test"))
    if odd:
        raise ScheduleError(f"{who} gives exemplar '{odd[0]}' the role "
                            f"{assignment.roles.get(odd[0])!r}; expected 'train' or 'test' "
                            "for each of the set's exemplars and no others")
    for role, ids in (("train", [i for b in assignment.training for i in b]),
                      ("test", list(assignment.test))):
        expected = {s.id for s in stimset.stimuli if assignment.roles[s.exemplar] == role}
        if len(ids) != len(set(ids)):
            twice = next(i for i in ids if ids.count(i) > 1)
            raise ScheduleError(f"{who} shows {role} stimulus '{twice}' twice; expected each "
                                "once")
        extra, missing = sorted(set(ids) - expected), sorted(expected - set(ids))
        if extra:
            raise ScheduleError(f"{who} names '{extra[0]}', which is not a {role} stimulus of "
                                f"the set {stimset.root}")
        if missing:
            raise ScheduleError(f"{who} leaves out the {role} stimulus '{missing[0]}' of the "
                                f"set {stimset.root}; expected every {role} stimulus")


def training_blocks(assignment: Assignment, config: Config) -> int:
    """Training blocks the schedule holds (the most that can run)."""
    per_pass = len(assignment.training)
    if config.training.criterion > 0:
        return config.training.max_blocks
    return per_pass * config.training.repetitions


def schedule(stimset: StimulusSet, assignment: Assignment, config: Config, seed: int,
             fragments: Sequence[Fragment] = ()) -> list[Trial]:
    """Every trial of the session in order (see the module docstring).

    Parameters
    ----------
    stimset, assignment, config
        The set, the participant's assignment and the session settings.
    seed : int
        The session seed; the ``"schedule"`` stream shuffles later passes and fragments.
    fragments : sequence of Fragment
        The fragment images when ``config.fragments.enabled``.
    """
    rng = np.random.default_rng(stream(seed, "schedule"))
    trials: list[Trial] = []
    block = 0
    exemplar = {e.id: e for e in stimset.exemplars}
    level = {s.id: exemplar[s.exemplar].morph_level for s in stimset.stimuli}

    def add(phase: str, items: Iterable[tuple[str, str, str, str, str]]) -> None:
        nonlocal block
        block += 1
        for n, (sid, category, image, digest, source) in enumerate(items, start=1):
            trials.append({"block": block, "phase": phase, "trial": n, "stimulus": sid,
                           "category": category, "morph_level": level.get(sid),
                           "image": image, "image_sha256": digest,
                           "feedback": phase == "training", "source": source})

    def record(stimulus_id: str) -> tuple[str, str, str, str, str]:
        s = stimset.stimulus(stimulus_id)
        return (s.id, s.category, s.image, stimset.files[s.image], "set")

    per_pass = len(assignment.training)
    for index in range(training_blocks(assignment, config)):
        ids = list(assignment.training[index % per_pass])
        if index >= per_pass:
            ids = [ids[i] for i in rng.permutation(len(ids))]
        add("training", (record(i) for i in ids))
    if config.test.enabled:
        add("test", (record(i) for i in assignment.test))
    if config.fragments.enabled:
        order = rng.permutation(len(fragments))
        add("fragment", ((fragments[i].id, fragments[i].category, fragments[i].image,
                          fragments[i].sha256, "fragments") for i in order))
    return trials


def identity(trial: Mapping[str, Any]) -> tuple[int, str, int, str]:
    """What makes a trial the trial it is: block, phase, trial number and stimulus id."""
    return (int(trial["block"]), str(trial["phase"]), int(trial["trial"]),
            str(trial["stimulus"]))


def schedule_sha256(trials: Sequence[Trial]) -> str:
    """Hex sha256 of a schedule's trial identities and image hashes (to check a resume)."""
    record = [[*identity(t), t["image_sha256"]] for t in trials]
    return hashlib.sha256(json.dumps(record).encode("utf-8")).hexdigest()


def blocks(trials: Sequence[Trial]) -> list[list[Trial]]:
    """The trials grouped by block, in order."""
    out: list[list[Trial]] = []
    for t in trials:
        if not out or out[-1][0]["block"] != t["block"]:
            out.append([])
        out[-1].append(t)
    return out


def truncate_training(trials: Sequence[Trial], last_block: int) -> list[Trial]:
    """The schedule without the training blocks after ``last_block``; later blocks are
    renumbered to follow it."""
    kept = [t for t in trials if not (t["phase"] == "training" and t["block"] > last_block)]
    out, number, previous = [], last_block, None
    for t in kept:
        if t["block"] <= last_block:
            out.append(t)
            continue
        if t["block"] != previous:
            number, previous = number + 1, t["block"]
        out.append({**t, "block": number})
    return out


def accuracy(rows: Iterable[Mapping[str, Any]]) -> float | None:
    """Fraction of rows answered correctly (``None`` when no row has a known answer).

    Accepts trial outcomes (``correct`` a bool or ``None``) and data-file rows (``"1"``,
    ``"0"`` or ``""``).
    """
    known = [r["correct"] for r in rows if r["correct"] not in (None, "")]
    if not known:
        return None
    return float(np.mean([c is True or c == "1" for c in known]))


def latest(rows: Iterable[Mapping[str, Any]]) -> dict[tuple[int, int], Mapping[str, Any]]:
    """The last row written for each (block, trial)."""
    return {(int(r["block"]), int(r["trial"])): r for r in rows}


def criterion_reached(config: Config, block_rows: Sequence[Mapping[str, Any]]) -> bool:
    """Whether a finished training block reaches the learning criterion."""
    if config.training.criterion <= 0:
        return False
    acc = accuracy(block_rows)
    return acc is not None and acc >= config.training.criterion


@dataclass(frozen=True)
class Resume:
    """Where an interrupted session goes on."""

    trials: list[Trial]
    """The schedule (training already cut short if the criterion was reached)."""
    position: int
    """Index in ``trials`` of the first trial to present."""


def resume_point(trials: Sequence[Trial], rows: Sequence[Mapping[str, Any]],
                 config: Config, where: str = "data file") -> Resume:
    """Check the rows already on disk against the schedule and find where to go on.

    A row that is not a trial of the schedule (another stimulus, phase or position) is
    refused: the data would not be one session.
    """
    current = list(trials)
    done = latest(rows)
    if config.training.criterion > 0:
        for group in blocks(current):
            if group[0]["phase"] != "training":
                break
            got = [done.get((t["block"], t["trial"])) for t in group]
            if any(g is None for g in got):
                break
            if criterion_reached(config, [g for g in got if g is not None]):
                current = truncate_training(current, group[0]["block"])
                break
    index = {(t["block"], t["trial"]): t for t in current}
    for n, row in enumerate(rows, start=2):  # line 1 is the header
        expected = index.get((int(row["block"]), int(row["trial"])))
        if expected is None or identity(expected) != identity(row):
            held = "/".join(str(v) for v in identity(row))
            want = "/".join(str(v) for v in identity(expected)) if expected else "no trial"
            raise ScheduleError(f"{where} line {n} holds block/phase/trial/stimulus {held}; "
                                f"the session's schedule has {want} there")
    position = next((i for i, t in enumerate(current)
                     if (t["block"], t["trial"]) not in done), len(current))
    if config.session.resume_at == "block" and position < len(current):
        block = current[position]["block"]
        position = next(i for i, t in enumerate(current) if t["block"] == block)
    return Resume(current, position)
