"""The genotype: every parameter of virtual morphogenesis, frozen and validated.

A :class:`Genotype` is a tree of small frozen parameter objects (:mod:`toolkit.params`), one per
process. Each numeric gene declares its allowed range, so a bad value or an unknown key is
reported by its dotted name (``growth.rate``), the value given and what is allowed.

The defaults are this toolkit's reconstruction of the Digital Embryo Workshop (no public code of
it survives). In the paper only the location and strength of the morphogen sources varied
between embryos; :meth:`Genotype.random` draws exactly those and keeps every other gene at its
default.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from toolkit.errors import InputError
from toolkit.params import Params, number

gene = number
"""A numeric gene: default, inclusive range and one-line meaning."""


class GenotypeError(InputError):
    """A genotype that is malformed, names an unknown gene, or holds a value out of range."""


@dataclass(frozen=True)
class _Genes(Params):
    """A group of genes: validated on construction, round-trips through dicts."""

    NOUN: ClassVar[str] = "gene"
    ERROR: ClassVar[type[InputError]] = GenotypeError


# -- the gene groups ------------------------------------------------------------------------


@dataclass(frozen=True)
class Species(_Genes):
    """One morphogen species: how fast it spreads between cells and how fast it decays."""

    diffusion: float = gene(0.015, 0.0, 1.0, "diffusion coefficient, length^2 per cycle")
    decay: float = gene(0.12, 0.01, 2.0, "fraction-rate of decay per cycle")


@dataclass(frozen=True)
class Source(_Genes):
    """A morphogen source: the tissue around a direction of the ancestor secretes a species.

    The direction is taken on the ancestor's *material* sphere (where each cell's tissue sat at
    the start), so a genotype does not depend on the mesh's topology.
    """

    species: int = gene(0, 0, 7, "index of the secreted species")
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    strength: float = gene(1.0, 0.0, 4.0, "peak secretion, concentration per cycle x decay")
    width: float = gene(0.3, 0.05, 1.5, "angular radius of the secreting tissue, radians")

    def __post_init__(self) -> None:
        super().__post_init__()
        d = np.asarray(self.direction, dtype=np.float64)
        norm = float(np.linalg.norm(d)) if d.shape == (3,) and np.all(np.isfinite(d)) else 0.0
        if norm == 0.0:
            raise GenotypeError(f"gene 'direction' = {list(self.direction)!r}; expected a "
                                "non-zero 3-vector")
        if abs(norm - 1.0) > 1e-12:  # normalizing a unit vector again would perturb its last bits
            d = d / norm
        object.__setattr__(self, "direction", tuple(float(x) for x in d))


@dataclass(frozen=True)
class Division(_Genes):
    """Morphogen-mediated cell division (longest-edge bisection of large cells)."""

    enabled: bool = True
    morphogen: int = gene(0, 0, 7, "species that promotes division")
    cell_size: float = gene(0.18, 0.02, 2.0, "longest cell edge that triggers division with no "
                                             "morphogen")
    sensitivity: float = gene(2.0, 0.0, 20.0, "how strongly morphogen lowers the division size")
    min_cell_size: float = gene(0.06, 0.01, 1.0, "cells with a shorter longest edge never "
                                                  "divide")
    jitter: float = gene(0.15, 0.0, 0.5, "random per-cell variation of the division size")


@dataclass(frozen=True)
class Growth(_Genes):
    """Cell growth: cells expand with morphogen, pushing the surface outward."""

    enabled: bool = True
    morphogen: int = gene(0, 0, 7, "species that drives growth")
    rate: float = gene(0.25, 0.0, 0.5, "outward growth per cycle per unit concentration")
    basal: float = gene(0.002, 0.0, 0.05, "outward growth per cycle everywhere")
    threshold: float = gene(0.05, 0.0, 5.0, "concentration a cell needs before it grows")


@dataclass(frozen=True)
class Movement(_Genes):
    """Cell movement: cells migrate along the tangential gradient of a morphogen."""

    enabled: bool = True
    morphogen: int = gene(1, 0, 7, "species whose gradient cells climb")
    speed: float = gene(0.02, -0.2, 0.2, "migration per cycle per unit gradient (negative: "
                                         "away from sources)")


@dataclass(frozen=True)
class Death(_Genes):
    """Programmed cell death: cells above a threshold die and their region is drawn inward."""

    enabled: bool = False
    morphogen: int = gene(1, 0, 7, "species that triggers death")
    threshold: float = gene(0.1, 0.0, 10.0, "concentration above which cells die")
    depth: float = gene(0.05, 0.0, 0.1, "inward pull per cycle at full concentration")
    rate: float = gene(0.05, 0.0, 1.0, "fraction of doomed cells removed per cycle")


@dataclass(frozen=True)
class Mechanics(_Genes):
    """Mechanical relaxation after each cycle: keeps cells well shaped and the surface smooth."""

    iterations: int = gene(3, 0, 20, "relaxation steps per cycle")
    relaxation: float = gene(0.5, 0.0, 1.0, "tangential relaxation toward neighbour centroids")
    bending: float = gene(0.12, 0.0, 0.5, "normal smoothing (surface stiffness)")
    folds: float = gene(3.0, 1.0, 8.0, "extra stiffness of concave folds (times bending)")
    contact: float = gene(1.0, 0.0, 3.0, "gap kept between touching surfaces, in cell sizes "
                                         "(0: no contact forces)")


STRENGTHS = (0.2, 1.6)
"""Range of source strengths drawn by :meth:`Genotype.random`."""


def _default_sources() -> tuple[Source, ...]:
    return (
        Source(0, (0.0, 0.0, 1.0), 1.0),
        Source(0, (0.94, 0.0, -0.33), 0.8),
        Source(0, (-0.47, 0.82, -0.33), 0.6),
        Source(0, (-0.47, -0.82, -0.33), 0.9),
        Source(1, (0.0, 0.9, 0.44), 1.0),
        Source(1, (0.0, -0.9, -0.44), 0.7),
    )


@dataclass(frozen=True)
class Genotype(_Genes):
    """Every parameter of one embryo's development.

    Attributes
    ----------
    species : tuple of Species
        The morphogen species (at least two).
    sources : tuple of Source
        Where each species is secreted and how strongly.
    division, growth, movement, death, mechanics
        The four processes and the mechanics, each switchable and parameterized.
    """

    species: tuple[Species, ...] = (Species(), Species(diffusion=0.04, decay=0.1))
    sources: tuple[Source, ...] = field(default_factory=_default_sources)
    division: Division = Division()
    growth: Growth = Growth()
    movement: Movement = Movement()
    death: Death = Death()
    mechanics: Mechanics = Mechanics()

    def __post_init__(self) -> None:
        super().__post_init__()
        n = len(self.species)
        if n < 2:
            raise GenotypeError(f"genotype has {n} morphogen species; expected at least 2")
        used = [("division.morphogen", self.division.morphogen),
                ("growth.morphogen", self.growth.morphogen),
                ("movement.morphogen", self.movement.morphogen),
                ("death.morphogen", self.death.morphogen)]
        used += [(f"sources[{i}].species", s.species) for i, s in enumerate(self.sources)]
        for name, index in used:
            if index >= n:
                raise GenotypeError(f"gene '{name}' = {index} names a missing species; expected "
                                    f"0..{n - 1}")

    def with_(self, **changes: Any) -> Genotype:
        """A copy with some gene groups replaced (``genotype.with_(death=Death(enabled=True))``)."""
        return replace(self, **changes)

    def to_json(self) -> str:
        """The genotype as JSON text (stable key order, so equal genotypes give equal bytes)."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str, source: str = "genotype") -> Genotype:
        """Parse JSON text; ``source`` names it in error messages."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise GenotypeError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} "
                                f"column {exc.colno})") from None
        try:
            return cls.from_dict(data)
        except GenotypeError as exc:
            raise GenotypeError(f"{source}: {exc}") from None

    @classmethod
    def random(cls, rng: Any = None, base: Genotype | None = None) -> Genotype:
        """A genotype whose source directions and strengths are drawn at random.

        As in the paper, this alone is what varies between embryos: every other gene keeps the
        value it has in ``base`` (default: the default genotype).

        Parameters
        ----------
        rng : int, numpy.random.Generator or None
            Anything :func:`numpy.random.default_rng` accepts.
        base : Genotype, optional
            Genotype whose sources are re-drawn (their number and species are kept).
        """
        rng = np.random.default_rng(rng)
        base = base or cls()
        sources = []
        for s in base.sources:
            d = rng.normal(size=3)
            strength = float(rng.uniform(*STRENGTHS))
            sources.append(replace(s, direction=tuple(d / np.linalg.norm(d)), strength=strength))
        return replace(base, sources=tuple(sources))
