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
        object.__setattr__(self, "direction", _unit(self.direction, "direction"))


def _unit(vector: tuple[float, float, float], name: str) -> tuple[float, float, float]:
    """``vector`` as a unit 3-vector, or a GenotypeError naming gene ``name``."""
    d = np.asarray(vector, dtype=np.float64)
    norm = float(np.linalg.norm(d)) if d.shape == (3,) and np.all(np.isfinite(d)) else 0.0
    if norm == 0.0:
        raise GenotypeError(f"gene '{name}' = {list(vector)!r}; expected a non-zero 3-vector")
    if abs(norm - 1.0) > 1e-12:  # normalizing a unit vector again would perturb its last bits
        d = d / norm
    return (float(d[0]), float(d[1]), float(d[2]))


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
    most_cells: int = gene(40000, 100, 500000, "cells at which the embryo is grown: no cell "
                                               "divides beyond it, and growth slows over its "
                                               "last tenth")


@dataclass(frozen=True)
class Growth(_Genes):
    """Cell growth: cells expand with morphogen, pushing the surface outward."""

    enabled: bool = True
    morphogen: int = gene(0, 0, 7, "species that drives growth")
    rate: float = gene(0.1, 0.0, 0.5, "outward growth per cycle per unit concentration")
    basal: float = gene(0.004, 0.0, 0.05, "outward growth per cycle everywhere")
    threshold: float = gene(0.15, 0.0, 5.0, "concentration a cell needs before it grows")
    most: float = gene(0.0, 0.0, 1.0, "how far a cell may move before it stops growing, "
                                      "while cells are fixed (no division): a share of the "
                                      "body's extent at the start (0: no limit)")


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
class Elongation(_Genes):
    """Oriented growth: tissue extends along the axis of its morphogen's region (limbs).

    Where the morphogen passes the threshold, cells grow along the region's axis (the
    concentration-weighted mean normal of the tissue within ``reach``) instead of along their
    own normal. A dome's flanks would push sideways; these push along the axis, so the region
    extends into a protrusion that keeps its width: a limb. The tissue is stretched along the
    morphogen gradient, and longest-edge division then splits cells across it.

    A limb that outgrows ``fork_at`` branches: beyond it the tissue on either side of the
    limb's midplane extends along its own axis, tilted ``fork`` away from the limb's, while
    the midline lags, so the tip splits into two prongs (antlers, coral, a forked tail).
    """

    enabled: bool = True
    morphogen: int = gene(2, 0, 7, "species that drives the extension")
    rate: float = gene(0.26, 0.0, 0.5, "extension per cycle at full response, length")
    threshold: float = gene(0.8, 0.0, 5.0, "concentration a cell needs before it extends")
    saturation: float = gene(0.1, 0.01, 5.0, "concentration above the threshold that gives half "
                                             "the full response")
    reach: float = gene(0.6, 0.05, 3.0, "angular radius of a source's region on the ancestor, "
                                        "radians")
    span: float = gene(3.0, 0.1, 10.0, "how far a limb extends beyond the body, in body radii")
    fork: float = gene(0.55, 0.0, 1.2, "angle between a limb's two branches and its axis, radians "
                                      "(0: limbs never branch)")
    fork_at: float = gene(0.9, 0.1, 10.0, "length beyond the body at which a limb branches, in "
                                          "body radii")


@dataclass(frozen=True)
class Flattening(_Genes):
    """Growth confined to a sheet: the region grows out as a plate (wings, fins).

    The region extends along its axis and spreads within the plane spanned by that axis and
    the body axis (``axis``, projected), while its two faces are drawn toward that plane
    until they are ``thickness`` apart.
    """

    enabled: bool = True
    morphogen: int = gene(3, 0, 7, "species that drives the plate's growth")
    rate: float = gene(0.12, 0.0, 0.3, "outgrowth per cycle at full response, length")
    spread: float = gene(0.08, 0.0, 0.3, "widening within the plate per cycle at full response, "
                                         "length")
    squeeze: float = gene(0.15, 0.0, 0.5, "fraction of the excess thickness removed per cycle")
    thickness: float = gene(0.14, 0.02, 1.0, "thickness the plate is squeezed to, length")
    threshold: float = gene(0.75, 0.0, 5.0, "concentration a cell needs before it joins the "
                                            "plate")
    saturation: float = gene(0.1, 0.01, 5.0, "concentration above the threshold that gives half "
                                             "the full response")
    reach: float = gene(0.6, 0.05, 3.0, "angular radius of a source's region on the ancestor, "
                                        "radians")
    span: float = gene(2.0, 0.1, 10.0, "how far a plate extends beyond the body, in body radii")
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "axis", _unit(self.axis, "axis"))


@dataclass(frozen=True)
class Invagination(_Genes):
    """Gastrulation: a region folds inward into a pocket deeper than it is wide.

    Cells above the threshold sink along the inward axis of their region, the rim staying
    where it is, so the region becomes a pocket with steep walls. Sinking stops short of the
    far wall of the body.
    """

    enabled: bool = True
    morphogen: int = gene(4, 0, 7, "species that drives the infolding")
    rate: float = gene(0.15, 0.0, 0.5, "sinking per cycle at full response, length")
    threshold: float = gene(0.45, 0.0, 5.0, "concentration a cell needs before it sinks")
    saturation: float = gene(0.05, 0.01, 5.0, "concentration above the threshold that gives half "
                                             "the full response")
    reach: float = gene(0.6, 0.05, 3.0, "angular radius of a source's region on the ancestor, "
                                        "radians")
    depth: float = gene(0.7, 0.05, 0.95, "how deep a pocket reaches, in body radii")


