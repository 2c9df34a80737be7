"""``embryo verify``: recompute every hash of a stimulus set; name what is missing or changed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify", help="check a stimulus set's files against its manifest",
        description="Recompute the sha256 of every file in DIR's manifest. Exit 0 when all "
                    "match; exit 1 naming every missing or changed file.")
    p.epilog = examples(
        "embryo verify stimuli/sets/pilot")
    p.add_argument("folder", type=Path, metavar="DIR")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.stimset.manifest import load_set, verify

    stimset = load_set(args.folder)
    problems = verify(stimset)
    for line in problems:
        print(f"{args.folder}: {line}", file=sys.stderr)
    if problems:
        print(f"embryo verify: {len(problems)} of {len(stimset.files)} files do not match "
              "the manifest", file=sys.stderr)
        return 1
    say(f"{args.folder}: all {len(stimset.files)} files match the manifest "
        f"(sha256 {stimset.sha256[:12]})")
    return 0
