"""``embryo export bids``: the sessions of a data folder as a BIDS behavioural dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export the sessions for sharing (BIDS)",
                       description="Write the sessions of a data folder in a standard layout "
                                   "for sharing.")
    p.epilog = examples("embryo export bids experiments/category_learning/data --out bids/")
    inner = p.add_subparsers(dest="action", metavar="FORMAT", required=True)
    b = inner.add_parser(
        "bids", help="a BIDS behavioural dataset",
        description="Write DATA's sessions as a BIDS behavioural dataset in OUT (new or "
                    "empty): one events file per session (one row per trial) with a JSON "
                    "sidecar describing its columns, participants.tsv, "
                    "dataset_description.json, and under stimuli/ the stimulus set's "
                    "manifest and every image shown. Checked first as `embryo analyze` "
                    "checks (the set's manifest, every image's sha256).")
    b.epilog = examples(
        "embryo export bids experiments/category_learning/data --out bids/",
        "embryo export bids data/ --stimuli stimuli/sets/pilot --out bids/ --incomplete")
    b.add_argument("data", type=Path, metavar="DATA", help="the experiment's data folder")
    b.add_argument("--out", type=Path, required=True, metavar="OUT",
                   help="the dataset folder (new, or empty)")
    b.add_argument("--stimuli", type=Path, metavar="DIR",
                   help="the stimulus set (default: the one the sessions recorded)")
    b.add_argument("--incomplete", action="store_true",
                   help="include what sessions that did not finish have (default: leave "
                        "them out, naming each)")
    b.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from toolkit.errors import InputError
    from toolkit.experiment.bids import export_bids
    from toolkit.experiment.datafile import sidecars
    from toolkit.io import folder_out, staged
    from toolkit.stimset.manifest import load_set, require_intact

    if not args.data.is_dir():
        raise InputError(f"data folder not found: {args.data}")
    stimuli = args.stimuli
    if stimuli is None:
        roots = {str(r.get("stimulus_set", {}).get("root")) for _, r in sidecars(args.data)}
        if len(roots) != 1:
            raise InputError(f"{args.data}: its sessions name {len(roots)} stimulus sets; "
                             "expected one (give it with --stimuli)")
        stimuli = Path(roots.pop())
        if not stimuli.is_dir():
            raise InputError(f"the stimulus set the sessions recorded, {stimuli}, is not "
                             "there; give its copy with --stimuli")
    stimset = load_set(stimuli)
    require_intact(stimset)
    out = folder_out(args.out)
    if out.exists() and any(out.iterdir()):
        raise InputError(f"--out {out} is not empty; expected a new or empty folder for the "
                         "dataset")
    with staged(out, inputs=[args.data]) as stage:
        left_out = export_bids(args.data, stimset, stage, incomplete=args.incomplete)
    for line in left_out:
        print(f"embryo export: {line}", file=sys.stderr)
    say(f"BIDS dataset: {out}")
    return 0
