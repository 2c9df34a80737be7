"""Rotating roles, block sizes and carry-over balance, over whole counterbalancing cycles."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import run_embryo
from toolkit.stimset import counterbalance as cb
from toolkit.stimset import sequences
from toolkit.stimset.manifest import Exemplar, Stimulus, StimulusSet

KEYS = ("a", "s", "d", "f")


def paper_set(counts: list[int], views: int = 1, train: float = 0.5) -> StimulusSet:
    """A stimulus set held in memory only (counterbalancing reads nothing but its records):
    ``counts[c]`` exemplars of category c, the first ``train`` share of them training ones."""
    categories = tuple("KLMN"[: len(counts)])
    exemplars, stimuli = [], []
    for c, n in zip(categories, counts, strict=True):
        for i in range(n):
            eid, role = f"{c}-{i:02d}", "train" if i < max(1, round(train * n)) else "test"
            exemplars.append(Exemplar(eid, c, role, f"meshes/{eid}.obj"))
            stimuli += [Stimulus(f"{eid}-v{v}", eid, c, role, f"images/{eid}-v{v}.png",
                                 f"masks/{eid}-v{v}.png") for v in range(views)]
    return StimulusSet(Path("/nowhere"), "paper", 0, "0", {}, categories, tuple(exemplars),
                       tuple(stimuli), {}, "0" * 64)


def roles_over(stimset: StimulusSet, design: cb.Design, participants: int
               ) -> tuple[Counter[str], Counter[str], list[cb.Assignment]]:
    chosen = [cb.assignment(stimset, design, slot) for slot in range(participants)]
    train = Counter(e for a in chosen for e, role in a.roles.items() if role == "train")
    test = Counter(e for a in chosen for e, role in a.roles.items() if role == "test")
    return train, test, chosen


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(k=st.integers(2, 4), per_fold=st.integers(1, 3), folds=st.integers(2, 5),
       data=st.data())
def test_over_a_cycle_every_exemplar_trains_and_tests_equally_often(k, per_fold, folds, data):
    test_folds = data.draw(st.integers(1, folds - 1))
    blocks = data.draw(st.integers(1, 3))
    carryover = data.draw(st.booleans())
    max_run = data.draw(st.sampled_from([0, 2, 3]))
    # carry-over balance needs equal categories in every order: whole folds, equal counts
    spare = [0] * k if carryover else [data.draw(st.integers(0, folds - 1)) for _ in range(k)]
    stimset = paper_set([per_fold * folds + n for n in spare], views=blocks)
    design = cb.Design(keys=KEYS[:k], blocks=blocks, folds=folds, test_folds=test_folds,
                       max_run=max_run, carryover=carryover)
    cycle = cb.cycle(stimset, design)
    train, test, chosen = roles_over(stimset, design, cycle)
    every = [e.id for e in stimset.exemplars]
    assert {test[e] for e in every} == {cycle * test_folds // folds}
    assert {train[e] for e in every} == {cycle - cycle * test_folds // folds}
    # every mapping x block order x rotation exactly once
    combos = {(tuple(a.keys.values()), a.block_order, a.rotation) for a in chosen}
    assert len(combos) == cycle
    for a in chosen:  # each participant trains and tests on what their roles say, once each
        trained = [i for block in a.training for i in block]
        assert sorted(trained + list(a.test)) == sorted(s.id for s in stimset.stimuli)
        assert {i.rsplit("-", 1)[0] for i in a.test} == {
            e for e, role in a.roles.items() if role == "test"}
        for category in stimset.categories:  # every fold holds every category
            assert any(i.startswith(category) for i in a.test)
        labels = [[i[0] for i in order] for order in (*a.training, a.test)]
        if max_run:  # across block boundaries too
            training = [c for order in labels[:-1] for c in order]
            assert max(sequences.longest_runs(training).values()) <= max_run
            assert max(sequences.longest_runs(labels[-1]).values()) <= max_run
        if carryover:
            for order in labels:
                counted = sequences.transitions(order, list(stimset.categories))
                assert max(counted.values()) - min(counted.values()) <= 1


def test_a_partial_cycle_balances_mappings_orders_and_rotations_pairwise():
    stimset = paper_set([6, 6], views=2)
    design = cb.Design(blocks=2, folds=2)
    first = [cb.combination(stimset, design, slot) for slot in range(4)]
    # a half fraction of the 2 x 2 x 2 design: every pair of factors balanced
    for i, j in ((0, 1), (0, 2), (1, 2)):
        pairs = Counter((str(f[i]), str(f[j])) for f in first)
        assert len(pairs) == 4


def test_roles_are_recorded_and_checked_by_the_session(tmp_path):
    from toolkit.experiment.config import Config
    from toolkit.experiment.design import ScheduleError, check_assignment

    stimset = paper_set([6, 6], views=2)
    a = cb.assignment(stimset, cb.Design(folds=3), 2)
    assert a.rotation == 1 and cb.Assignment.from_dict(a.to_dict()) == a
    check_assignment(stimset, a, Config())
    wrong = cb.Assignment(**{**a.__dict__, "roles": {**a.roles, "K-00": "spare"}})
    with pytest.raises(ScheduleError, match="exemplar 'K-00' the role 'spare'"):
        check_assignment(stimset, wrong, Config())
    fixed = cb.assignment(stimset, cb.Design(), 2)  # no folds: the manifest's roles
    assert fixed.roles == {e.id: e.role for e in stimset.exemplars}


def test_folds_refuse_what_cannot_rotate():
    with pytest.raises(cb.AssignmentError, match="'folds' = 1"):
        cb.Design(folds=1)
    with pytest.raises(cb.AssignmentError, match="'test_folds' = 3 of 3 folds"):
        cb.Design(folds=3, test_folds=3)
    with pytest.raises(cb.AssignmentError, match="without folds"):
        cb.Design(test_folds=2)
    with pytest.raises(cb.AssignmentError, match="category 'L' has 2 exemplars; expected at "
                                                 "least one per fold"):
        cb.assignment(paper_set([6, 2]), cb.Design(folds=3), 0)
    uneven = paper_set([6, 6], views=2)
    uneven = StimulusSet(**{**uneven.__dict__, "stimuli": uneven.stimuli[:-1]})
    with pytest.raises(cb.AssignmentError, match="each needs as many images; K-00 has 2 and "
                                                 "L-05 1"):
        cb.assignment(uneven, cb.Design(folds=2), 0)


@pytest.mark.parametrize("sizes", [(), (5, 9, 10)])
def test_blocks_are_as_equal_as_the_counts_allow_or_as_given(sizes):
    stimset = paper_set([8, 8, 11], views=1, train=0.9)  # 7 + 7 + 10 training trials
    design = cb.Design(keys=KEYS[:3], blocks=3, block_sizes=sizes)
    a = cb.assignment(stimset, design, 0)
    dealt = [len(block) for block in a.training]
    wanted = list(sizes) or [8, 8, 8]
    assert sorted(dealt) == sorted(wanted)
    for block in a.training:  # each block its share of every category, within one
        for category, n in (("K", 7), ("L", 7), ("M", 10)):
            share = n * len(block) / 24
            assert abs(sum(i.startswith(category) for i in block) - share) < 1
    with pytest.raises(cb.AssignmentError, match="adds up to 20; expected the 24 training"):
        cb.assignment(stimset, cb.Design(keys=KEYS[:3], blocks=3, block_sizes=(5, 5, 10)), 0)
    with pytest.raises(cb.AssignmentError, match="expected 3 sizes"):
        cb.Design(blocks=3, block_sizes=(12, 12))


@settings(max_examples=80, deadline=None, derandomize=True, database=None)
@given(k=st.integers(2, 4), m=st.integers(1, 14), views=st.integers(1, 2),
       max_run=st.sampled_from([0, 2, 3, 4]), seed=st.integers(0, 2**32 - 1))
def test_carryover_orders_balance_every_pair_within_one(k, m, views, max_run, seed):
    items = [(f"C{c}", f"C{c}-{e}") for c in range(k) for e in range(m) for _ in range(views)]
    rng = np.random.default_rng(seed)
    order = sequences.constrained_order(items, rng, max_run, 0, carryover=True)
    labels = [items[i][0] for i in order]
    assert sorted(order) == list(range(len(items)))
    assert Counter(labels) == Counter(c for c, _ in items)
    counted = sequences.transitions(labels, sorted({c for c, _ in items}))
    assert max(counted.values()) - min(counted.values()) <= 1
    assert not max_run or max(sequences.longest_runs(labels).values()) <= max_run


def test_carryover_needs_equal_categories_and_a_run_limit_above_one():
    items = [("K", "K-0"), ("K", "K-1"), ("L", "L-0")]
    with pytest.raises(sequences.SequenceError, match="as many trials of every category"):
        sequences.constrained_order(items, np.random.default_rng(0), carryover=True)
    with pytest.raises(cb.AssignmentError, match="carryover"):
        cb.Design(carryover=True, max_run=1)


def test_embryo_assign_prints_role_balance_and_carryover(tmp_path):
    from test_counterbalance import make_set

    stimset = make_set(tmp_path / "set", train=8, test=4)  # 12 exemplars a category, 1 view
    result = run_embryo("assign", str(stimset.root), "--participants", "12", "--folds", "3",
                        "--carryover", "--max-run", "3")
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "one cycle is 12 participants" in out
    assert "roles (training/test participants per exemplar, over 12): 8/4 x24" in out
    assert "pair counts differ by at most 1" in out
    other = make_set(tmp_path / "other", train=8, test=4)
    partial = run_embryo("assign", str(other.root), "--participants", "5", "--folds", "3")
    assert partial.returncode == 0, partial.stderr
    # rotations 0, 0, 1, 1, 1: the third fold has not been tested yet
    assert "over 5, part of a cycle of 12): 2/3 x8; 3/2 x8; 5/0 x8" in partial.stdout
    bad = run_embryo("assign", str(tmp_path / "set"), "--participants", "2",
                     "--block-sizes", "4,x")
    assert bad.returncode == 2 and "--block-sizes '4,x'" in bad.stderr


def test_carryover_keeps_categories_equal_in_every_block_when_counts_are_odd():
    stimset = paper_set([10, 10], views=1)  # 5 training images a category, 2 blocks
    a = cb.assignment(stimset, cb.Design(blocks=2, carryover=True, max_run=3), 0)
    for block in a.training:  # 3 + 3 and 2 + 2: the block sizes give way, not the balance
        counts = Counter(i[0] for i in block)
        assert counts["K"] == counts["L"]
        pairs = sequences.transitions([i[0] for i in block], ["K", "L"])
        assert max(pairs.values()) - min(pairs.values()) <= 1
    assert sorted(len(b) for b in a.training) == [4, 6]
    plain = cb.assignment(stimset, cb.Design(blocks=2), 0)  # without: sizes equal, 5 and 5
    assert [len(b) for b in plain.training] == [5, 5]
