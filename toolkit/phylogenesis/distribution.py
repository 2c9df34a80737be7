"""Choosing category members to reach a feature distribution (the paper's Protocol 2.2).

The members of a category are measured (:mod:`toolkit.phylogenesis.features`), and n of them
are chosen so that a feature follows a target distribution
(:mod:`toolkit.phylogenesis.selection`), e.g. bimodal size by leaving out mid-sized objects.
When the category has too few suitable candidates, more are grown, with the next seeds in
line, so the result is reproducible: further children of the parents of its last generation
while the pool spans the values the target asks for; once the target asks for values beyond
the pool's range, the lineage is steered instead: the members nearest those values become
parents of a further generation (grown as the last one was), so each round reaches further
out, as breeders select parents by a trait.

Members can also be chosen to be distinct (:func:`distinct_members`): no two closer in shape
than a least distance, so that every exemplar differs from its nearest sibling by at least
that much; more candidates are grown, as above, while the category has too few.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from toolkit.errors import InputError
from toolkit.parallel import Mapper
from toolkit.phylogenesis.lineage import (
    SPECIMEN_ID,
    Birth,
    Generation,
    Lineage,
    Recipe,
    Specimen,
    give_birth,
    scaled,
)
from toolkit.phylogenesis.selection import Selection, Target, select, shortfall


@dataclass(frozen=True)
class Chosen:
    """The result of :func:`select_members`.

    Attributes
    ----------
    lineage : Lineage
        The lineage, with any candidates grown to fill the pool.
    pool : tuple of str
        Every candidate considered (the category's members).
    values : (k,) float64
        Their feature values, in pool order.
    selection : Selection
        Which of them were chosen.
    grown : int
        Candidates grown because the pool was short.
    """

    lineage: Lineage
    pool: tuple[str, ...]
    values: np.ndarray
    selection: Selection
    grown: int

    @property
    def members(self) -> list[str]:
        return [self.pool[i] for i in self.selection.indices]


def select_members(lineage: Lineage, category: str, feature: str, target: Target, count: int,
                   tolerance: float = 0.1, max_rounds: int = 6, jobs: int | None = 1,
                   mapper: Mapper | None = None) -> Chosen:
    """Choose ``count`` members of ``category`` whose ``feature`` follows ``target``.

    Parameters
    ----------
    lineage : Lineage
    category : str
    feature : str
        A name in :data:`toolkit.phylogenesis.features.FEATURES`.
    target : Target
    count : int
        How many members to choose.
    tolerance : float
        Largest acceptable Kolmogorov-Smirnov distance between the chosen values and the
        target; while the pool cannot reach it, more candidates are grown.
    max_rounds : int
        At most this many rounds of growing more candidates.
    jobs : int, optional
        Worker processes for growing candidates.
    mapper : callable, optional
        ``mapper(fn, items, label) -> list`` replacing ``jobs`` local processes.
    """
    from toolkit.parallel import mapper_for
    from toolkit.phylogenesis.features import FEATURES, measure

    if category not in lineage.categories:
        raise InputError(f"category '{category}' is not in the lineage; expected one of "
                         f"{', '.join(lineage.categories)}")
    if feature not in FEATURES:
        raise InputError(f"unknown feature '{feature}'; expected one of {', '.join(FEATURES)}")
    if count < 1:
        raise InputError(f"count {count}; expected at least 1 member")
    pool = list(lineage.categories[category])
    values = [measure(lineage[m].mesh)[feature] for m in pool]
    grown = 0
    for _ in range(max_rounds):
        if len(pool) >= count and not shortfall(np.asarray(values), count, target, tolerance):
            break
        k = max(count // 2, 8)
        births = (_steered(lineage, pool, np.asarray(values), count, target, k)
                  or _more_candidates(lineage, pool, k))
        new = (mapper or mapper_for(jobs))(give_birth, births, "more candidates")
        lineage = _with(lineage, new, category)
        pool += [s.id for s in new]
        values += [measure(s.mesh)[feature] for s in new]
        grown += len(new)
    array = np.asarray(values, dtype=np.float64)
    if len(pool) < count:
        raise InputError(f"category '{category}' has {len(pool)} members after growing more; "
                         f"expected at least {count}")
    return Chosen(lineage, tuple(pool), array, select(array, count, target), grown)


@dataclass(frozen=True)
class Distinct:
    """The result of :func:`distinct_members`.

    Attributes
    ----------
    lineage : Lineage
        The lineage, with any candidates grown to fill the pool.
    members : tuple of str
        The chosen members, in pool order.
    nearest : (count,) float64
        Each chosen member's shape distance to its nearest chosen sibling.
    considered : int
        Candidates looked at (the category's members and those grown).
    grown : int
        Candidates grown because the pool held too few distinct ones.
    """

    lineage: Lineage
    members: tuple[str, ...]
    nearest: np.ndarray
    considered: int
    grown: int


def distinct_members(lineage: Lineage, category: str, count: int, least: float,
                     pool: list[str] | None = None, max_rounds: int = 6,
                     mapper: Mapper | None = None) -> Distinct:
    """Choose ``count`` members of ``category``, no two closer in shape than ``least``.

    Two candidates are too alike when their Procrustes distance
    (:func:`~toolkit.phylogenesis.similarity.procrustes_distance`, which needs meshes that
    correspond vertex for vertex) is below ``least``. Members are taken one at a time, each
    the candidate too alike to the fewest of those still eligible (ties: the first in
    ``pool`` order), and the others too alike to it are no longer eligible. While fewer than
    ``count`` are chosen, more candidates are grown (further children of the last
    generation's parents, continuing their seeds), at most ``max_rounds`` times.

    Parameters
    ----------
    lineage : Lineage
    category : str
    count : int
        How many members to choose.
    least : float
        Least Procrustes distance between any two chosen members (0: any members).
    pool : list of str, optional
        The candidates in the order to consider them; by default the category's members.
    max_rounds : int
        At most this many rounds of growing more candidates.
    mapper : callable, optional
        ``mapper(fn, items, label) -> list`` for growing candidates (one local process when
        omitted).

    Returns
    -------
    Distinct
        Fewer than ``count`` members when even the grown pool holds no more distinct ones;
        the caller decides whether that is an error.
    """
    from toolkit.parallel import mapper_for
    from toolkit.phylogenesis.similarity import procrustes_distance

    if category not in lineage.categories:
        raise InputError(f"category '{category}' is not in the lineage; expected one of "
                         f"{', '.join(lineage.categories)}")
    if count < 1:
        raise InputError(f"count {count}; expected at least 1 member")
    candidates = list(lineage.categories[category] if pool is None else pool)
    reference = lineage[candidates[0]].mesh
    apart = next((m for m in candidates[1:] if not lineage[m].mesh.corresponds(reference)),
                 None)
    if apart is not None:
        raise InputError(f"category '{category}': distinct members are compared vertex for "
                         f"vertex, but {apart} does not correspond to {candidates[0]} (its "
                         "cells divided apart); expected members grown without division "
                         "(the lineage's division_until before their generation)")
    # Shape distances between every two candidates, grown as candidates are.
    distances = np.zeros((0, 0))
    grown = 0
    for round_ in range(max_rounds + 1):
        known, meshes = len(distances), [lineage[m].mesh for m in candidates]
        distances = np.pad(distances, (0, len(candidates) - known))
        for i in range(known, len(candidates)):
            for j in range(i):
                distances[i, j] = distances[j, i] = procrustes_distance(meshes[i], meshes[j])
        chosen = _spread(distances < least, count)
        if len(chosen) == count or round_ == max_rounds:
            break
        # Children of the distinct members: each a mutation further from its cousins.
        first = max(lineage.recipe.division_until, lineage.recipe.first_generation)
        able = [lineage[candidates[i]] for i in chosen
                if lineage[candidates[i]].generation >= first]
        k = max(count // 2, 8)
        births = (_children(lineage, [able[j % len(able)] for j in range(k)],
                            max(lineage[m].generation for m in candidates)) if able
                  else _more_candidates(lineage, candidates, k))
        new = (mapper or mapper_for(1))(give_birth, births, "more distinct candidates")
        lineage = _with(lineage, new, category)
        candidates += [s.id for s in new]
        grown += len(new)
    among = distances[np.ix_(chosen, chosen)] + np.diag(np.full(len(chosen), np.inf))
    nearest = among.min(axis=1) if len(chosen) > 1 else np.full(len(chosen), np.inf)
    return Distinct(lineage, tuple(candidates[i] for i in chosen), nearest, len(candidates),
                    grown)


def _spread(close: np.ndarray, count: int) -> list[int]:
    """At most ``count`` candidates no two of which are ``close`` (a (k, k) bool matrix), in
    candidate order: each in turn the one close to the fewest still eligible (the first of
    those in candidate order), so that a candidate close to many does not shut them all out;
    the usual greedy rule for a large independent set."""
    close = close & ~np.eye(len(close), dtype=bool)
    eligible = np.ones(len(close), dtype=bool)
    chosen: list[int] = []
    while eligible.any() and len(chosen) < count:
        crowding = np.where(eligible, (close & eligible).sum(axis=1), len(close) + 1)
        i = int(np.argmin(crowding))
        chosen.append(i)
        eligible[i] = False
        eligible[close[i]] = False
    return sorted(chosen)


def _more_candidates(lineage: Lineage, pool: list[str], k: int) -> list[Birth]:
    """More children of the parents of the pool's last generation, continuing their seeds."""
    last = max(lineage[m].generation for m in pool)
    if last < lineage.recipe.first_generation:
        raise InputError("the category holds only the ancestor or founders; nothing to grow "
                         "more of")
    parents = list(dict.fromkeys(lineage[m].parent for m in pool
                                 if lineage[m].generation == last))
    plan = _plan(lineage.recipe, last)
    if last <= lineage.recipe.division_until:
        raise InputError("more candidates can only be grown in a generation without "
                         f"division (generation {last} divides); choose from a later one")
    taken = [int(s.id.split("-")[1]) for s in lineage.generation(last)]
    start = max(taken) + 1
    births = []
    for j in range(k):
        parent: Specimen = lineage[parents[j % len(parents)]]  # type: ignore[index]
        index = start + j
        births.append(Birth(id=f"G{last}-{index}", generation=last, parent=parent.id,
                            founder=parent.founder if last > 1 else f"G1-{index}",
                            mesh=parent.mesh, material=parent.material,
                            genotype=parent.genotype or lineage.recipe.genotype,
                            cycles=plan.cycles, seed=lineage.recipe.seed, index=index,
                            mutation=scaled(lineage.recipe.mutation, plan.mutation)))
    return births


def _steered(lineage: Lineage, pool: list[str], values: np.ndarray, count: int,
             target: Target, k: int) -> list[Birth]:
    """Children of the members nearest the values the target asks for beyond the pool's
    range, in the generation after each parent's; none while the pool spans the target."""
    from toolkit.phylogenesis.selection import target_quantiles

    low, high = float(values.min()), float(values.max())
    if not high > low:
        return []
    wanted = target_quantiles(target, values, count)
    beyond = np.maximum(low - wanted, wanted - high)
    order = np.argsort(-beyond, kind="stable")
    order = order[beyond[order] > 0][:k]
    recipe = lineage.recipe
    # A child of a parent from the last dividing generation on grows without division.
    first = max(recipe.division_until, recipe.first_generation)
    able = [i for i, m in enumerate(pool) if lineage[m].generation >= first]
    if len(order) == 0 or not able:
        return []
    parents = []
    for j in range(k):
        w = wanted[order[j % len(order)]]
        parents.append(lineage[pool[able[int(np.argmin(np.abs(values[able] - w)))]]])
    return _children(lineage, parents, max(lineage[m].generation for m in pool))


def _children(lineage: Lineage, parents: list[Specimen], last: int) -> list[Birth]:
    """A child of each of ``parents``, in the generation after its parent's, grown with the
    settings of generation ``last`` (the pool's last), each with the next free index of its
    generation."""
    plan = _plan(lineage.recipe, last)
    taken: dict[int, int] = {}
    for s in lineage.specimens:
        if SPECIMEN_ID.fullmatch(s.id):
            taken[s.generation] = max(taken.get(s.generation, -1), int(s.id.split("-")[1]))
    births = []
    for parent in parents:
        generation = parent.generation + 1
        index = taken.get(generation, -1) + 1
        taken[generation] = index
        births.append(Birth(id=f"G{generation}-{index}", generation=generation,
                            parent=parent.id, founder=parent.founder, mesh=parent.mesh,
                            material=parent.material,
                            genotype=parent.genotype or lineage.recipe.genotype,
                            cycles=plan.cycles, seed=lineage.recipe.seed, index=index,
                            mutation=scaled(lineage.recipe.mutation, plan.mutation)))
    return births


def _plan(recipe: Recipe, generation: int) -> Generation:
    """The settings a candidate of ``generation`` grows with: the recipe's own, or its last
    generation's for a generation steering added."""
    return recipe.plan(min(generation, recipe.first_generation + len(recipe.generations) - 1))


def _with(lineage: Lineage, new: list[Specimen], category: str) -> Lineage:
    categories = dict(lineage.categories)
    categories[category] = (*categories[category], *(s.id for s in new))
    return replace(lineage, specimens=(*lineage.specimens, *new), categories=categories)
