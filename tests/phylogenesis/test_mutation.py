from dataclasses import fields

import numpy as np
import pytest

from toolkit.morphogenesis import Genotype
from toolkit.phylogenesis.mutation import GeneRate, Mutation, MutationError, mutate


def test_mutation_changes_only_the_named_genes_and_stays_in_range():
    g = Genotype()
    child = mutate(g, Mutation(), rng=1)
    assert child != g
    assert child.mechanics == g.mechanics and child.division == g.division
    assert child.growth.rate != g.growth.rate and child.growth.threshold == g.growth.threshold
    for a, b in zip(child.sources, g.sources, strict=True):
        assert a.species == b.species and a.width == b.width
        assert a.strength != b.strength and a.direction != b.direction
        assert np.isclose(np.linalg.norm(a.direction), 1.0)
    # Extreme strength: everything still validates (clipped into range).
    wild = mutate(g, Mutation(strength=2.0, turn=3.0), rng=2)
    Genotype.from_dict(wild.to_dict())


def test_mutation_size_follows_the_strength():
    g = Genotype()
    small = [mutate(g, Mutation(strength=0.02), rng=s).growth.rate for s in range(200)]
    large = [mutate(g, Mutation(strength=0.3), rng=s).growth.rate for s in range(200)]
    assert np.std(np.log(small)) == pytest.approx(0.02, rel=0.25)
    assert np.std(np.log(large)) == pytest.approx(0.3, rel=0.25)


def test_per_gene_rates_override_and_zero_means_fixed():
    g = Genotype()
    m = Mutation(genes=("growth.rate",), rates=(GeneRate("growth.rate", 0.0),
                                                 GeneRate("mechanics.bending", 0.2)))
    child = mutate(g, m, rng=3)
    assert child.growth == g.growth and child.sources == g.sources
    assert child.mechanics.bending != g.mechanics.bending


def test_same_rng_same_child():
    assert mutate(Genotype(), Mutation(), 5) == mutate(Genotype(), Mutation(), 5)


def test_unknown_gene_is_named():
    with pytest.raises(MutationError, match=r"unknown gene 'growth\.speed'"):
        Mutation(genes=("growth.speed",))
    assert {f.name for f in fields(Mutation)} >= {"strength", "turn", "genes", "rates"}
