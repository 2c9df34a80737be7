import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.phylogenesis.distribution import select_members
from toolkit.phylogenesis.lineage import Generation, Recipe, evolve
from toolkit.phylogenesis.selection import Target, bimodality_coefficient, mid_dip


@pytest.fixture(scope="module")
def lineage():
    recipe = Recipe(seed=6, generations=(
        Generation(children=2, cycles=20, differentiate=4, mutation=6.0),
        Generation(children=4, cycles=3, mutation=2.0),
        Generation(children=5, cycles=4, mutation=2.0)))
    return evolve(recipe, jobs=2)


def test_bimodal_size_leaves_out_the_mid_sized(lineage):
    chosen = select_members(lineage, "K", "size", Target(kind="bimodal"), 12, tolerance=0.2)
    assert len(chosen.members) == 12 and len(set(chosen.members)) == 12
    assert set(chosen.members) <= set(chosen.lineage.categories["K"])
    after = chosen.values[chosen.selection.indices]
    # A lineage's pool is clumpy already (siblings resemble each other); the selection must
    # have the dip whatever the pool looks like.
    assert mid_dip(after) < 0.5
    # (Sarle's bimodality coefficient is too noisy to test on 12 values; it is reported.)
    assert np.isfinite(bimodality_coefficient(after))
    assert chosen.selection.distance <= 0.2


def test_a_short_pool_grows_more_candidates_reproducibly(lineage):
    a = select_members(lineage, "L", "size", Target(kind="bimodal"), 30, tolerance=0.15)
    b = select_members(lineage, "L", "size", Target(kind="bimodal"), 30, tolerance=0.15)
    assert a.grown > 0 and len(a.pool) >= 30
    assert a.members == b.members
    new = [s for s in a.lineage.specimens if s.id not in {x.id for x in lineage.specimens}]
    assert len(new) == a.grown
    assert all(s.generation == 3 and s.mesh.corresponds(new[0].mesh) for s in new)
    assert all(np.array_equal(x.mesh.vertices, y.mesh.vertices)
               for x, y in zip(a.lineage.specimens, b.lineage.specimens, strict=True))


def test_bad_requests(lineage):
    with pytest.raises(InputError, match="category 'Z' is not in the lineage"):
        select_members(lineage, "Z", "size", Target(), 3)
    with pytest.raises(InputError, match="unknown feature 'colour'"):
        select_members(lineage, "K", "colour", Target(), 3)


def test_a_target_beyond_the_pool_steers_the_lineage_toward_it(lineage):
    from toolkit.phylogenesis.features import measure

    values = np.array([measure(lineage[m].mesh)["elongation"] for m in lineage.categories["L"]])
    low, high = float(values.min()), float(values.max())
    wide = Target(kind="uniform", low=low, high=high + 1.5 * (high - low))
    chosen = select_members(lineage, "L", "elongation", wide, 16, tolerance=0.15)
    assert chosen.selection.ok(0.15) and chosen.values.max() >= wide.high
    # the members nearest the missing values became parents of further generations
    new = [chosen.lineage[m] for m in chosen.pool[len(values):]]
    assert new and max(s.generation for s in new) > max(s.generation for s in
                                                        lineage.specimens)
    assert all(s.mesh.corresponds(new[0].mesh) for s in new)


def test_distinct_members_are_no_closer_than_asked(lineage):
    from toolkit.phylogenesis.distribution import distinct_members
    from toolkit.phylogenesis.similarity import distance_matrix

    pool = sorted(lineage.generation(3), key=lambda s: s.id)
    d = distance_matrix([s.mesh for s in pool])
    np.fill_diagonal(d, np.inf)
    # A least distance that some of the pool's nearest pairs fall below.
    least = float(np.median(d.min(axis=1)))
    chosen = distinct_members(lineage, "K", 6, least, pool=[s.id for s in pool
                                                             if s.id in
                                                             lineage.categories["K"]])
    assert len(chosen.members) == 6 and chosen.grown == 0
    got = distance_matrix([chosen.lineage[m].mesh for m in chosen.members])
    np.fill_diagonal(got, np.inf)
    assert got.min() >= least
    np.testing.assert_allclose(chosen.nearest, got.min(axis=1))


def test_too_few_distinct_members_grow_more_then_stop_short(lineage):
    from toolkit.phylogenesis.distribution import distinct_members

    members = lineage.categories["L"]
    a = distinct_members(lineage, "L", len(members) + 4, 0.0)
    assert a.grown > 0 and len(a.members) == len(members) + 4
    assert a.members[:len(members)] == tuple(members)
    b = distinct_members(lineage, "L", len(members) + 4, 0.0)
    assert a.members == b.members
    far = distinct_members(lineage, "L", 3, 1e9, max_rounds=1)
    # Only the first candidate is that far from every other chosen one (there is none).
    assert far.members == (members[0],) and far.grown > 0 and far.considered > len(members)
    with pytest.raises(InputError, match="category 'Z' is not in the lineage"):
        distinct_members(lineage, "Z", 3, 0.1)


def test_a_candidate_alike_to_many_does_not_shut_them_out():
    from toolkit.phylogenesis.distribution import _spread

    # Candidate 0 is too alike to 1, 2 and 3, which differ from each other: taking the
    # first candidate first would give one member, not three.
    close = np.zeros((4, 4), dtype=bool)
    close[0, 1:] = close[1:, 0] = True
    assert _spread(close, 3) == [1, 2, 3]
    assert _spread(close, 2) == [1, 2]
    assert _spread(np.ones((4, 4), dtype=bool), 3) == [0]


def test_distinct_members_need_members_that_correspond():
    from toolkit.phylogenesis.distribution import distinct_members

    # Cells divide up to G3, where each G2 parent's trunk divides its own way: cousins differ.
    dividing = evolve(Recipe(seed=2, division_until=3, generations=(
        Generation(children=2, cycles=6, differentiate=2, mutation=6.0),
        Generation(children=2, cycles=3, mutation=2.0),
        Generation(children=2, cycles=4, mutation=2.0))), jobs=1)
    pool = [m for m in dividing.categories["K"] if dividing[m].generation == 3]
    with pytest.raises(InputError, match=r"does not correspond to .* divided apart"):
        distinct_members(dividing, "K", 2, 0.01, pool=pool)
