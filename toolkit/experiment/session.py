"""One session of the category-learning experiment, from checks to the last row.

:func:`run_session` checks everything it can before anything is written or a slot is taken
(the config, the stimulus set against its manifest, the participant's assignment against the
set, the fragment images, the data files, the display), claims the participant's
counterbalanced slot, writes the data file's header and the sidecar (``completed: false``),
and only then opens the PsychoPy window. Each trial's row is on disk before the next trial
starts. Escape ends the session with every finished trial saved and the sidecar saying
``"ended_by": "escape"``; a crash records the error; a kill leaves the rows and the sidecar
as they were at the last block. ``resume=True`` reads the rows back, checks them against the
schedule rebuilt from the sidecar's config, seed and assignment, and goes on from the first
trial not on disk (or the first unfinished block, ``session.resume_at = "block"``) as a new
*part* of the same session.
"""

from __future__ import annotations

import io
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.experiment import datafile, design
from toolkit.experiment.config import Config, load_config
from toolkit.experiment.display import has_display
from toolkit.experiment.hooks import Hooks
from toolkit.experiment.responders import OBSERVERS, KeyboardResponder, Responder, make_observer
from toolkit.experiment.task import keys_text, probe, software
from toolkit.progress import say
from toolkit.stimset import counterbalance
from toolkit.stimset.counterbalance import Assignment
from toolkit.stimset.manifest import StimulusSet, load_set, require_intact

DEFAULT_DATA = Path("experiments") / "category_learning" / "data"
"""Where data go when no folder is given (relative to the current folder)."""


def _iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime())


def _check_participant(participant: str) -> None:
    if not participant or not participant.replace("-", "").replace("_", "").isalnum():
        raise InputError(f"participant id {participant!r}; expected letters, digits, '-' or "
                         "'_'")


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return _first_difference(a.get(key), b.get(key),
                                         f"{where}.{key}" if where else key)
    return where or "(top level)"


def load_images(trials: Sequence[design.Trial], stimset: StimulusSet,
                fragment_root: Path | None) -> dict[tuple[str, str], Any]:
    """Decode every image the trials show, from bytes checked against their sha256.

    The bytes hashed are the bytes decoded, so what is shown is exactly what the data file
    says was shown. A changed file is refused.
    """
    import hashlib

    from PIL import Image

    images: dict[tuple[str, str], Any] = {}
    for t in trials:
        key = (t["source"], t["image"])
        if key in images:
            continue
        root = stimset.root if t["source"] == "set" else fragment_root
        assert root is not None
        path = root / t["image"]
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InputError(f"cannot read image {path}: {exc.strerror or exc}") from None
        digest = hashlib.sha256(data).hexdigest()
        if digest != t["image_sha256"]:
            raise InputError(f"image {path} changed since the session was set up (sha256 "
                             f"{digest[:12]}..., expected {t['image_sha256'][:12]}...)")
        with Image.open(io.BytesIO(data)) as img:
            images[key] = _displayable(img)
    return images


