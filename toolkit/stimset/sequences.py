"""Trial orders under sequence constraints: run limits, exemplar gaps, carry-over balance.

A lab shuffles its trials, but not any shuffle will do: a long run of one category teaches
the participant a response habit, two views of one exemplar in a row turn recognition into
a match to the last image, and when one category mostly follows another, the response on a
trial carries over into the next. :func:`constrained_order` draws a random order that keeps

- ``max_run``: at most this many trials of one category in a row;
- ``exemplar_gap``: at least this many other trials between two images of one exemplar;
- ``carryover``: every category follows every category (itself included) equally often,
  within one (a *type 1, index 1* sequence in the sense of Nonyane & Theobald 2007, of which
  a de Bruijn sequence of order 2 is the shortest).

Carry-over balanced category sequences are Eulerian trails of the complete directed graph
with loops on the categories, each ordered pair an edge of multiplicity ``m // K`` or one
more (``m`` trials of each of ``K`` categories), less one edge of the larger multiplicity, so
the ``n - 1`` transitions of ``n`` trials count ``m // K`` or ``m // K + 1`` per pair (one
less for one pair when ``K`` divides ``m``). :func:`balanced_categories` walks them run by
run, so that a run limit is kept by construction rather than by luck.
"""

from __future__ import annotations

from collections import Counter
from itertools import pairwise

import numpy as np

from toolkit.errors import InputError

ORDER_ATTEMPTS = 200
"""Fresh starts :func:`constrained_order` makes before it gives up on a design."""

Trial = tuple[str, str]
"""(category, exemplar) of one trial."""


class SequenceError(InputError):
    """Sequence constraints that no order of the trials can obey (or none was found)."""


def constrained_order(items: list[Trial], rng: np.random.Generator, max_run: int = 0,
                      exemplar_gap: int = 0, before: list[Trial] | None = None,
                      carryover: bool = False) -> list[int]:
    """A random order of ``items`` that obeys the sequence constraints.

    Parameters
    ----------
    items : list of (category, exemplar)
        The trials to order.
    rng : numpy.random.Generator
        Draws the order (a pure function of its state).
    max_run : int
        At most this many trials of one category in a row (0: any).
    exemplar_gap : int
        At least this many other trials between two trials of one exemplar (0: any).
    before : list of (category, exemplar), optional
        Trials already shown just before (earlier blocks): runs and gaps continue from them.
    carryover : bool
        Every ordered pair of categories (a category and itself too) follows as often as any
        other, within one; needs as many trials of every category.

    Returns
    -------
    list of int
        Indices into ``items``, in presentation order.

    Raises
    ------
    SequenceError
        When no order can obey the constraints (a category too many for its run limit,
        unequal categories under carry-over balance), or none was found in
        :data:`ORDER_ATTEMPTS` random starts.

    Each trial is drawn at random from those that break no constraint and leave the rest
    arrangeable under the run limit (each category at most ``max_run`` times one more than
    the trials of other categories left); under carry-over balance the category of each trial
    is fixed first by :func:`balanced_categories`. A start that runs into a dead end (an
    exemplar's gap, a run in the drawn categories) is abandoned for a fresh one.
    """
    tail = list(before or [])
    counts = Counter(category for category, _ in items)
    if max_run and not _arrangeable(counts, *_run_at_end(tail), max_run):
        biggest = max(counts, key=lambda c: counts[c])
        raise SequenceError(
            f"{counts[biggest]} trials of category '{biggest}' among {len(items)} cannot be "
            f"ordered with max_run = {max_run} (at most {max_run} in a row needs at least "
            f"{-(-counts[biggest] // max_run) - 1} trials of other categories between them); "
            "expected a larger max_run or more even categories")
    if carryover and len(set(counts.values())) > 1:
        shares = ", ".join(f"{c} {n}" for c, n in sorted(counts.items()))
        raise SequenceError(f"carry-over balance needs as many trials of every category in "
                            f"each order; these {len(items)} trials have {shares}")
    if carryover and max_run == 1 and len(items) > len(counts):
        raise SequenceError("carry-over balance has each category follow itself too, so it "
                            "cannot keep max_run = 1; expected max_run 0 or at least 2")
    for _ in range(ORDER_ATTEMPTS):
        pattern = None
        if carryover:
            pattern = balanced_categories(counts, rng, max_run)
            if pattern is None or (max_run and _longest(tail, pattern) > max_run):
                continue
        order = _attempt(items, rng, max_run, exemplar_gap, tail, Counter(counts), pattern)
        if order is not None:
            return order
    wanted = f"max_run = {max_run}, exemplar_gap = {exemplar_gap}" + (
        " and carry-over balance" if carryover else "")
    raise SequenceError(f"no order of {len(items)} trials found with {wanted} in "
                        f"{ORDER_ATTEMPTS} attempts; expected a smaller exemplar_gap (fewer "
                        "views per exemplar) or a larger max_run")


