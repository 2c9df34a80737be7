"""Growing a digital embryo: the growth cycle that ties the processes together.

One cycle, in order: morphogens are secreted, diffuse and decay; cells divide; doomed cells
die; cells move; cells grow; the tissue relaxes. Each process can be switched off in the
genotype. With division off (and death off) the cell count and the faces array never change,
so every descendant of one mesh corresponds to it vertex for vertex.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toolkit.mesh import Mesh, icosahedron
from toolkit.morphogenesis import (
    death,
    division,
    mechanics,
    morphogens,
    polarity,
    weathering,
)
from toolkit.morphogenesis.genotype import Genotype
from toolkit.morphogenesis.tissue import Tissue
from toolkit.morphogenesis.topology import Topology

DEFAULT_CYCLES = 40
"""Growth cycles per embryo, as in the paper's Figure 1."""

FINAL_RELAXATION = 10
"""Relaxation steps after the last cycle, so the embryo leaves the simulation at rest."""

ORIENTED_STEP = 1.5
"""Largest displacement of the oriented processes in one cycle, in cell sizes. A region moving
along its axis moves as a whole (its cells are not pushed through each other), so it may go
further than an isotropic push (:data:`~toolkit.morphogenesis.mechanics.MAX_STEP`)."""

SMALLEST = 0.5
"""Least size of an embryo, as a share of its ancestor's (radius of the sphere of equal
volume): death and erosion may shrink it that far, and the whole body is scaled back to it
if they would shrink it further (its form unchanged), so an embryo never dies or weathers
away to nothing."""

RELAXATION_WITHOUT_DIVISION = 10
"""Relaxation steps per cycle (at least) when cells cannot divide: tissue that cannot add or
rearrange cells must even them out by moving them, or growth squeezes them into slivers."""


@dataclass(frozen=True)
class Embryo:
    """A grown embryo: its mesh and what it grew from.

    Attributes
    ----------
    mesh : Mesh
        The surface; its triangles are the cells.
    genotype : Genotype
        The genes it grew under.
    cycles : int
        Growth cycles run.
    concentration : (m, s) float64
        Morphogen concentration in each cell at the end.
    material : (n, 3) float64
        Where each vertex's tissue sat on the ancestor (unit directions).
    """

    mesh: Mesh
    genotype: Genotype
    cycles: int
    concentration: np.ndarray = field(repr=False)
    material: np.ndarray = field(repr=False)

    @property
    def cells(self) -> int:
        return len(self.mesh.faces)

    def summary(self) -> dict[str, Any]:
        """JSON-ready description: genotype, cycles, size and the mesh checks."""
        from toolkit.meshcheck import check

        return {
            "genotype": self.genotype.to_dict(),
            "cycles": self.cycles,
            "cells": self.cells,
            "vertices": len(self.mesh.vertices),
            "volume": round(self.mesh.volume, 9),
            "area": round(self.mesh.area, 9),
            "checks": check(self.mesh).to_dict(),
        }


