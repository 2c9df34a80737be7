"""Virtual morphogenesis: growing digital embryos from an icosahedron under a genotype."""

from toolkit.morphogenesis.genotype import (
    Death,
    Division,
    Genotype,
    GenotypeError,
    Growth,
    Mechanics,
    Movement,
    Source,
    Species,
)
from toolkit.morphogenesis.grow import DEFAULT_CYCLES, Embryo, grow, seeded

__all__ = ["DEFAULT_CYCLES", "Death", "Division", "Embryo", "Genotype", "GenotypeError",
           "Growth", "Mechanics", "Movement", "Source", "Species", "grow", "seeded"]
