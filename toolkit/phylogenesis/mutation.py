"""Mutation: a child's genotype is a randomly perturbed copy of its parent's.

Which genes mutate, and how strongly, is itself a parameter (:class:`Mutation`). Positive
genes mutate multiplicatively (log-normal, so a gene never changes sign and small and large
values vary alike); genes whose range includes zero or negatives mutate additively, in
proportion to their range. Every mutated value is clipped back into its documented range.
Source directions turn by a random angle about a random axis. Species indices and switches
never mutate.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np

from toolkit.errors import InputError
from toolkit.morphogenesis.genotype import GROUPS, Genotype, Source
from toolkit.params import Params, number

MUTABLE = ("sources.strength", "sources.direction", "growth.rate", "growth.basal",
           "movement.speed")
"""Genes that mutate by default: the source genes (which alone make embryos differ, as in the
paper) and the rates of growth and movement. Mechanics genes stay fixed unless named."""


class MutationError(InputError):
    """A mutation setting that names an unknown gene or is out of range."""


@dataclass(frozen=True)
class _Settings(Params):
    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = MutationError


@dataclass(frozen=True)
class GeneRate(_Settings):
    """A per-gene mutation strength, overriding :attr:`Mutation.strength` for that gene."""

    gene: str = "growth.rate"
    strength: float = number(0.1, 0.0, 2.0, "relative size of this gene's mutations")


@dataclass(frozen=True)
class Mutation(_Settings):
    """How genotypes change from parent to child.

    Attributes
    ----------
    strength : float
        Typical relative change of a mutating gene (0.1: about 10 percent).
    turn : float
        Typical turn of a source direction, radians.
    genes : tuple of str
        Dotted names of the genes that mutate (``sources.strength`` means every source's).
    rates : tuple of GeneRate
        Per-gene strengths.
    """

    strength: float = number(0.1, 0.0, 2.0, "typical relative change of a mutating gene")
    turn: float = number(0.15, 0.0, 3.2, "typical turn of a source direction, radians")
    genes: tuple[str, ...] = MUTABLE
    rates: tuple[GeneRate, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        known = _gene_names()
        for name in (*self.genes, *(r.gene for r in self.rates)):
            if name not in known:
                raise MutationError(f"unknown gene '{name}' in mutation settings; expected one "
                                    f"of: {', '.join(sorted(known))}")

    def turn_of_sources(self) -> float:
        """Typical turn of source directions, radians (a rate for the gene sets it)."""
        for rate in self.rates:
            if rate.gene == "sources.direction":
                return rate.strength
        return self.turn if "sources.direction" in self.genes else 0.0

    def strength_of(self, gene: str) -> float:
        """The mutation strength of ``gene`` (0 for genes that do not mutate)."""
        for rate in self.rates:
            if rate.gene == gene:
                return rate.strength
        return self.strength if gene in self.genes else 0.0


def _gene_names() -> set[str]:
    names = {"sources.direction"}
    g = Genotype()
    for f in fields(Source):
        if "range" in f.metadata and f.name != "species":
            names.add(f"sources.{f.name}")
    for group in GROUPS:
        for f in fields(getattr(g, group)):
            if "range" in f.metadata and f.name != "morphogen":
                names.add(f"{group}.{f.name}")
    for f in fields(type(g.species[0])):
        names.add(f"species.{f.name}")
    return names


def mutate(genotype: Genotype, mutation: Mutation, rng: Any = None) -> Genotype:
    """A mutated copy of ``genotype``.

    Parameters
    ----------
    genotype : Genotype
    mutation : Mutation
    rng : int, numpy.random.Generator or None
        Anything :func:`numpy.random.default_rng` accepts.
    """
    rng = np.random.default_rng(rng)
    changes: dict[str, Any] = {}
    for group in GROUPS:
        changes[group] = _mutate_genes(getattr(genotype, group), group, mutation, rng)
    changes["species"] = tuple(_mutate_genes(s, "species", mutation, rng)
                               for s in genotype.species)
    sources = []
    for source in genotype.sources:
        source = _mutate_genes(source, "sources", mutation, rng)
        turn = mutation.turn_of_sources()
        if turn:
            source = replace(source, direction=_turned(source.direction, turn, rng))
        sources.append(source)
    changes["sources"] = tuple(sources)
    return replace(genotype, **changes)


def _mutate_genes(genes: Any, group: str, mutation: Mutation, rng: np.random.Generator
                  ) -> Any:
    new = {}
    for f in fields(genes):
        strength = mutation.strength_of(f"{group}.{f.name}")
        if "range" not in f.metadata or isinstance(getattr(genes, f.name), (bool, int)) \
                or strength == 0.0:
            continue
        lo, hi = f.metadata["range"]
        value = float(getattr(genes, f.name))
        if lo >= 0.0 and value > 0.0:
            value *= float(np.exp(strength * rng.standard_normal()))
        else:
            value += strength * 0.1 * (hi - lo) * float(rng.standard_normal())
        new[f.name] = float(np.clip(value, lo, hi))
    return replace(genes, **new) if new else genes


def _turned(direction: tuple[float, float, float], turn: float, rng: np.random.Generator
            ) -> tuple[float, float, float]:
    """``direction`` rotated by a normally distributed angle about a random perpendicular."""
    d = np.asarray(direction)
    axis = np.cross(d, rng.standard_normal(3))
    axis /= np.linalg.norm(axis)
    angle = turn * float(rng.standard_normal())
    rotated = d * np.cos(angle) + np.cross(axis, d) * np.sin(angle)  # Rodrigues, axis ⟂ d
    rotated /= np.linalg.norm(rotated)
    return (float(rotated[0]), float(rotated[1]), float(rotated[2]))