def grow(genotype: Genotype | None = None, *, cycles: int = DEFAULT_CYCLES, rng: Any = None,
         start: Mesh | None = None, material: np.ndarray | None = None,
         on_cycle: Callable[[int, Tissue], None] | None = None) -> Embryo:
    """Grow an embryo from an icosahedron (or from ``start``) under ``genotype``.

    Parameters
    ----------
    genotype : Genotype, optional
        The genes; the default genotype when omitted.
    cycles : int
        Number of growth cycles.
    rng : int, numpy.random.Generator or None
        Randomness of development (the jitter of division sizes); anything
        :func:`numpy.random.default_rng` accepts.
    start : Mesh, optional
        Closed, outward-wound triangle mesh to grow from instead of the unit icosahedron.
    material : (n, 3) float64, optional
        Material directions of ``start``'s vertices (an inherited embryo keeps its own);
        by default, directions from ``start``'s centroid.
    on_cycle : callable, optional
        Called as ``on_cycle(cycle, tissue)`` after every cycle (for progress and studies).

    Returns
    -------
    Embryo
    """
    genotype = genotype or Genotype()
    if cycles < 0:
        raise ValueError(f"cycles = {cycles}; expected a non-negative integer")
    rng = np.random.default_rng(rng)
    mesh = start if start is not None else icosahedron()
    tissue = Tissue.from_mesh(mesh, len(genotype.species))
    if material is not None:
        tissue = tissue.with_(material=np.array(material, dtype=np.float64))
    topology = Topology.of(tissue.faces, len(tissue.vertices))
    # Drawn only when used, so that other embryos' streams are as they were.
    weathering_seed = int(rng.integers(2**63)) if genotype.weathering.enabled else 0
    fixed = not (genotype.division.enabled or genotype.death.enabled)
    frame = (mechanics.RestFrame.of(tissue, topology, genotype.mechanics.contact)
             if fixed else None)
    smallest = SMALLEST * polarity.body(tissue)[1]
    for cycle in range(cycles):
        tissue, topology = develop(tissue, topology, genotype, rng, weathering_seed, frame)
        tissue = no_smaller(tissue, smallest)
        if on_cycle is not None:
            on_cycle(cycle, tissue)
    before = tissue.vertices
    tissue = mechanics.relax(tissue, topology, genotype.mechanics, FINAL_RELAXATION,
                             tangential=not genotype.plant.enabled, frame=frame)
    if genotype.mechanics.contact > 0:
        tissue = mechanics.keep_apart(tissue, topology, genotype.mechanics.contact, frame)
    tissue = tissue.with_(vertices=mechanics.within(before, tissue.vertices, topology,
                                                   tissue.faces))
    tissue, topology = division.tidy(tissue, topology, divides=genotype.division.enabled)
    return Embryo(tissue.mesh(), genotype, cycles, tissue.concentration, tissue.material)


def seeded(seed: int, member: int | None = None, genotype: Genotype | None = None,
           cycles: int = DEFAULT_CYCLES, start: Mesh | None = None) -> Embryo:
    """Grow the embryo that ``seed`` (and batch ``member``) names.

    The seed's stream is split in two: one draws the genotype (unless ``genotype`` is given),
    the other drives development. Member ``i`` of a batch grown with seed ``S`` uses
    ``SeedSequence(S, spawn_key=(i,))``, so any member can be regrown alone.
    """
    sequence = np.random.SeedSequence(seed, spawn_key=() if member is None else (member,))
    genes_seq, growth_seq = sequence.spawn(2)
    if genotype is None:
        genotype = Genotype.random(np.random.default_rng(genes_seq))
    return grow(genotype, cycles=cycles, rng=np.random.default_rng(growth_seq), start=start)


