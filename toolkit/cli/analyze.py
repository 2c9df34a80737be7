"""``embryo analyze``: each subject's Bayesian prediction against their choices; a report."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze", help="compare each subject's choices with the ideal observer; HTML report",
        description="For each participant in DATA_DIR: p(F|C) of every fragment counted "
                    "exactly over the training images that participant saw, each test choice "
                    "predicted by Bayes' rule, and the prediction compared with the choice "
                    "(agreement, kappa, a softmax-with-lapse fit, baselines). Writes "
                    "REPORT_DIR/index.html with figures and CSV tables.")
    p.epilog = examples(
        "embryo analyze --data experiments/category_learning/data --stimuli stimuli/sets/pilot "
        "--fragments fragments/ --out report/",
        "embryo analyze --data experiments/category_learning/data --stimuli stimuli/sets/pilot "
        "--fragments fragments/ --priors flat --out report-flat/")
    p.add_argument("--data", type=Path, required=True, metavar="DATA_DIR",
                   help="the experiment's data folder")
    p.add_argument("--stimuli", type=Path, required=True, metavar="STIMULI",
                   help="the stimulus set the data were recorded with")
    p.add_argument("--fragments", type=Path, required=True, metavar="FRAGMENTS",
                   help="selection.json from `embryo fragments select` (or its folder)")
    p.add_argument("--out", type=Path, required=True, metavar="REPORT_DIR")
    p.add_argument("--priors", choices=("exposure", "flat"), default="exposure",
                   help="category priors: exposure frequencies (default) or flat")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="add-alpha smoothing of p(F|C) (default 0, as in the paper)")
    p.add_argument("--incomplete", action="store_true",
                   help="include what sessions that did not finish have (default: leave "
                        "them out, naming each)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.errors import InputError
    from toolkit.inference.informativeness import load_selection
    from toolkit.inference.study import analyze_study
    from toolkit.stimset.manifest import load_set, require_intact

    if not args.alpha >= 0:
        raise InputError(f"--alpha {args.alpha}; expected 0 or more")
    stimset = load_set(args.stimuli)
    require_intact(stimset)
    selection = load_selection(args.fragments)
    recorded = selection.meta.get("stimulus_set", {}).get("sha256")
    if recorded not in (None, stimset.sha256):
        raise InputError(f"{args.fragments} was selected from another stimulus set (manifest "
                         f"sha256 {recorded[:12]}..., expected {stimset.sha256[:12]}...)")
    from toolkit.io import folder_out, staged

    folder_out(args.out)
    kept = args.out / "feature-cache"  # a cache from an earlier run: reused, not an output
    with staged(args.out, inputs=[args.fragments]) as stage:
        path = analyze_study(args.data, stimset, selection, stage, args.priors, args.alpha,
                             cache=kept if kept.is_dir() else None,
                             incomplete=args.incomplete)
    say(f"report: {args.out / path.relative_to(stage)}")
    return 0