def _displayable(img: Any) -> Any:
    """``img`` as 8-bit RGB(A). 16-bit greyscale (the fragment PNGs ``embryo fragments``
    writes) is scaled down: PIL's own conversion would clip it to white."""
    from PIL import Image

    if img.mode in ("I;16", "I;16B", "I;16L", "I"):
        levels = np.asarray(img, dtype=np.uint32)
        top = 65535 if img.mode.startswith("I;16") or levels.max() > 255 else 255
        return Image.fromarray((levels * 255 // top).astype(np.uint8)).convert("RGB")
    mode = "RGBA" if ("A" in img.getbands() or "transparency" in img.info) else "RGB"
    return img.convert(mode)


def fragments_of(cfg: Config, stimset: StimulusSet) -> tuple[Path | None,
                                                             tuple[design.Fragment, ...]]:
    """The fragment folder and its images when ``cfg.fragments.enabled`` (else none)."""
    if not cfg.fragments.enabled:
        return None, ()
    folder = Path(cfg.fragments.folder)
    root = folder if folder.is_absolute() else stimset.root / folder
    return root, design.load_fragments(root, stimset.categories)


def check_display(cfg: Config, stimset: StimulusSet,
                  fragments: Sequence[design.Fragment]) -> dict[str, Any]:
    """Before anything is written: the monitor (a Monitor Center name that exists), its
    linearisation, and the scale every image would be shown at (see
    :func:`~toolkit.experiment.task.check_scaling`). Returns what the sidecar records; a
    filtered non-integer scale is warned about on stderr."""
    import sys

    from PIL import Image

    from toolkit.experiment import task

    screen_px = task.screen_pixels(cfg)
    window_px = screen_px if cfg.window.fullscr else (cfg.window.size[0], cfg.window.size[1])
    # PsychoPy (its monitors) only where needed: it is imported once a display is known good
    needs_monitor = (cfg.monitor.name or cfg.monitor.linearize
                     or cfg.stimulus.units in ("deg", "cm"))
    monitor = task.monitor_for(cfg, screen_px) if needs_monitor else None
    task.linearization(cfg, monitor)
    sizes: dict[tuple[str, str], tuple[int, int]] = {}
    for s in stimset.stimuli:
        with Image.open(stimset.path(s.image)) as img:
            sizes[("set", s.image)] = img.size
    for f in fragments:
        with Image.open(f.path) as img:
            sizes[("fragments", f.image)] = img.size
    reference = max(next(iter(sizes.values()), (1, 1)))
    scaling = task.check_scaling(cfg, sizes, reference, monitor, window_px)
    if scaling["warning"]:
        print(f"warning: {scaling['warning']}", file=sys.stderr)
    return {**scaling, "monitor": task.calibration(cfg, monitor)}


def _slot(stimset: StimulusSet, participant: str, session: int, cfg: Config,
          stranded: bool = False) -> Assignment:
    """Check the participant's (would-be) assignment and the display, then claim the slot if
    the participant is new (``stranded``: the slot was claimed by a session that ended before
    it recorded anything, and is taken up again)."""
    from dataclasses import replace

    taken = counterbalance.registry(stimset)
    if participant in taken and (session > 1 or stranded):
        chosen = counterbalance.assigned(stimset, participant)
        design.check_assignment(stimset, chosen, cfg)
        probe(cfg)
        return chosen
    if participant in taken:
        counterbalance.claim(stimset, participant)  # refuses the reused id, naming its slot
    plan = counterbalance.load_design(stimset) or counterbalance.recipe_design(stimset)
    would_be = replace(counterbalance.assignment(stimset, plan, len(taken)),
                       participant=participant)
    design.check_assignment(stimset, would_be, cfg)
    probe(cfg)
    chosen = counterbalance.claim(stimset, participant)
    design.check_assignment(stimset, chosen, cfg)
    return chosen


def _row(participant: str, session: int, part: int, trial: design.Trial, session_trial: int,
         outcome: Any, task: Any, facts: Mapping[str, Any]) -> dict[str, str]:
    correct = None if not trial["category"] else outcome.response == trial["category"]
    return datafile.format_row({
        "participant": participant, "session": session, "part": part,
        "block": trial["block"], "phase": trial["phase"], "trial": trial["trial"],
        "session_trial": session_trial, "stimulus": trial["stimulus"],
        "category": trial["category"], "morph_level": trial.get("morph_level"),
        "image": trial["image"], "image_sha256": trial["image_sha256"], "key": outcome.key,
        "response": outcome.response, "correct": correct, "rt": outcome.rt,
        "onset": outcome.onset + task.epoch_offset, "duration": outcome.duration,
        "frames": outcome.frames, "dropped_frames": outcome.dropped, **facts,
        "frameRate": round(task.refresh_hz, 3)})


def _save_presses(task: Any, keys_out: datafile.DataFile, participant: str, session: int,
                  part: int) -> None:
    """Write the key presses the task has recorded since the last call."""
    keys_out.extend([datafile.format_row({"participant": participant, "session": session,
                                          "part": part, **p}, datafile.KEY_COLUMNS)
                     for p in task.take_presses()])


def run_session(participant: str, stimuli: str | os.PathLike[str], *,
                config: Config | str | os.PathLike[str] | None = None, session: int = 1,
                data: str | os.PathLike[str] | None = None, simulate: str | None = None,
                resume: bool = False, seed: int | None = None,
                screenshots: str | os.PathLike[str] | None = None,
                responder: Responder | None = None, hooks: Hooks | None = None,
                info: Mapping[str, str] | None = None) -> Path:
    """Run (or resume) one session of one participant; returns the data file's path.

    Parameters
    ----------
    participant : str
        Participant id (letters, digits, '-', '_'); a new id takes the next counterbalanced
        slot of the stimulus set, a reused one is refused (session 1) or keeps its slot
        (later sessions).
    stimuli : path
        The stimulus set folder (``manifest.json``); it is verified file by file.
    config : Config or path, optional
        The settings, or a ``config.toml``; default :class:`Config` (). On resume the
        session's own config is used, and a different one given here is refused.
    session : int
        Session number (1, 2, ...).
    data : path, optional
        Data folder (made if missing); default :data:`DEFAULT_DATA`.
    simulate : str, optional
        ``"random"`` or ``"bayes"``: a simulated observer presses the keys.
    resume : bool
        Continue this participant's incomplete session.
    seed : int, optional
        Session seed (schedule and observer streams); default fresh entropy, recorded.
    screenshots : path, optional
        Save the back buffer of each image onset there (for checking the display).
    responder : Responder, optional
        A responder object instead of ``simulate`` (library use).
    hooks : Hooks, optional
        Called at each image onset, offset and response (triggers, an eye tracker; see
        :mod:`toolkit.experiment.hooks`).
    info : dict, optional
        More facts about the participant (the start-up dialog's ``experiment.fields``), kept
        in the sidecar's ``info`` (a resumed session keeps those it started with).

    Returns
    -------
    Path
        The CSV data file. Its sidecar (same name, ``.json``) says whether the session
        completed; after Escape it is incomplete and ``resume=True`` continues it.
    """
    _check_participant(participant)
    if isinstance(session, bool) or not isinstance(session, int) or session < 1:
        raise InputError(f"session {session!r}; expected a whole number 1 or more")
    if simulate is not None and simulate not in OBSERVERS:
        raise InputError(f"simulated observer {simulate!r}; expected one of "
                         f"{', '.join(OBSERVERS)}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise InputError(f"seed {seed!r}; expected a whole number 0 or more")
    given = config if isinstance(config, Config) else (
        load_config(config) if config is not None else None)
    cfg = given or Config()
    stimset = load_set(Path(stimuli))
    require_intact(stimset)
    folder = Path(data) if data is not None else DEFAULT_DATA
    if folder.exists() and not folder.is_dir():
        raise InputError(f"data folder {folder} is a file; expected a folder")
    existing = datafile.find(folder, participant, session)
    if not has_display():
        raise InputError("no display (DISPLAY is not set): a PsychoPy window needs a screen "
                         "(simulated sessions can run under xvfb-run)")

    rows: list[dict[str, str]] = []
    # A session killed after taking its slot but before writing its record left nothing to
    # resume: --resume starts it afresh on that slot.
    stranded = (resume and existing is None
                and participant in counterbalance.registry(stimset))
    if resume and not stranded:
        if existing is None:
            raise datafile.DataError(f"no record of session {session} of participant "
                                     f"'{participant}' in {folder}; nothing to resume")
        json_path = existing
        record = datafile.read_sidecar(json_path)
        missing = [k for k in ("config", "seeds", "stimulus_set", "assignment", "schedule",
                               "parts", "data_file", "log_file", "date") if k not in record]
        if missing:
            raise datafile.DataError(f"{json_path}: entries {missing} are missing; expected "
                                     "a session record written by this toolkit")
        csv_path = json_path.with_name(record["data_file"])
        log_path = json_path.with_name(record["log_file"])
        if record.get("completed"):
            raise datafile.DataError(f"session {session} of participant '{participant}' is "
                                     f"already complete ({json_path}); nothing to resume")
        stored = Config.from_dict(record["config"])
        if given is not None and given != stored:
            setting = _first_difference(given.to_dict(), stored.to_dict())
            raise InputError(f"the config given differs from the one session {session} "
                             f"started with (setting '{setting}'); resume without --config")
        cfg = stored
        probe(cfg)
        if seed is not None and seed != record["seeds"]["session"]:
            raise InputError(f"--seed {seed} differs from the session's seed "
                             f"{record['seeds']['session']}; resume without --seed")
        seed = int(record["seeds"]["session"])
        responder = responder or _responder(simulate, stimset, seed, cfg)
        if record["stimulus_set"]["sha256"] != stimset.sha256:
            raise InputError(f"{json_path} was recorded with another stimulus set (manifest "
                             f"sha256 {record['stimulus_set']['sha256'][:12]}..., this one "
                             f"{stimset.sha256[:12]}...)")
        chosen = counterbalance.assigned(stimset, participant)
        if chosen.to_dict() != record["assignment"]:
            raise InputError(f"participant '{participant}''s assignment in {stimset.root} no "
                             f"longer matches {json_path} "
                             f"('{_first_difference(chosen.to_dict(), record['assignment'])}')")
        design.check_assignment(stimset, chosen, cfg)
        fragment_root, fragments = fragments_of(cfg, stimset)
        display = check_display(cfg, stimset, fragments)
        recorded = (record.get("fragments") or {}).get("files", {})
        if {f.image: f.sha256 for f in fragments} != recorded:
            raise InputError(f"the fragment images in {fragment_root} differ from those "
                             f"session {session} started with")
        trials = design.schedule(stimset, chosen, cfg, seed, fragments)
        if design.schedule_sha256(trials) != record["schedule"]["sha256"]:
            raise InputError(f"the schedule rebuilt from {json_path} differs from the one "
                             "recorded; expected the same toolkit version and inputs")
        if not csv_path.exists() and not record.get("trials_on_disk"):
            datafile.DataFile.create(csv_path).close()  # stopped before its header
        out = datafile.DataFile.append_to(csv_path)  # locked: no other process writes it
        try:
            rows = datafile.read_rows(csv_path, participant, session, repair=True)
            point = design.resume_point(trials, rows, cfg, str(csv_path))
        except BaseException:
            out.close()
            raise
        part = len(record["parts"]) + 1
    else:
        date = session_date()
        csv_path, json_path, log_path = datafile.paths(folder, datafile.stem(
            cfg.experiment.data_file, participant, session, cfg.experiment.name, date))
        for path in (existing, csv_path, json_path, datafile.keys_path(csv_path)):
            if path is not None and path.exists():
                raise datafile.DataError(
                    f"data for participant '{participant}' session {session} already exist "
                    f"({path}); expected a new participant id, or --resume to continue")
        seed = fresh_seed() if seed is None else seed
        fragment_root, fragments = fragments_of(cfg, stimset)
        display = check_display(cfg, stimset, fragments)
        responder = responder or _responder(simulate, stimset, seed, cfg)
        chosen = _slot(stimset, participant, session, cfg, stranded)
        folder.mkdir(parents=True, exist_ok=True)
        trials = design.schedule(stimset, chosen, cfg, seed, fragments)
        point = design.Resume(trials, 0)
        part = 1
        record = new_record(participant, session, date, stimset, chosen, cfg, config, seed,
                            trials, fragment_root, fragments, csv_path, log_path)
        record["info"] = dict(info or {})
        datafile.write_sidecar(json_path, record)  # first: with it, --resume always works
        out = datafile.DataFile.create(csv_path)

    try:
        for row in rows:  # a resumed observer has learnt from what it already saw
            responder.learn({"phase": row["phase"], "stimulus": row["stimulus"],
                             "category": row["category"]})
        part_record: dict[str, Any] = {
            "part": part, "started": _iso(), "ended": None, "ended_by": None,
            "first_trial": point.position + 1, "trials": 0,
            "responder": responder.describe(), "software": software(), "screen": None,
            "display": display, "timing": None}
        record["parts"].append(part_record)
        datafile.write_sidecar(json_path, record)
    except BaseException:
        out.close()  # and its lock: the session can be resumed
        raise
    return _present(participant, session, part, stimset, chosen, cfg, point, rows,
                    fragment_root, responder, record, part_record, out, csv_path,
                    json_path, log_path, screenshots, hooks)


def _reference_size(trials: Sequence[design.Trial], images: Mapping[tuple[str, str], Any],
                    stimset: StimulusSet) -> int:
    """Largest side of the set's trial images, which fragments are scaled against: from the
    whole schedule, so a session resumed in its fragment block scales them as before."""
    from PIL import Image

    for (source, _), img in images.items():
        if source == "set":
            return int(max(img.size))
    for t in trials:
        if t["source"] == "set":
            with Image.open(stimset.path(t["image"])) as img:
                return int(max(img.size))
    return 1


def _examples(trials: Sequence[design.Trial], keys: Mapping[str, str]
              ) -> list[tuple[design.Trial, str]]:
    """The instructions' example of each category (its first training trial in the
    schedule), with its caption."""
    out = []
    for category, key in keys.items():
        first = next((t for t in trials if t["phase"] == "training"
                      and t["category"] == category), None)
        if first is not None:
            out.append((first, f"{category}: {key.upper() if len(key) == 1 else key}"))
    return out


def fresh_seed() -> int:
    """A new session seed from the operating system's entropy (recorded in the sidecar)."""
    entropy = np.random.SeedSequence().entropy
    assert isinstance(entropy, int)
    return entropy


def _responder(simulate: str | None, stimset: StimulusSet, seed: int, cfg: Config
               ) -> Responder:
    if simulate is None:
        return KeyboardResponder()
    return make_observer(simulate, stimset, seed, cfg.simulate)


def session_date() -> str:
    """The session's start as PsychoPy's ``data.getDateStr()`` writes it (to the ms), made
    here so that nothing imports PsychoPy before the checks are done."""
    import datetime

    from toolkit.experiment.config import DATE_FORMAT

    now = datetime.datetime.now().astimezone()
    return now.strftime(DATE_FORMAT.replace("%f", f"{now.microsecond // 1000:03d}"))


def new_record(participant: str, session: int, date: str, stimset: StimulusSet,
               chosen: Assignment, cfg: Config, config: Any, seed: int,
               trials: list[design.Trial], fragment_root: Path | None,
               fragments: Sequence[design.Fragment], csv_path: Path, log_path: Path
               ) -> dict[str, Any]:
    """A new session's record (the sidecar, ``completed: false``, no parts yet); the
    browser's sessions (:mod:`toolkit.online`) start theirs with it too."""
    from toolkit import __version__

    n_training = len({t["block"] for t in trials if t["phase"] == "training"})
    return {
        "format": datafile.FORMAT, "toolkit": "embryo-toolkit", "version": __version__,
        "participant": participant, "session": session, "date": date,
        "expName": cfg.experiment.name, "slot": chosen.slot, "completed": False,
        "data_file": csv_path.name, "keys_file": datafile.keys_path(csv_path).name,
        "log_file": log_path.name, "columns": list(datafile.COLUMNS),
        "key_columns": list(datafile.KEY_COLUMNS),
        "stimulus_set": {"root": str(stimset.root.resolve()), "name": stimset.name,
                         "sha256": stimset.sha256, "seed": stimset.seed},
        "assignment": chosen.to_dict(),
        "config": cfg.to_dict(),
        "config_file": str(Path(config).resolve()) if isinstance(config, (str, os.PathLike))
        else None,
        "seeds": {"session": seed,
                  "streams": {name: [seed, n] for name, n in design.STREAMS.items()}},
        "schedule": {"trials": len(trials), "training_blocks": n_training,
                     "sha256": design.schedule_sha256(trials)},
        "training": {"criterion": cfg.training.criterion, "reached_at_block": None,
                     "blocks_run": 0},
        "fragments": ({"folder": str(fragment_root.resolve()),
                       "files": {f.image: f.sha256 for f in fragments}}
                      if fragment_root is not None else None),
        "trials_on_disk": 0,
        "parts": [],
    }


def _present(participant: str, session: int, part: int, stimset: StimulusSet,
             chosen: Assignment, cfg: Config, point: design.Resume,
             rows: list[dict[str, str]], fragment_root: Path | None, responder: Responder,
             record: dict[str, Any], part_record: dict[str, Any], out: datafile.DataFile,
             csv_path: Path, json_path: Path, log_path: Path,
             screenshots: str | os.PathLike[str] | None, hooks: Hooks | None) -> Path:
    """Open the window and run the trials from ``point``; always leaves a true sidecar."""
    from toolkit.experiment.task import Escaped, Task

    log = datafile.Log(log_path)
    log.write("start", participant=participant, session=session, part=part,
              first_trial=point.position + 1, responder=responder.kind)
    task = Task(cfg, chosen.keys, responder, log, capture=screenshots, hooks=hooks)
    keys_out = datafile.open_keys(csv_path)
    ended_by = "error"
    trials = point.trials
    facts = {"date": record["date"], "expName": record["expName"],
             "psychopyVersion": part_record["software"]["psychopy"]}

    def save_presses() -> None:
        _save_presses(task, keys_out, participant, session, part)

    def save() -> None:
        if task.win is not None:
            part_record["timing"] = task.timing()
        record["trials_on_disk"] = len(rows)
        training = [r for r in rows if r["phase"] == "training"]
        record["training"]["blocks_run"] = len({r["block"] for r in training})
        datafile.write_sidecar(json_path, record)

    try:
        remaining = trials[point.position:]
        examples = _examples(trials, chosen.keys) if cfg.text.examples else []
        images = load_images([*remaining, *(t for t, _ in examples)], stimset, fragment_root)
        reference = _reference_size(trials, images, stimset)
        task.open()
        part_record["screen"] = task.screen()
        part_record["responder"] = responder.describe()
        task.preload(images, reference, [((t["source"], t["image"]), c) for t, c in examples])
        part_record["examples"] = [
            {"category": t["category"], "stimulus": t["stimulus"], "image": t["image"],
             "image_sha256": t["image_sha256"], "shown": 0} for t, _ in examples]
        save()
        trials = _loop(task, trials, point.position, rows, out, responder, record,
                       part_record, participant, session, part, cfg, chosen, save, facts,
                       save_presses)
        task.wait("end", cfg.text.end, max_s=cfg.text.end_s)
        save_presses()
        ended_by = "completed"
    except Escaped:
        ended_by = "escape"
        log.write("escape", trials_this_part=part_record["trials"])
    except InputError as exc:  # e.g. no window: the session is set up, so say how to go on
        ended_by = f"error: {type(exc).__name__}: {exc}"
        raise InputError(f"{exc} (session {session} of '{participant}' is set up; fix this "
                         "and continue it with --resume)") from None
    except BaseException as exc:
        ended_by = f"error: {type(exc).__name__}: {exc}"
        raise
    finally:
        part_record.update(ended=_iso(), ended_by=ended_by)
        record["completed"] = ended_by == "completed"
        try:
            save_presses()  # those of the screen or trial that was cut short
            save()
        finally:
            log.write("end", ended_by=ended_by, trials_on_disk=len(rows))
            responder.close()
            task.close()
            out.close()
            keys_out.close()
            log.close()
    return csv_path


def _loop(task: Any, trials: list[design.Trial], position: int, rows: list[dict[str, str]],
          out: datafile.DataFile, responder: Responder, record: dict[str, Any],
          part_record: dict[str, Any], participant: str, session: int, part: int,
          cfg: Config, chosen: Assignment, save: Any, facts: Mapping[str, Any],
          save_presses: Any) -> list[design.Trial]:
    """Present ``trials[position:]``, writing each row as it ends; returns the schedule as
    it finally ran (training may have been cut short by the criterion)."""
    text, keys = cfg.text, keys_text(chosen.keys)
    screens = {"training": ("instructions", text.instructions.format(keys=keys)),
               "test": ("test", text.test.format(keys=keys)),
               "fragment": ("fragments", text.fragments.format(keys=keys))}
    n_training = record["schedule"]["training_blocks"]
    shown_phase = None
    i = position
    while i < len(trials):
        trial = trials[i]
        if trial["phase"] != shown_phase:
            examples = trial["phase"] == "training" and bool(part_record["examples"])
            if examples:
                for e in part_record["examples"]:
                    e["shown"] += 1
                    task.log.write("example", category=e["category"], stimulus=e["stimulus"])
                save()
            task.wait(*screens[trial["phase"]], examples=examples)
            save_presses()
            shown_phase = trial["phase"]
        outcome = task.trial(trial, i + 1)
        row = _row(participant, session, part, trial, i + 1, outcome, task, facts)
        out.append(row)
        save_presses()
        task.log.write("saved", block=trial["block"], trial=trial["trial"])
        rows.append(row)
        part_record["trials"] += 1
        if trial["feedback"]:
            responder.learn(trial)
        last = i + 1 == len(trials) or trials[i + 1]["block"] != trial["block"]
        if last:
            done = design.latest(rows)
            block_rows = [done[(trial["block"], t["trial"])] for t in trials
                          if t["block"] == trial["block"]]
            acc = design.accuracy(block_rows)
            task.log.write("block", block=trial["block"], phase=trial["phase"],
                           accuracy="-" if acc is None else f"{acc:.3f}")
            if trial["phase"] == "training" and design.criterion_reached(cfg, block_rows):
                trials = design.truncate_training(trials, trial["block"])
                record["training"]["reached_at_block"] = trial["block"]
                n_training = trial["block"]
            save()
            say(f"{participant}: block {trial['block']} ({trial['phase']}) done, "
                f"{'-' if acc is None else f'{100.0 * acc:.0f} %'} correct; "
                f"{len(rows)} trials on disk, {len(trials) - i - 1} to go")
            if i + 1 < len(trials) and trials[i + 1]["phase"] == trial["phase"]:
                percent = "-" if acc is None else f"{100.0 * acc:.0f}"
                task.wait("block_break", text.block_break.format(
                    block=trial["block"], blocks=n_training, accuracy=percent))
                save_presses()
        i += 1
    return trials


__all__ = ["DEFAULT_DATA", "keys_text", "load_images", "run_session"]