def develop(tissue: Tissue, topology: Topology, genotype: Genotype, rng: np.random.Generator,
            weathering_seed: int = 0, frame: mechanics.RestFrame | None = None
            ) -> tuple[Tissue, Topology]:
    """One growth cycle; returns the new tissue and its topology.

    ``weathering_seed`` draws the rock's durability pattern, the same every cycle. ``frame``
    holds the cell sizes that rest depths are measured against when the cells are fixed
    (:class:`~toolkit.morphogenesis.mechanics.RestFrame`).
    """
    tissue = morphogens.step(tissue, topology, genotype)
    if genotype.division.enabled:
        tissue, topology = division.divide(tissue, topology, genotype.division, rng)
        tissue, topology = division.extrude_squeezed(tissue, topology)
    if genotype.death.enabled:
        tissue, topology = death.die(tissue, topology, genotype.death)
    # From here on the cells stay as they are: every move of this cycle is kept clear of the
    # embryo's other walls at once.
    start = tissue.vertices
    scale = mechanics.local_scale(start, topology)
    vigour = division.vigour(len(tissue.faces), genotype.division)
    # A grown embryo (no vigour left) grows no more, along an axis or not: its oriented
    # growth is not worked out.
    push = oriented_growth(tissue, topology, genotype) if vigour > 0 else None
    if genotype.death.enabled:
        tissue = tissue.with_(vertices=tissue.vertices
                              + death.pull(tissue, topology, genotype.death))
    if genotype.movement.enabled and not genotype.plant.enabled:
        tissue = mechanics.move(tissue, topology, genotype.movement)
    if genotype.growth.enabled and vigour > 0:
        tissue = mechanics.grow(tissue, topology, genotype.growth, genotype.mechanics.contact,
                                vigour, frame)
    if push is not None:
        push = push * vigour
        tissue = tissue.with_(vertices=tissue.vertices
                              + mechanics.capped(push, scale, ORIENTED_STEP))
    dents = meant_dents(tissue, topology, genotype)
    steps = genotype.mechanics.iterations if genotype.division.enabled else max(
        genotype.mechanics.iterations, RELAXATION_WITHOUT_DIVISION)
    tissue = mechanics.relax(tissue, topology, genotype.mechanics, steps, dents=dents,
                             tangential=not genotype.plant.enabled, frame=frame)
    if not genotype.division.enabled and genotype.mechanics.contact > 0:
        # Tissue that cannot divide cannot extrude squeezed cells either: keep its walls
        # apart every cycle, not only at the end.
        tissue = mechanics.keep_apart(tissue, topology, genotype.mechanics.contact, frame)
    tissue = tissue.with_(vertices=mechanics.within(start, tissue.vertices, topology,
                                                   tissue.faces))
    if genotype.weathering.enabled:
        tissue = weathering.weather(tissue, topology, genotype.weathering, weathering_seed)
    if genotype.plant.enabled and not genotype.division.enabled:
        # Cells that can neither slide nor divide are squeezed into slivers by growth: the
        # corners of a cell that is becoming one slide, and no others.
        tissue, topology = division.tidy(tissue, topology, divides=False)
    growth = polarity.body(tissue)[1] / polarity.body(tissue.with_(vertices=start))[1]
    return mechanics.set_rest(tissue, topology, genotype.mechanics.plasticity, growth,
                              frame), topology


def no_smaller(tissue: Tissue, radius: float) -> Tissue:
    """``tissue``, scaled about its centre up to ``radius`` if its body is smaller (its rest
    curvature scaled with it); as it was otherwise."""
    centre, now = polarity.body(tissue)
    if not now < radius:  # big enough (or not a number)
        return tissue
    k = radius / now if now > 0 else 1.0
    return tissue.with_(vertices=centre + k * (tissue.vertices - centre), rest=tissue.rest / k)


def meant_dents(tissue: Tissue, topology: Topology, genotype: Genotype) -> np.ndarray | None:
    """(n,) bool: vertices whose indentation is meant (dying or infolding cells), or None."""
    dents = []
    if genotype.death.enabled:
        dents.append(death.dying_vertices(tissue, topology, genotype.death))
    if genotype.invagination.enabled:
        genes = genotype.invagination
        dents.append(polarity.response(tissue, topology, genes.morphogen, genes.threshold,
                                       genes.saturation) > 0)
    return np.logical_or.reduce(dents) if dents else None


def oriented_growth(tissue: Tissue, topology: Topology, genotype: Genotype
                    ) -> np.ndarray | None:
    """(n, 3) displacement of the oriented processes (limbs, plates, pockets), or None."""
    parts = []
    if genotype.elongation.enabled:
        parts.append(polarity.elongate(tissue, topology, genotype.elongation,
                                       genotype.sources))
    if genotype.flattening.enabled:
        parts.append(polarity.flatten(tissue, topology, genotype.flattening,
                                     genotype.sources))
    if genotype.invagination.enabled:
        parts.append(polarity.invaginate(tissue, topology, genotype.invagination,
                                        genotype.sources))
    if not parts:
        return None
    push = np.sum(parts, axis=0)
    # Averaged over each ring, twice: the push acts on regions, not on single cells.
    for _ in range(2):
        push = 0.5 * (push + topology.adjacency @ push / topology.degree[:, None])
    return push
