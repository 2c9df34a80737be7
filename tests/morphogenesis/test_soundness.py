"""Sound at any length of growth: a property test over genotypes from the whole gene ranges.

Every embryo must come out closed, consistently wound, genus 0, free of slivers and of
self-intersections (issue 14), by construction: every move of the growth cycle is held back
where it would cross the surface (:mod:`toolkit.morphogenesis.crossings`), collapses and
swaps that would cross are not made, and the grown surface is tidied of slivers
(:func:`toolkit.morphogenesis.division.tidy`).

Hypothesis picks the seeds; each seed draws every gene uniformly over its whole declared
range, read from the genotype's own field metadata (so a new gene is drawn as soon as it is
declared), and switches each process on or off, with two exceptions: a source keeps its
species (the body plan), and the cell budget ``most_cells`` is drawn up to its default only,
since beyond it an embryo costs more time than CI has (it bounds the cost, not the
soundness). Hypothesis's own draws of whole genotypes cluster: two thirds of its first
hundred were one twenty-cell embryo that never divides. The embryos are grown two at a time.

CI grows the first 100 draws at 60 cycles and the first 20 at 120 (about 3 and 1.5 minutes
of CPU on 2 cores); the first 40 at 120 were all sound on 2026-12-19 too. Run them with
``_grow_all(40, 120)``.
"""

from __future__ import annotations

import time
import typing
from dataclasses import fields, replace

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from toolkit.meshcheck import check
from toolkit.morphogenesis import Genotype, Source, grow
from toolkit.morphogenesis.genotype import GROUPS, Division, Species
from toolkit.parallel import map_processes

MOST_CELLS = (2000, Division().most_cells)
"""Range the cell budget is drawn from (see the module's docstring)."""

def _unit(rng: np.random.Generator) -> tuple[float, float, float]:
    d = rng.normal(size=3)
    return (float(d[0]), float(d[1]), float(d[2]))


def _gene(group: type, name: str, species: int, rng: np.random.Generator) -> typing.Any:
    """One gene of ``group``, drawn uniformly over its whole range."""
    f = next(f for f in fields(group) if f.name == name)
    kind = typing.get_type_hints(group)[name]
    if kind is bool:
        return bool(rng.random() < 0.5)
    if name in ("morphogen", "species"):
        return int(rng.integers(species))
    if name == "most_cells":
        return int(rng.integers(MOST_CELLS[0], MOST_CELLS[1] + 1))
    if "range" not in f.metadata:
        return _unit(rng)  # a direction
    lo, hi = f.metadata["range"]
    return int(rng.integers(lo, hi + 1)) if kind is int else float(rng.uniform(lo, hi))


def genotype_from(seed: int) -> Genotype:
    """A genotype with every gene drawn from ``seed`` (see the module's docstring)."""
    rng = np.random.default_rng(seed)
    base = Genotype()
    count = len(base.species)
    species = tuple(Species(**{name: _gene(Species, name, count, rng)
                               for name in ("diffusion", "decay")}) for _ in base.species)
    sources = tuple(Source(s.species, _unit(rng), _gene(Source, "strength", count, rng),
                           _gene(Source, "width", count, rng)) for s in base.sources)
    groups = {}
    for group in GROUPS:
        genes = getattr(base, group)
        groups[group] = replace(genes, **{f.name: _gene(type(genes), f.name, count, rng)
                                          for f in fields(genes)})
    return base.with_(species=species, sources=sources, **groups)


def drawn(count: int) -> list[int]:
    """``count`` distinct seeds as Hypothesis picks them, the same every run."""
    found: dict[int, None] = {}

    @settings(max_examples=4 * count, deadline=None, derandomize=True, database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(st.integers(0, 2**32 - 1))
    def collect(seed: int) -> None:
        found[seed] = None

    collect()
    return list(found)[:count]


def grown(item: tuple[int, int]) -> dict[str, typing.Any]:
    """Grow the embryo of one drawn seed and check it (in a worker process)."""
    seed, cycles = item
    genotype = genotype_from(seed)
    start = time.perf_counter()
    embryo = grow(genotype, cycles=cycles, rng=seed)
    return {"problems": check(embryo.mesh).problems(), "cells": embryo.cells,
            "seconds": time.perf_counter() - start, "genotype": genotype.to_json(),
            "seed": seed}


def _grow_all(count: int, cycles: int) -> list[dict[str, typing.Any]]:
    items = [(seed, cycles) for seed in drawn(count)]
    assert len(items) == count
    results = map_processes(grown, items, jobs=2, label=f"{cycles} cycles")
    unsound = [r for r in results if r["problems"]]
    assert not unsound, [(r["problems"], r["seed"], r["genotype"]) for r in unsound]
    return results


def test_every_genotype_grows_sound_at_60_cycles():
    results = _grow_all(100, 60)
    # The draws reach the corners of the ranges: tiny embryos and ones at their cell budget.
    cells = np.array([r["cells"] for r in results])
    assert cells.min() < 500 and cells.max() > 10_000


def test_every_genotype_grows_sound_at_120_cycles():
    results = _grow_all(20, 120)
    assert max(r["cells"] for r in results) > 5_000
