"""How fast does a default embryo grow? (one core)

Prints the median wall time to grow the default 40-cycle embryo (which has at least 5,000
cells), microseconds per cell per cycle, and the ratio to the goal (0.2 s). No public
implementation of virtual morphogenesis exists to compare with, so the reference run side by
side is the closest standard mesh workload: trimesh's Laplacian smoothing of the same final
mesh, one pass per cycle, timed the same way and reported in the same unit.

Run: ``.venv/bin/python benchmarks/bench_grow.py [--repeats N]``
"""

from __future__ import annotations

import os

# One core, one thread: set before numpy loads its BLAS.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from toolkit.morphogenesis import DEFAULT_CYCLES, grow  # noqa: E402
from toolkit.morphogenesis.grow import develop  # noqa: E402
from toolkit.morphogenesis.tissue import Tissue  # noqa: E402
from toolkit.morphogenesis.topology import Topology  # noqa: E402

GOAL_SECONDS = 0.2


def cell_cycles(rng: int) -> int:
    """Sum over cycles of the cells alive in that cycle (the work the growth loop does)."""
    from toolkit.mesh import icosahedron
    from toolkit.morphogenesis import Genotype

    g = Genotype()
    gen = np.random.default_rng(rng)
    tissue = Tissue.from_mesh(icosahedron(), len(g.species))
    topology = Topology.of(tissue.faces, len(tissue.vertices))
    total = 0
    for _ in range(DEFAULT_CYCLES):
        total += len(tissue.faces)
        tissue, topology = develop(tissue, topology, g, gen)
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args()

    grow(rng=0)  # warm caches and imports
    times = []
    embryo = None
    for _ in range(args.repeats):
        start = time.perf_counter()
        embryo = grow(rng=0)
        times.append(time.perf_counter() - start)
    assert embryo is not None
    median = statistics.median(times)
    work = cell_cycles(0)
    ours_us = median / work * 1e6

    tm = embryo.mesh.to_trimesh()
    peer = []
    for _ in range(args.repeats):
        copy = tm.copy()
        start = time.perf_counter()
        trimesh.smoothing.filter_laplacian(copy, iterations=DEFAULT_CYCLES)
        peer.append(time.perf_counter() - start)
    peer_median = statistics.median(peer)
    peer_us = peer_median / (len(tm.faces) * DEFAULT_CYCLES) * 1e6

    print(f"default embryo: {embryo.cells} cells, {DEFAULT_CYCLES} cycles, "
          f"{args.repeats} runs on one core")
    print(f"grow median        {median:8.3f} s   (min {min(times):.3f}, max {max(times):.3f})")
    print(f"per cell per cycle {ours_us:8.2f} us  ({work} cell-cycles)")
    print(f"goal               {GOAL_SECONDS:8.3f} s   "
          f"ratio grow/goal = {median / GOAL_SECONDS:.2f}")
    print(f"peer: trimesh filter_laplacian, {DEFAULT_CYCLES} passes over the final mesh: "
          f"{peer_median:.3f} s, {peer_us:.2f} us per cell per pass")
    print(f"ratio ours/peer per cell per cycle = {ours_us / peer_us:.2f}")


if __name__ == "__main__":
    main()
