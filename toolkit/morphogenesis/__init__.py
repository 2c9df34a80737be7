"""Virtual morphogenesis: growing digital embryos from an icosahedron under a genotype."""

from toolkit.morphogenesis.genotype import (
    Death,
    Division,
    Elongation,
    Flattening,
    Genotype,
    GenotypeError,
    Growth,
    Invagination,
    Mechanics,
    Movement,
    Plant,
    Source,
    Species,
    Weathering,
)
from toolkit.morphogenesis.grow import DEFAULT_CYCLES, Embryo, grow, seeded

__all__ = ["DEFAULT_CYCLES", "Death", "Division", "Elongation", "Embryo", "Flattening",
           "Genotype", "GenotypeError", "Growth", "Invagination", "Mechanics", "Movement",
           "Plant", "Source", "Species", "Weathering", "grow", "seeded"]