@dataclass(frozen=True)
class Plant(_Genes):
    """Plant-like development: growth only, as walled cells cannot move (the paper's §Discussion).

    When enabled, cells neither migrate nor slide past each other: movement and the tangential
    part of relaxation are off, and form comes from growth and division alone. (Where cells
    cannot divide either, the corners of a cell squeezed into a sliver still slide.)
    """

    enabled: bool = False


@dataclass(frozen=True)
class Weathering(_Genes):
    """Erosion and sedimentation (off by default): the paper's first named limitation.

    See :mod:`toolkit.morphogenesis.weathering`.

    Rates are lengths per cycle where the surface is as curved as it is on average, so they
    mean the same on a large rock as on a small one.
    """

    enabled: bool = False
    retreat: float = gene(0.0, 0.0, 0.05, "inward retreat per cycle everywhere, length")
    erosion: float = gene(0.002, 0.0, 0.1, "inward retreat per cycle where the surface is as "
                                          "convex as it is on average, length")
    curvature: float = gene(1.0, 0.0, 3.0, "how sharply erosion and deposition follow "
                                           "curvature (exponent; 0: not at all)")
    sedimentation: float = gene(0.001, 0.0, 0.1, "outward deposition per cycle in hollows as "
                                                  "concave as the surface is convex on "
                                                  "average, length")
    durability: float = gene(0.0, 0.0, 2.0, "spread of the rock's hardness across its surface "
                                            "(log-scale standard deviation; 0: even)")
    grain: float = gene(0.5, 0.05, 3.0, "size of the hard and soft patches on the material "
                                        "sphere, radians")


@dataclass(frozen=True)
class Mechanics(_Genes):
    """Mechanical relaxation after each cycle: keeps cells well shaped and the surface smooth."""

    iterations: int = gene(3, 0, 20, "relaxation steps per cycle")
    relaxation: float = gene(0.5, 0.0, 1.0, "tangential relaxation toward neighbour centroids")
    bending: float = gene(0.12, 0.0, 0.5, "normal smoothing (surface stiffness)")
    folds: float = gene(3.0, 1.0, 8.0, "extra stiffness of concave folds (times bending)")
    contact: float = gene(1.0, 0.0, 3.0, "gap kept between touching surfaces, in cell sizes "
                                         "(0: no contact forces)")
    plasticity: float = gene(0.2, 0.0, 1.0, "fraction by which the rest shape follows the "
                                            "current shape each cycle")


GROUPS = ("division", "growth", "movement", "death", "elongation", "flattening", "invagination",
          "plant", "weathering", "mechanics")
"""The genotype's gene groups other than its species and sources."""

STRENGTHS = (0.2, 1.6)
"""Range of source strengths drawn by :meth:`Genotype.random`."""


def _default_sources() -> tuple[Source, ...]:
    # The body plan: where each process acts. Genotype.random re-draws every direction and
    # strength; with strengths drawn below a process's threshold that process stays silent,
    # so random draws give compact, limbed, winged, pocketed and mixed body plans.
    return (
        Source(0, (0.0, 0.0, 1.0), 1.0),
        Source(0, (0.94, 0.0, -0.33), 0.8),
        Source(0, (-0.47, 0.82, -0.33), 0.6),
        Source(0, (-0.47, -0.82, -0.33), 0.9),
        Source(1, (0.0, 0.9, 0.44), 1.0),
        Source(1, (0.0, -0.9, -0.44), 0.7),
        Source(2, (0.0, 0.0, 1.0), 1.0, 0.35),
        Source(2, (0.0, -0.94, -0.33), 0.6, 0.35),
        Source(2, (0.8, 0.5, -0.33), 0.3, 0.35),
        Source(2, (-0.8, 0.5, -0.33), 0.8, 0.35),
        Source(3, (1.0, 0.0, 0.0), 1.0, 0.3),
        Source(3, (-1.0, 0.0, 0.0), 0.4, 0.3),
        Source(4, (0.0, 1.0, 0.0), 1.0, 0.2),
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
    division, growth, movement, death, elongation, flattening, invagination, plant, weathering
        The processes, each switchable and parameterized.
    mechanics
        The tissue's mechanics: relaxation, stiffness toward its rest shape, contact.
    """

    species: tuple[Species, ...] = (
        Species(), Species(diffusion=0.04, decay=0.1),
        Species(diffusion=0.008, decay=0.3), Species(diffusion=0.008, decay=0.3),
        Species(diffusion=0.005, decay=0.3))
    sources: tuple[Source, ...] = field(default_factory=_default_sources)
    division: Division = Division()
    growth: Growth = Growth()
    movement: Movement = Movement()
    death: Death = Death()
    elongation: Elongation = Elongation()
    flattening: Flattening = Flattening()
    invagination: Invagination = Invagination()
    plant: Plant = Plant()
    weathering: Weathering = Weathering()
    mechanics: Mechanics = Mechanics()

    def __post_init__(self) -> None:
        super().__post_init__()
        n = len(self.species)
        if n < 2:
            raise GenotypeError(f"genotype has {n} morphogen species; expected at least 2")
        used = [("division.morphogen", self.division.morphogen),
                ("growth.morphogen", self.growth.morphogen),
                ("movement.morphogen", self.movement.morphogen),
                ("death.morphogen", self.death.morphogen),
                ("elongation.morphogen", self.elongation.morphogen),
                ("flattening.morphogen", self.flattening.morphogen),
                ("invagination.morphogen", self.invagination.morphogen)]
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
