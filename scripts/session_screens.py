"""The screens a participant sees, as the README shows them: one simulated session's back
buffers (``embryo run --screenshots``), tiled into ``docs/images/session-screens.png``.

The session runs on a copy of a built stimulus set (the demo's, by default
``stimuli/sets/demo``: ``embryo demo`` or ``embryo build stimuli/recipes/demo.toml``) with the
study's ``config.toml``, at the window size given, under ``xvfb-run`` when there is no display.

Run: ``.venv/bin/python scripts/session_screens.py [--stimuli DIR] [--out PNG]``
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image

from toolkit.contactsheet import contact_sheet

REPO = Path(__file__).resolve().parents[1]
SCREENS = [("screen-instructions", "instructions"), ("onset-b01-t001", "image, key reminder"),
           ("feedback-correct", "feedback: correct"), ("feedback-incorrect", "feedback: wrong"),
           ("feedback-timeout", "feedback: too slow"), ("screen-block_break", "block break"),
           ("screen-test", "test instructions"), ("screen-end", "end")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stimuli", type=Path, default=REPO / "stimuli" / "sets" / "demo")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "images" /
                        "session-screens.png")
    parser.add_argument("--seed", type=int, default=4)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        shutil.copytree(args.stimuli, work / "set",
                        ignore=shutil.ignore_patterns("assignments"))
        config = work / "config.toml"
        # the study's settings, with a slow observer so that some answers come too late
        text = (REPO / "experiments" / "category_learning" / "config.toml").read_text()
        config.write_text(text.replace("rt_s = 0.6 ", "rt_s = 2.5 "))
        shots = work / "shots"
        command = [sys.executable, "-m", "toolkit.cli.main", "run", "--participant", "S01",
                   "--stimuli", str(work / "set"), "--config", str(config), "--data",
                   str(work / "data"), "--simulate", "random", "--seed", str(args.seed),
                   "--screenshots", str(shots)]
        subprocess.run(command, check=True)
        missing = [name for name, _ in SCREENS if not (shots / f"{name}.png").exists()]
        if missing:
            raise SystemExit(f"session_screens: the session showed no {missing}; try another "
                             "--seed")
        images = []
        for name, _ in SCREENS:
            with Image.open(shots / f"{name}.png") as img:
                images.append(img.convert("RGB").resize((img.width // 3, img.height // 3),
                                                        Image.Resampling.LANCZOS))
        sheet = contact_sheet(images, [label for _, label in SCREENS], columns=4,
                              title="What a participant sees (1280 x 1024 window, shown at 1/3)")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        sheet.save(args.out)
        print(args.out)


if __name__ == "__main__":
    main()
