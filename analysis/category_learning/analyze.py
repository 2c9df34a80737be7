"""The analysis of the category-learning study: each subject's Bayesian prediction against
their choices (the paper's Protocol 6), over the experiment's own data.

    python analysis/category_learning/analyze.py --stimuli stimuli/sets/NAME

Defaults: data from ``experiments/category_learning/data``, fragments from
``analysis/category_learning/fragments`` (selected there from the set's training images on
first use), report into ``analysis/category_learning/results`` (gitignored). Every other
option is ``embryo analyze``'s (see ``embryo analyze --help``).
"""

import argparse
import sys
from pathlib import Path

from toolkit.cli.main import main

HERE = Path(__file__).resolve().parent
STUDY = HERE.parents[1] / "experiments" / "category_learning"


def arguments(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """The study's folders (defaults unless given) and the other ``embryo analyze`` options."""
    p = argparse.ArgumentParser(prog="analyze.py", description=__doc__.splitlines()[0])
    p.add_argument("--stimuli", type=Path, required=True)
    p.add_argument("--data", type=Path, default=STUDY / "data")
    p.add_argument("--fragments", type=Path, default=HERE / "fragments")
    p.add_argument("--out", type=Path, default=HERE / "results")
    return p.parse_known_args(argv)


if __name__ == "__main__":
    args, rest = arguments(sys.argv[1:])
    if args.fragments.suffix != ".json" and not (args.fragments / "selection.json").exists():
        status = main(["fragments", "select", str(args.stimuli), "--out", str(args.fragments)])
        if status:
            sys.exit(status)
    sys.exit(main(["analyze", "--stimuli", str(args.stimuli), "--data", str(args.data),
                   "--fragments", str(args.fragments), "--out", str(args.out), *rest]))
