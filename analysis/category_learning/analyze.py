"""The analysis of the category-learning study: each subject's Bayesian prediction against
their choices (the paper's Protocol 6), over the experiment's own data.

    python analysis/category_learning/analyze.py --stimuli stimuli/sets/NAME

Defaults: data from ``experiments/category_learning/data``, fragments from
``analysis/category_learning/fragments`` (selected there from the set's training images on
first use), report into ``analysis/category_learning/results`` (gitignored). Everything else
is ``embryo analyze`` (see ``--help``).
"""

import sys
from pathlib import Path

from toolkit.cli.main import main

HERE = Path(__file__).resolve().parent
STUDY = HERE.parents[1] / "experiments" / "category_learning"


def with_defaults(argv: list[str]) -> list[str]:
    """``embryo analyze`` options: the study's folders unless given."""
    defaults = {"--data": STUDY / "data", "--fragments": HERE / "fragments",
                "--out": HERE / "results"}
    out = list(argv)
    for option, value in defaults.items():
        if option not in out:
            out += [option, str(value)]
    return out


if __name__ == "__main__":
    argv = with_defaults(sys.argv[1:])
    fragments = Path(argv[argv.index("--fragments") + 1])
    if "--stimuli" in argv and not (fragments / "selection.json").exists() \
            and fragments.suffix != ".json":
        status = main(["fragments", "select", argv[argv.index("--stimuli") + 1],
                       "--out", str(fragments)])
        if status:
            sys.exit(status)
    sys.exit(main(["analyze", *argv]))
