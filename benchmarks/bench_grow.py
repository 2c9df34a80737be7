"""How fast does an embryo grow? (one core)

Two goals (the morphogenesis issue): the default 40-cycle embryo (about 5,500 cells) in at most
0.2 s, and an 80-cycle embryo of at least 20,000 cells in at most 2 s. The 80-cycle embryo is
the default genotype grown for 80 cycles (40,000 cells, its cell budget: more than the goal
asks). Each is grown several times; the median wall time is printed, with microseconds per
cell per cycle (the time over the sum, over cycles, of the cells alive in that cycle) and the
ratio to its goal.

No public implementation of virtual morphogenesis exists to compare with, so the peer run side
by side is the closest standard mesh workload: trimesh's Laplacian smoothing of the same final
mesh, one pass per cycle, timed the same way and reported in the same unit. The two take
turns, a growth then a smoothing, and the ratio is the median of the rounds' ratios: on a
shared machine the seconds drift with the neighbours' load, the ratio much less.

The compiled kernels (:mod:`toolkit.morphogenesis.kernels`) cost a fresh process time before
its first embryo: loading them from numba's disk cache (every run after the first), or
compiling them (the first run, or after the cache is cleared). Both are measured in fresh
processes and printed apart from the growth times, which are taken once the kernels are in.

Run: ``.venv/bin/python benchmarks/bench_grow.py [--repeats N] [--repeats-80 N] [--skip-80]``
"""

from __future__ import annotations

import os

# One core, one thread: set before numpy loads its BLAS.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[var] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

import argparse  # noqa: E402
import gc  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import trimesh  # noqa: E402

from toolkit.morphogenesis import DEFAULT_CYCLES, Embryo, grow  # noqa: E402

GOALS = {DEFAULT_CYCLES: (0.2, 0), 80: (2.0, 20_000)}
"""Cycles: (most seconds, fewest cells at the end)."""

FIRST_EMBRYO = """
import time
start = time.perf_counter()
from toolkit.morphogenesis import grow
grow(rng=0, cycles=2)
print(time.perf_counter() - start)
"""


def fresh_process_seconds(cache_dir: str | None) -> float:
    """Seconds a fresh process takes to import the toolkit and grow a 2-cycle embryo: with
    numba's cache in ``cache_dir`` (a new, empty folder forces every kernel to compile), or
    the kernels' own cache when None."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", FIRST_EMBRYO], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def cell_cycles(cycles: int) -> tuple[Embryo, int]:
    """The embryo grown for ``cycles``, and its cell-cycles."""
    alive = []

    def count(cycle: int, tissue: object) -> None:
        alive.append(len(tissue.faces))  # type: ignore[attr-defined]

    embryo = grow(rng=0, cycles=cycles, on_cycle=count)
    # Cells alive in cycle c: those the previous cycle left (20 on the icosahedron).
    return embryo, 20 + sum(alive[:-1])


def rounds(embryo: Embryo, cycles: int, repeats: int) -> tuple[list[float], list[float]]:
    """Wall times of ``repeats`` rounds, each one growth and then the peer's run: trimesh's
    Laplacian smoothing of ``embryo``, one pass per cycle. Taken in turn, so that both meet
    the same load (a shared machine's speed drifts by tens of percent within minutes). The
    garbage of each run is collected before the next is timed: the peer's mesh copies hold
    reference cycles, and collecting them inside its timing doubled it."""
    tm = embryo.mesh.to_trimesh()
    ours, peer = [], []
    for _ in range(repeats):
        gc.collect()
        start = time.perf_counter()
        grow(rng=0, cycles=cycles)
        ours.append(time.perf_counter() - start)
        copy = tm.copy()
        gc.collect()
        start = time.perf_counter()
        trimesh.smoothing.filter_laplacian(copy, iterations=cycles)
        peer.append(time.perf_counter() - start)
    return ours, peer


def report(cycles: int, repeats: int) -> None:
    goal, fewest = GOALS[cycles]
    embryo, work = cell_cycles(cycles)
    times, peer_times = rounds(embryo, cycles, repeats)
    median = statistics.median(times)
    ours_us = median / work * 1e6
    peer = statistics.median(peer_times)
    peer_us = peer / (embryo.cells * cycles) * 1e6
    # Per round, so that a slow spell slows both sides of the ratio.
    ratio = statistics.median((t / work) / (p / (embryo.cells * cycles))
                              for t, p in zip(times, peer_times, strict=True))
    size = f"{embryo.cells} cells" + (f" (goal: at least {fewest:,})" if fewest else "")
    print(f"{cycles}-cycle default embryo: {size}, {repeats} runs on one core")
    print(f"  grow median        {median:8.3f} s   (min {min(times):.3f}, max {max(times):.3f})")
    print(f"  per cell per cycle {ours_us:8.2f} us  ({work} cell-cycles)")
    print(f"  goal               {goal:8.3f} s   ratio grow/goal = {median / goal:.2f}")
    print(f"  peer: trimesh filter_laplacian, {cycles} passes over the final mesh, after each "
          f"growth: {peer:.3f} s, {peer_us:.2f} us per cell per pass")
    print(f"  ratio ours/peer per cell per cycle = {ratio:.2f} (median over the rounds)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11, help="runs of the 40-cycle embryo")
    parser.add_argument("--repeats-80", type=int, default=3, help="runs of the 80-cycle embryo")
    parser.add_argument("--skip-80", action="store_true", help="only the 40-cycle goal")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as empty:
        compiling = fresh_process_seconds(empty)
    cached = fresh_process_seconds(None)
    print("fresh process, import and a 2-cycle embryo (not in the times below):")
    print(f"  kernels compiled   {compiling:8.3f} s   (first run, or numba cache cleared)")
    print(f"  kernels from cache {cached:8.3f} s")

    grow(rng=0, cycles=2)  # kernels and imports in
    report(DEFAULT_CYCLES, args.repeats)
    if not args.skip_80:
        report(80, args.repeats_80)


if __name__ == "__main__":
    main()
