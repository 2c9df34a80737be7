"""``embryo demo``: the main job, end to end, on the built-in demo (``make run``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    from toolkit.demo import DEMO_CONFIG, DEMO_RECIPE

    p = sub.add_parser(
        "demo", help="the whole pipeline on the demo: stimuli, participants, analysis, report",
        description="Build the demo stimulus set, write counterbalanced assignments, select "
                    "informative fragments, run simulated participants through the real "
                    "PsychoPy task (each on its own virtual screen), analyse them and write "
                    "the HTML report. A rerun reuses everything already finished.")

    p.epilog = examples(

        "embryo demo --out out/demo",

        "embryo -q demo --out out/demo-4 --participants 4 --parallel 2")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    p.add_argument("--recipe", type=Path, default=DEMO_RECIPE, help="stimulus-set recipe")
    p.add_argument("--config", type=Path, default=DEMO_CONFIG, help="session settings")
    p.add_argument("--participants", type=int, default=8, help="simulated participants (8)")
    p.add_argument("--parallel", type=int, default=4, help="sessions at once (4)")
    p.add_argument("--seed", type=int, default=1, help="seed of the participants")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.demo import run_demo

    report = run_demo(args.out, args.recipe, args.config, args.participants, args.parallel,
                      args.seed)
    say(f"report: {report.resolve()}")
    return 0