def balanced_categories(counts: Counter[str], rng: np.random.Generator, max_run: int = 0
                        ) -> list[str] | None:
    """A random category sequence with these (equal) counts, its transitions balanced within
    one, and no run longer than ``max_run`` (0: any).

    Returns ``None`` when the drawn pair multiplicities cannot be walked (some category
    unreachable, or too many repeats of one for its run limit); draw again.

    The walk is made run by run: a category with ``T`` repeats (transitions to itself) in
    ``m`` trials has ``m - T`` runs, whose lengths are a random composition of ``m`` into
    parts of at most ``max_run``; the runs follow one another along a random Eulerian trail
    of the transitions between different categories (Hierholzer's algorithm over shuffled
    edges).
    """
    labels = sorted(counts)
    k, m = len(labels), counts[labels[0]]
    if k == 1:
        return None if max_run and m > max_run else labels * m
    base, extra = divmod(m, k)
    # ``extra`` more edges out of and into every category: a shuffled circulant 0/1 matrix.
    circulant = np.zeros((k, k), dtype=int)
    for shift in range(extra):
        circulant[np.arange(k), (np.arange(k) + shift) % k] = 1
    edges = base + circulant[rng.permutation(k)][:, rng.permutation(k)]
    # The sequence is the circuit of these edges less one closing edge (a, b) of the larger
    # multiplicity, so every pair keeps base or base + 1: it starts with b and ends with a.
    a, b = _pick(np.argwhere(edges == edges.max()), rng)
    edges[a, b] -= 1
    runs = m - np.diag(edges)
    if runs.min() < 1 or (max_run and (runs * max_run).min() < m):
        return None
    between = edges - np.diag(np.diag(edges))
    out = [[j for j in range(k) for _ in range(between[i, j])] for i in range(k)]
    for targets in out:
        rng.shuffle(targets)
    stack, trail = [int(b)], []
    while stack:  # Hierholzer: walk until stuck, then back out, splicing sub-trails in
        if out[stack[-1]]:
            stack.append(out[stack[-1]].pop())
        else:
            trail.append(stack.pop())
    trail.reverse()
    if len(trail) != runs.sum():  # a part of the graph the walk never reached
        return None
    lengths = [_composition(m, int(r), max_run or m, rng) for r in runs]
    sequence: list[str] = []
    for category in trail:
        sequence += [labels[category]] * lengths[category].pop()
    return sequence


def _pick(rows: np.ndarray, rng: np.random.Generator) -> tuple[int, int]:
    a, b = rows[int(rng.integers(len(rows)))]
    return int(a), int(b)


def _composition(total: int, parts: int, most: int, rng: np.random.Generator) -> list[int]:
    """``parts`` random positive integers of at most ``most`` that add up to ``total``."""
    sizes = [1] * parts
    for _ in range(total - parts):
        room = [i for i, size in enumerate(sizes) if size < most]
        sizes[room[int(rng.integers(len(room)))]] += 1
    return sizes


def _run_at_end(shown: list[Trial]) -> tuple[str | None, int]:
    """The category of the last trial shown and how many of it end the sequence."""
    if not shown:
        return None, 0
    last, run = shown[-1][0], 0
    for category, _ in reversed(shown):
        if category != last:
            break
        run += 1
    return last, run


def _longest(tail: list[Trial], pattern: list[str]) -> int:
    return max(longest_runs([c for c, _ in tail] + pattern).values())


def _arrangeable(counts: Counter[str], last: str | None, run: int, max_run: int) -> bool:
    """Whether trials in these ``counts`` can follow a run of ``run`` trials of ``last``
    without any category running longer than ``max_run``: each category needs a trial of
    another between every ``max_run`` of its own (the first ``max_run - run`` of ``last``)."""
    total = sum(counts.values())
    for category, n in counts.items():
        first = max_run - run if category == last else max_run
        if n > first + max_run * (total - n):
            return False
    return True


def _attempt(items: list[Trial], rng: np.random.Generator, max_run: int, exemplar_gap: int,
             tail: list[Trial], counts: Counter[str], pattern: list[str] | None
             ) -> list[int] | None:
    shown = list(tail)
    seen = {exemplar: len(shown) - 1 - i for i, (_, exemplar) in enumerate(reversed(shown))}
    left = list(range(len(items)))
    order: list[int] = []
    while left:
        last, run = _run_at_end(shown)
        allowed = []
        for i in left:
            category, exemplar = items[i]
            if pattern is not None and category != pattern[len(order)]:
                continue
            if exemplar_gap and exemplar in seen and len(shown) - seen[exemplar] <= exemplar_gap:
                continue
            if max_run and pattern is None:
                if category == last and run >= max_run:
                    continue
                counts[category] -= 1
                ok = _arrangeable(counts, category, run + 1 if category == last else 1,
                                  max_run)
                counts[category] += 1
                if not ok:
                    continue
            allowed.append(i)
        if not allowed:
            return None
        pick = allowed[int(rng.integers(len(allowed)))]
        left.remove(pick)
        order.append(pick)
        category, exemplar = items[pick]
        counts[category] -= 1
        seen[exemplar] = len(shown)
        shown.append(items[pick])
    return order


def longest_runs(sequence: list[str]) -> dict[str, int]:
    """The longest run of each label in ``sequence``."""
    out: dict[str, int] = {}
    run = 0
    for i, label in enumerate(sequence):
        run = run + 1 if i and sequence[i - 1] == label else 1
        out[label] = max(out.get(label, 0), run)
    return out


def transitions(sequence: list[str], labels: list[str] | None = None
                ) -> Counter[tuple[str, str]]:
    """How often each ordered pair of labels follows in ``sequence`` (every pair of
    ``labels`` present, zero counts too)."""
    counted = Counter(pairwise(sequence))
    for a in labels or []:
        for b in labels or []:
            counted.setdefault((a, b), 0)
    return counted
