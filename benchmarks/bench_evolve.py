"""Specimens per second for a generation without division, from a 5,000-cell parent.

A child of a no-division generation mutates its parent's genotype and grows 10 cycles on the
parent's mesh (keeping every vertex's correspondence). This times one such generation of
children of the default embryo (5,506 cells), with 1 and 2 worker processes. No public
implementation of virtual phylogenesis exists to compare with; the reference beside it is
the same children grown with division allowed (what a division generation's trunk costs), so
the ratio says what keeping correspondence costs or saves.

Run: ``.venv/bin/python benchmarks/bench_evolve.py [--children N]``
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

from toolkit.morphogenesis import grow
from toolkit.phylogenesis.lineage import Birth, give_birth
from toolkit.phylogenesis.mutation import Mutation

CYCLES = 10


def with_division(birth: Birth) -> int:
    """The same child grown with division allowed; returns its cell count."""
    embryo = grow(birth.genotype, cycles=birth.cycles, rng=birth.index, start=birth.mesh,
                  material=birth.material)
    return embryo.cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--children", type=int, default=12)
    args = parser.parse_args()
    parent = grow(rng=0)
    births = [Birth(id=f"G2-{i}", generation=2, parent="G1-0", founder="G1-0",
                    mesh=parent.mesh, material=parent.material, genotype=parent.genotype,
                    cycles=CYCLES, seed=0, index=i, mutation=Mutation())
              for i in range(args.children)]
    rates = {}
    context = multiprocessing.get_context("spawn")
    for jobs in (1, 2):
        # A pool that is already running: worker start-up is paid once per generation by
        # `embryo evolve`, not per specimen.
        with ProcessPoolExecutor(jobs, mp_context=context) as pool:
            list(pool.map(give_birth, births[:jobs]))
            start = time.perf_counter()
            children = list(pool.map(give_birth, births))
            rates[jobs] = len(children) / (time.perf_counter() - start)
    assert all(c.mesh.corresponds(children[0].mesh) for c in children)
    start = time.perf_counter()
    cells = [with_division(b) for b in births[: max(2, args.children // 3)]]
    divided = len(cells) / (time.perf_counter() - start)
    print(f"parent: {parent.cells} cells; {args.children} children x {CYCLES} cycles, "
          "no division")
    print(f"1 process   {rates[1]:6.2f} specimens/s")
    print(f"2 processes {rates[2]:6.2f} specimens/s")
    print(f"reference, with division (1 process): {divided:6.2f} specimens/s "
          f"(children reach {min(cells)}-{max(cells)} cells)")
    print(f"ratio no-division/with-division (1 process) = {rates[1] / divided:.2f}")


if __name__ == "__main__":
    main()
