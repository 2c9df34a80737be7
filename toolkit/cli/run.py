"""``embryo run``: one category-learning session in PsychoPy (also behind each study's run.py).

Exit status 0 when the session completed, 1 when it ended early (Escape: the trials done are
saved and ``--resume`` continues), 2 on bad input (one line on stderr: unknown config key,
missing or tampered stimulus set, reused participant id, existing data, no display...).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from toolkit.cli.usage import Parser, examples
from toolkit.progress import say

if TYPE_CHECKING:  # the experiment package loads only when a session runs
    from toolkit.experiment.hooks import Hooks

DESCRIPTION = (
    "Run one session of the category-learning experiment on the stimulus set STIMULI: "
    "instructions, training blocks with feedback, test blocks without, and an end screen. "
    "Each finished trial is written at once to DATA/<participant>_<expName>_<date>.csv (as "
    "PsychoPy names data files), every key press to ..._keys.csv, with a JSON sidecar. Escape "
    "ends the session (finished trials are kept); --resume continues it.")


def add_arguments(p: argparse.ArgumentParser, config: Path | None = None,
                  data: Path | None = None) -> None:
    """The options of a session (``config`` and ``data``: the defaults shown)."""
    from toolkit.experiment.responders import OBSERVERS
    from toolkit.experiment.session import DEFAULT_DATA

    p.add_argument("--participant",
                   help="participant id (letters, digits, -, _); asked by --dialog if not "
                        "given")
    p.add_argument("--stimuli", type=Path, required=True, metavar="DIR",
                   help="stimulus set folder (with manifest.json)")
    p.add_argument("--config", type=Path, default=config, metavar="PATH",
                   help=f"session settings (config.toml); default: "
                        f"{config if config else 'the built-in defaults'}")
    p.add_argument("--session", type=int, default=1, help="session number (default 1)")
    p.add_argument("--data", type=Path, default=data or DEFAULT_DATA, metavar="DIR",
                   help=f"data folder (default {data or DEFAULT_DATA})")
    p.add_argument("--simulate", choices=OBSERVERS, metavar="OBSERVER",
                   help=f"a simulated observer presses the keys: {', '.join(OBSERVERS)} "
                        "(runs headless under xvfb-run when there is no display)")
    p.add_argument("--resume", action="store_true",
                   help="continue this participant's incomplete session")
    p.add_argument("--seed", type=int, help="session seed (default: fresh, recorded)")
    p.add_argument("--dialog", action="store_true",
                   help="ask for the participant, session and the config's "
                        "experiment.fields in a start-up dialog (also experiment.dialog)")
    p.add_argument("--screenshots", type=Path, metavar="DIR",
                   help="save the back buffer at each image onset as PNG (for checking the "
                        "display; delays those onsets)")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a category-learning session in PsychoPy",
                       description=DESCRIPTION)
    p.epilog = examples(
        "embryo run --participant P01 --stimuli stimuli/sets/pilot",
        "embryo run --participant S01 --stimuli stimuli/sets/pilot --simulate bayes",
        "embryo run --participant P01 --stimuli stimuli/sets/pilot --resume")
    add_arguments(p)
    p.set_defaults(run=run, rerun=None)


def _argv(args: argparse.Namespace) -> list[str]:
    """The options of ``args`` again, to re-run the same session."""
    out = ["--stimuli", str(args.stimuli), "--session", str(args.session), "--data",
           str(args.data)]
    for name in ("participant", "config", "simulate", "seed", "screenshots"):
        if getattr(args, name) is not None:
            out += [f"--{name}", str(getattr(args, name))]
    for flag in ("resume", "dialog"):
        if getattr(args, flag):
            out.append(f"--{flag}")
    return out


def _who(args: argparse.Namespace) -> tuple[str, int, dict[str, str]] | None:
    """The participant, session and dialog fields: from the start-up dialog when asked for
    (``None`` if it is cancelled), else from the command line."""
    from toolkit.errors import InputError
    from toolkit.experiment.config import Config, load_config

    cfg = load_config(args.config) if args.config is not None else Config()
    if not (args.dialog or cfg.experiment.dialog):
        if args.participant is None:
            raise InputError("--participant is required (or --dialog to ask for it)")
        return args.participant, args.session, {}
    from toolkit.experiment.dialog import ask

    answers = ask(cfg.experiment.name, args.participant, args.session, cfg.experiment.fields)
    if answers is None:
        return None
    return answers.participant, answers.session, answers.info


def run(args: argparse.Namespace) -> int:
    from toolkit.experiment import run_session
    from toolkit.experiment.datafile import read_sidecar
    from toolkit.experiment.display import ensure_display

    prefix = args.rerun or [sys.executable, "-m", "toolkit.cli.main", "run"]
    ensure_display(args.simulate is not None, [*prefix, *_argv(args)])
    who = _who(args)
    if who is None:
        print("the start-up dialog was cancelled; nothing was written", file=sys.stderr)
        return 1
    participant, session, info = who
    path = run_session(participant, args.stimuli, config=args.config, session=session,
                       data=args.data, simulate=args.simulate, resume=args.resume,
                       seed=args.seed, screenshots=args.screenshots,
                       hooks=getattr(args, "hooks", None), info=info)
    record = read_sidecar(path.with_suffix(".json"))
    trials, part = record["trials_on_disk"], record["parts"][-1]
    timing = part.get("timing") or {}
    if timing:
        say(f"frames: {timing['intervals'] + 1} at {timing['refresh_hz']:.2f} Hz "
            f"({timing['pacing']}), {timing['dropped_frames']} dropped; image frames: "
            f"{timing['stimulus_frames']}, {timing['stimulus_dropped_frames']} dropped; "
            f"frame work median {timing['work_ms']['median']} ms, max "
            f"{timing['work_ms']['max']} ms", sys.stderr)
    if record["completed"]:
        say(f"{path}: {trials} trials; session complete")
        return 0
    print(f"{path}: {trials} trials saved; the session ended early ({part['ended_by']}); "
          "continue it with --resume", file=sys.stderr)
    return 1


def main(argv: Sequence[str] | None = None, *, prog: str, config: Path | None = None,
         data: Path | None = None, rerun: Sequence[str] | None = None,
         hooks: Hooks | None = None) -> int:
    """A study's own ``run.py``: the options of ``embryo run`` with that study's defaults.

    ``rerun`` is the command that starts the script again (to re-run it under xvfb-run);
    ``hooks`` are called at each image onset, offset and response
    (:mod:`toolkit.experiment.hooks`).
    """
    p = Parser(prog=prog, description=DESCRIPTION, epilog=examples(
        f"{prog} --participant P01 --stimuli stimuli/sets/pilot",
        f"{prog} --participant S01 --stimuli stimuli/sets/pilot --simulate bayes",
        f"{prog} --participant P01 --stimuli stimuli/sets/pilot --resume"))
    add_arguments(p, config=config, data=data)
    args = p.parse_args(argv)
    args.rerun = list(rerun) if rerun else None
    args.hooks = hooks
    from toolkit.cli.main import guarded

    return guarded(prog, lambda: run(args))
