"""Fragment scores: the toolkit's batched FFT ``ncc_max`` against a ``cv2.matchTemplate`` loop.

Makes ``--images`` (default 1,000) smooth random 512x512 float32 images (Gaussian-filtered
noise scaled to [0, 1], seeded) and ``--fragments`` (default 20) 40x40 fragments cut from
them, and scores every image against every fragment both ways, side by side in one run:

- the toolkit: :func:`toolkit.inference.fragments.ncc_max` (each image transformed once,
  multiplied by every fragment's spectrum, integral-image denominators);
- OpenCV: for each pair, ``np.abs(cv2.matchTemplate(image, fragment, TM_CCOEFF_NORMED)).max()``.

Images are made and scored in batches of 50, the contenders taking turns on each batch, so
drift in the machine's speed is shared evenly. It runs once with one thread each (the fair
comparison: ``cv2.setNumThreads(1)``, ``workers=1``) and once with every core each (OpenCV's
default thread pool, ``workers=None``), and prints pairs per second, the ratio toolkit / OpenCV
(goal >= 2) and the largest difference between the two (must be <= 1e-4).

Run: ``.venv/bin/python benchmarks/bench_fragments.py [--images N] [--fragments K]``
(needs OpenCV: ``.venv/bin/pip install opencv-python-headless``)
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter

from toolkit.inference.fragments import Fragment, ncc_max

SIZE, FRAGMENT, BATCH = 512, 40, 50


def images(start: int, count: int, seed: int = 0) -> list[np.ndarray]:
    """Images ``start`` .. ``start + count - 1`` of the seeded sequence."""
    out = []
    for i in range(start, start + count):
        rng = np.random.default_rng([seed, i])
        x = gaussian_filter(rng.random((SIZE, SIZE), dtype=np.float32), 3.0)
        out.append(((x - x.min()) / (x.max() - x.min())).astype(np.float32))
    return out


def opencv_loop(cv2: Any, batch: list[np.ndarray], templates: list[np.ndarray]) -> np.ndarray:
    """The peer: one ``matchTemplate`` per pair, the maximum of its absolute values."""
    out = np.empty((len(batch), len(templates)))
    for i, im in enumerate(batch):
        for j, t in enumerate(templates):
            out[i, j] = np.abs(cv2.matchTemplate(im, t, cv2.TM_CCOEFF_NORMED)).max()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=1000)
    parser.add_argument("--fragments", type=int, default=20)
    args = parser.parse_args()
    import cv2

    cores = len(os.sched_getaffinity(0))
    rng = np.random.default_rng(1)
    sources = images(0, 4)
    frags = [Fragment.cut(sources[i % 4], tuple(rng.integers(0, SIZE - FRAGMENT, 2)), FRAGMENT,
                          f"image{i % 4}") for i in range(args.fragments)]
    templates = [f.pixels for f in frags]
    print(f"{args.images} images of {SIZE}x{SIZE} float32 x {args.fragments} fragments of "
          f"{FRAGMENT}x{FRAGMENT} = {args.images * args.fragments} pairs; {cores} cores; "
          f"OpenCV {cv2.__version__}")
    settings: list[tuple[str, int, int | None]] = [("same threads", 1, 1)]
    if cores > 1:
        settings.append(("all cores", cores, None))
    totals = {name: [0.0, 0.0] for name, _, _ in settings}
    worst = 0.0
    ncc_max(sources[:1], frags[:1])  # warm the FFT plan caches
    for start in range(0, args.images, BATCH):
        batch = images(start, min(BATCH, args.images - start))
        for name, cv_threads, workers in settings:
            cv2.setNumThreads(cv_threads)
            t0 = time.perf_counter()
            ours = ncc_max(batch, frags, workers=workers)
            t1 = time.perf_counter()
            theirs = opencv_loop(cv2, batch, templates)
            t2 = time.perf_counter()
            totals[name][0] += t1 - t0
            totals[name][1] += t2 - t1
            worst = max(worst, float(np.abs(ours - theirs).max()))
    pairs = args.images * args.fragments
    for name, cv_threads, workers in settings:
        cv2.setNumThreads(cv_threads)
        used = cv2.getNumThreads()
        ours_s, theirs_s = totals[name]
        ours_threads = 1 if workers == 1 else cores
        print(f"{name:13} toolkit ncc_max (scipy.fft, {ours_threads} thread(s)): "
              f"{pairs / ours_s:8.1f} pairs/s ({ours_s:6.1f} s)   "
              f"cv2.matchTemplate loop (cv2.getNumThreads() = {used}): "
              f"{pairs / theirs_s:8.1f} pairs/s ({theirs_s:6.1f} s)   "
              f"ratio {theirs_s / ours_s:4.2f}x (goal >= 2)")
    print(f"max |toolkit - OpenCV| over all {pairs} scores: {worst:.2e} (must be <= 1e-4)")
    if worst > 1e-4:
        raise SystemExit("the toolkit and OpenCV disagree")


if __name__ == "__main__":
    main()
