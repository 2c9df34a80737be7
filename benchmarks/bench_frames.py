"""Frame work and trial-onset latency of the task's frame loop, against a plain PsychoPy loop.

Both loops run side by side in one PsychoPy window of 1280x1024 showing a 512x512 trial image
(a rendered embryo on a textured background, a PNG of a few hundred kB), trial after trial:
fixation, then the image for a fixed number of frames, with the keyboard polled every frame.

ours
    :class:`toolkit.experiment.task.Task`, exactly as a session uses it: every image decoded
    and made into an ``ImageStim`` before the first trial; ptb ``Keyboard`` polling; the
    session's frame bookkeeping.
peer
    The loop a plain PsychoPy script would write: at each onset ``visual.ImageStim(win,
    image=PATH)`` (the PNG is decoded and uploaded then), and ``stim.draw(); win.flip();
    event.getKeys()`` every frame.

Frame work is the time from one flip's return to the next swap's completion (drawing,
polling, bookkeeping and the swap); the trial-onset latency is that of the onset frame (from
the last fixation frame to the image's swap). Both loops are paced to 60 Hz by a software
clock when the display cannot sync (Xvfb), and their trials alternate, so both run under the
same load (other processes included); the pacing wait is not counted as work. Goal: median
frame work <= 5 ms, and no frame over the 16.7 ms budget.

Run: ``.venv/bin/python benchmarks/bench_frames.py [--trials N]`` (re-runs itself under
``xvfb-run`` when there is no display).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

BUDGET_MS = 1000.0 / 60.0
WINDOW = (1280, 1024)
IMAGE = 512

RENDER = """
import sys
from toolkit.rendering.renderer import render
from toolkit.rendering.scene import Scene
from toolkit.morphogenesis import grow
scene = Scene.from_dict({"width": 512, "height": 512, "material": {"kind": "marble"},
                         "background": {"kind": "noise"}})
render(grow(rng=1).mesh, scene).save(sys.argv[1], compress_level=6)
"""


def trial_image(folder: Path) -> Path:
    """A 512x512 rendered trial image (rendered in a child process: no EGL beside pyglet)."""
    path = folder / "embryo.png"
    subprocess.run([sys.executable, "-c", RENDER, str(path)], check=True)
    return path


def stats(values_s: list[float]) -> tuple[float, float, float, int]:
    ms = np.asarray(values_s) * 1000.0
    return (float(np.median(ms)), float(np.percentile(ms, 99)), float(ms.max()),
            int(np.sum(ms > BUDGET_MS)))


def ours(path: Path, frames: int) -> Any:
    """The task, open and preloaded; ``task.trial(n)`` runs trial ``n``."""
    from PIL import Image

    from toolkit.experiment.config import Config
    from toolkit.experiment.datafile import Log
    from toolkit.experiment.responders import KeyboardResponder
    from toolkit.experiment.task import Task

    seconds = frames / 60.0
    config = Config.from_dict({
        "window": {"size": list(WINDOW), "refresh_hz": 60.0},
        "stimulus": {"size": 0.0, "duration_s": seconds, "response_s": seconds,
                     "fixation_s": 0.25}})
    log = Log(Path(tempfile.mkdtemp()) / "bench.log")
    task = Task(config, {"K": "f", "L": "j"}, KeyboardResponder(), log)
    task.open()
    with Image.open(path) as img:
        task.preload({("set", path.name): img.convert("RGB")}, IMAGE)
    return task


def our_trial(task: Any, path: Path, n: int) -> None:
    task.clocks.rest()  # the peer's trial in between is not our frame
    task.trial({"source": "set", "image": path.name, "feedback": False, "block": 1,
                "trial": n, "phase": "test", "stimulus": "embryo", "category": "K"})


class Peer:
    """The plain PsychoPy loop, paced like the task when the display cannot sync."""

    def __init__(self, win: Any, path: Path, frames: int, paced: bool) -> None:
        from psychopy import visual

        self.win, self.path, self.frames, self.paced = win, path, frames, paced
        self.fixation = visual.TextStim(win, text="+", height=28, units="pix")
        self.work: list[float] = []
        self.onset: list[float] = []

    def trial(self) -> None:
        from psychopy import core, event, visual

        period, returned, base = 1.0 / 60.0, None, None

        def flip() -> None:
            nonlocal returned, base
            t = float(self.win.flip())
            if returned is not None:
                self.work.append(t - returned)
            if self.paced and base is None:
                base = t
            elif self.paced and base is not None:
                target = base + math.ceil((t - base) / period) * period
                while core.getTime() < target:
                    time.sleep(0.0002)
            returned = float(core.getTime())

        for _ in range(15):
            self.fixation.draw()
            flip()
            event.getKeys()
        stim = visual.ImageStim(self.win, image=str(self.path), units="pix")
        stim.draw()
        flip()
        self.onset.append(self.work[-1])
        for _ in range(self.frames - 1):
            stim.draw()
            flip()
            event.getKeys()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--frames", type=int, default=30, help="image frames per trial")
    args = parser.parse_args()
    from toolkit.experiment.display import ensure_display

    ensure_display(True, [sys.executable, str(Path(__file__).resolve()), *sys.argv[1:]])
    with tempfile.TemporaryDirectory() as tmp:
        path = trial_image(Path(tmp))
        kilobytes = path.stat().st_size // 1024
        task = ours(path, args.frames)
        peer = Peer(task.win, path, args.frames, task.pacing == "clock")
        for n in range(1, args.trials + 1):
            our_trial(task, path, n)
            peer.trial()
        mine = {"work": task.clocks.work, "onset": task.clocks.onset_work}
        theirs = {"work": peer.work, "onset": peer.onset}
        screen = task.screen()
        task.close()
    print(f"frame loop at {WINDOW[0]}x{WINDOW[1]}, {IMAGE}x{IMAGE} PNG "
          f"({kilobytes} kB), {args.trials} trials "
          f"x {args.frames} image frames + 15 fixation frames; pacing {task.pacing} at 60 Hz; "
          f"{screen['gl_renderer']}")
    print(f"{'':28s}{'median':>9s}{'p99':>9s}{'max':>9s}  frames over {BUDGET_MS:.1f} ms")
    rows = (("frame work, ours", mine["work"]), ("frame work, peer", theirs["work"]),
            ("onset latency, ours", mine["onset"]), ("onset latency, peer", theirs["onset"]))
    results = {}
    for label, values in rows:
        med, p99, top, over = results[label] = stats(values)
        print(f"{label + ' (ms)':28s}{med:9.2f}{p99:9.2f}{top:9.2f}  {over} of {len(values)}")
    work, onset = results["frame work, ours"], results["onset latency, ours"]
    ratio_work = results["frame work, peer"][0] / work[0]
    ratio_onset = results["onset latency, peer"][0] / onset[0]
    print(f"peer / ours: frame work median {ratio_work:.2f}x, onset latency median "
          f"{ratio_onset:.2f}x, onset latency max "
          f"{results['onset latency, peer'][2] / onset[2]:.2f}x")
    met = work[0] <= 5.0 and work[3] == 0
    print(f"goal (median <= 5 ms, no frame over {BUDGET_MS:.1f} ms): "
          f"{'met' if met else 'NOT met'}")


if __name__ == "__main__":
    main()
