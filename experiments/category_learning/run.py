"""The category-learning experiment of this study: one participant, one session.

    python experiments/category_learning/run.py --participant P01 --stimuli DIR

Settings come from ``config.toml`` beside this script (or ``--config``); data go to
``data/`` beside it (or ``--data``). Everything else is :mod:`toolkit.experiment` (see
README.md here, or ``--help``): this script only supplies the study's defaults.
"""

import sys
from pathlib import Path

from toolkit.cli.run import main

HERE = Path(__file__).resolve().parent

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:], prog="run.py", config=HERE / "config.toml", data=HERE / "data",
                  rerun=[sys.executable, str(Path(__file__).resolve())]))
