"""Counterbalanced assignments: balance, determinism, persistence, refusals."""

from __future__ import annotations

import threading
from collections import Counter
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from conftest import run_embryo
from toolkit.stimset import counterbalance as cb
from toolkit.stimset import sequences
from toolkit.stimset.manifest import Exemplar, Stimulus, StimulusSet, write_manifest


def make_set(folder: Path, categories: str = "KL", train: int = 6, test: int = 2
             ) -> StimulusSet:
    """A stimulus set of tiny flat images (what counterbalancing reads is the manifest)."""
    for sub in ("meshes", "images", "masks"):
        (folder / sub).mkdir(parents=True)
    exemplars, stimuli = [], []
    for c in categories:
        for i in range(train + test):
            eid, role = f"{c}-{i:02d}", "train" if i < train else "test"
            (folder / f"meshes/{eid}.obj").write_text(f"# {eid}\n")
            exemplars.append(Exemplar(eid, c, role, f"meshes/{eid}.obj"))
            sid = f"{eid}-v0"
            Image.new("L", (4, 4), i).save(folder / f"images/{sid}.png")
            Image.new("L", (4, 4), 255).save(folder / f"masks/{sid}.png")
            stimuli.append(Stimulus(sid, eid, c, role, f"images/{sid}.png",
                                    f"masks/{sid}.png"))
    return write_manifest(folder, "cb", 0, {}, list(categories), exemplars, stimuli)


def test_24_participants_are_balanced(tmp_path):
    stimset = make_set(tmp_path)
    design = cb.Design(keys=("f", "j"), blocks=3, seed=5)
    chosen = [cb.assignment(stimset, design, slot) for slot in range(24)]
    mappings = Counter(tuple(a.keys.items()) for a in chosen)
    orders = Counter(a.block_order for a in chosen)
    assert len(mappings) == 2 and set(mappings.values()) == {12}
    assert len(orders) == 6 and set(orders.values()) == {4}
    pairs = Counter((tuple(a.keys.items()), a.block_order) for a in chosen)
    assert len(pairs) == 12 and set(pairs.values()) == {2}
    # each key serves each category equally often
    assert Counter(a.keys["K"] for a in chosen) == {"f": 12, "j": 12}


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_williams_square_is_balanced(n):
    rows = cb.williams(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for position in range(n):  # every block in every position equally often
        assert set(Counter(r[position] for r in rows).values()) == {len(rows) // n}
    follows = Counter(p for r in rows for p in pairwise(r))
    assert len(follows) == n * (n - 1) and len(set(follows.values())) == 1


def test_three_categories_use_every_key_permutation(tmp_path):
    stimset = make_set(tmp_path, "ABC", train=4, test=1)
    design = cb.Design(keys=("a", "s", "d"), blocks=2)
    chosen = [cb.assignment(stimset, design, slot) for slot in range(12)]
    assert len({tuple(a.keys.values()) for a in chosen}) == 6
    assert cb.cycle(stimset, design) == 12


def test_an_assignment_covers_the_set_and_is_deterministic(tmp_path):
    stimset = make_set(tmp_path)
    design = cb.Design(blocks=2, seed=1)
    a = cb.assignment(stimset, design, 3)
    assert a == cb.assignment(stimset, design, 3)
    shown = [s for block in a.training for s in block]
    assert sorted(shown) == sorted(s.id for s in stimset.select(role="train"))
    for block in a.training:  # an equal share of each category in every block
        assert Counter(stimset.stimulus(s).category for s in block) == {"K": 3, "L": 3}
    assert sorted(a.test) == sorted(s.id for s in stimset.select(role="test"))
    orders = {cb.assignment(stimset, design, slot).training for slot in range(8)}
    assert len(orders) == 8  # trial orders differ between participants
    other_seed = cb.assignment(stimset, cb.Design(blocks=2, seed=2), 3)
    assert other_seed.training != a.training


def test_claim_takes_the_next_slot_and_refuses_a_reused_id(tmp_path):
    stimset = make_set(tmp_path)
    cb.prepare(stimset, cb.Design(blocks=2, seed=4), 4)
    first = cb.claim(stimset, "P01")
    second = cb.claim(stimset, "P02")
    assert (first.slot, second.slot) == (0, 1) and first.keys != second.keys
    assert cb.registry(stimset) == {"P01": 0, "P02": 1}
    with pytest.raises(cb.AssignmentError, match="'P01' already has slot 0"):
        cb.claim(stimset, "P01")
    assert cb.assigned(stimset, "P02") == second
    with pytest.raises(cb.AssignmentError, match="participant id"):
        cb.claim(stimset, "../x")


def test_sessions_starting_at_once_take_different_slots(tmp_path):
    stimset = make_set(tmp_path)
    slots: list[int] = []
    threads = [threading.Thread(target=lambda i=i: slots.append(cb.claim(stimset, f"S{i}").slot))
               for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(slots) == list(range(8))


def test_another_design_is_refused(tmp_path):
    stimset = make_set(tmp_path)
    cb.prepare(stimset, cb.Design(blocks=2), 2)
    with pytest.raises(cb.AssignmentError, match="different design"):
        cb.prepare(stimset, cb.Design(blocks=3), 2)


def test_bad_designs(tmp_path):
    stimset = make_set(tmp_path)
    with pytest.raises(cb.AssignmentError, match="one key per category"):
        cb.assignment(stimset, cb.Design(keys=("f", "j", "k")), 0)
    with pytest.raises(cb.AssignmentError, match="distinct"):
        cb.Design(keys=("f", "f"))
    with pytest.raises(cb.AssignmentError, match="at least one per block"):
        cb.assignment(stimset, cb.Design(blocks=7), 0)


def test_embryo_assign_writes_balanced_slots(tmp_path):
    stimset = make_set(tmp_path / "set")
    result = run_embryo("assign", str(stimset.root), "--participants", "24", "--blocks", "2")
    assert result.returncode == 0, result.stderr
    assert "K=f, L=j x12; K=j, L=f x12" in result.stdout
    assert len(list((stimset.root / "assignments").glob("slot-*.json"))) == 24
    assert np.all([p.stat().st_size > 0 for p in (stimset.root / "assignments").iterdir()])
    again = run_embryo("assign", str(stimset.root), "--participants", "4", "--blocks", "3")
    assert again.returncode == 2 and "different design" in again.stderr
    (stimset.root / "images" / "K-00-v0.png").write_bytes(b"tampered")
    refused = run_embryo("assign", str(stimset.root), "--participants", "2")
    assert refused.returncode == 2 and "does not match its manifest" in refused.stderr


def test_a_partial_cycle_is_still_close_to_balanced(tmp_path):
    stimset = make_set(tmp_path, "ABC", train=4, test=1)
    design = cb.Design(keys=("a", "s", "d"), blocks=2)
    first = [cb.assignment(stimset, design, slot) for slot in range(6)]
    assert len({tuple(a.keys.values()) for a in first}) == 6
    assert Counter(a.block_order for a in first) == {(0, 1): 3, (1, 0): 3}
    assert cb.williams(1) == [(0,)]


def test_sessions_use_the_recipe_design_without_embryo_assign(tmp_path):
    import json

    stimset = make_set(tmp_path, "ABC", train=4, test=1)
    manifest = json.loads((stimset.root / "manifest.json").read_text())
    manifest["recipe"] = {"set": {"counterbalance": {"keys": ["a", "s", "d"], "blocks": 2}}}
    (stimset.root / "manifest.json").write_text(json.dumps(manifest))
    from toolkit.stimset.manifest import load_set

    stimset = load_set(stimset.root)
    chosen = cb.claim(stimset, "P01")
    assert sorted(chosen.keys.values()) == ["a", "d", "s"]
    assert cb.load_design(stimset) == cb.Design(keys=("a", "s", "d"), blocks=2)


def test_a_refused_assign_writes_nothing_and_poisons_nothing(tmp_path, cli):
    stimset = make_set(tmp_path / "set")
    status, _, err = cli("assign", str(stimset.root), "--participants", "2", "--keys", "f")
    assert status == 2 and "one key per category" in err
    assert not (stimset.root / "assignments").exists()
    status, _, err = cli("assign", str(stimset.root), "--participants", "2", "--keys", "f,j")
    assert status == 0, err


def test_a_leftover_lock_file_is_no_lock_and_a_held_lock_dies_with_its_process(tmp_path):
    import subprocess
    import sys

    stimset = make_set(tmp_path / "set")
    (stimset.root / "assignments").mkdir()
    (stimset.root / "assignments" / ".lock").write_text("left by a killed session\n")
    assert cb.claim(stimset, "P01").slot == 0  # at once: a file is not a lock
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], "
         "os.O_RDONLY); fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); "
         "time.sleep(60)", str(stimset.root)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(cb.AssignmentError, match="locked by another process"):
            cb._locked(stimset, timeout=0.2).__enter__()
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    assert cb.claim(stimset, "P02").slot == 1  # the kernel dropped the killed holder's lock


# -- sequence constraints -----------------------------------------------------------------

def trials(counts: list[int], views: int) -> list[tuple[str, str]]:
    """(category, exemplar) for ``counts[c]`` exemplars of category c, ``views`` each."""
    return [(f"C{c}", f"C{c}-{e}") for c, n in enumerate(counts) for e in range(n)
            for _ in range(views)]


def runs_and_gaps(order: list[tuple[str, str]]) -> tuple[int, int | None]:
    labels = [c for c, _ in order]
    longest = max(sequences.longest_runs(labels).values())
    last: dict[str, int] = {}
    gap = None
    for position, (_, exemplar) in enumerate(order):
        if exemplar in last:
            between = position - last[exemplar] - 1
            gap = between if gap is None else min(gap, between)
        last[exemplar] = position
    return longest, gap


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(counts=st.lists(st.integers(1, 12), min_size=2, max_size=4),
       views=st.integers(1, 3), max_run=st.integers(0, 4), gap=st.integers(0, 3),
       seed=st.integers(0, 2**32 - 1))
def test_every_order_obeys_its_constraints_or_is_refused_for_a_reason(counts, views, max_run,
                                                                      gap, seed):
    items = trials(counts, views)
    rng = np.random.default_rng(seed)
    biggest = max(counts) * views
    others = len(items) - biggest
    try:
        order = sequences.constrained_order(items, rng, max_run, gap)
    except sequences.SequenceError as exc:
        message = str(exc)
        if "cannot be ordered" in message:  # impossible by counting: say so only then
            assert max_run and biggest > max_run * (others + 1)
        else:  # a search that found nothing: only with an exemplar gap to keep
            assert gap and "no order" in message
        return
    assert sorted(order) == list(range(len(items)))
    shown = [items[i] for i in order]
    longest, fewest = runs_and_gaps(shown)
    assert not max_run or longest <= max_run
    assert not gap or fewest is None or fewest >= gap
    if max_run and not gap:  # the run limit alone is refused only when impossible
        assert biggest <= max_run * (others + 1)


def test_constrained_assignments_continue_runs_across_blocks_and_print_their_statistics(
        tmp_path):
    stimset = make_set(tmp_path, categories="KLM", train=12, test=4)
    design = cb.Design(keys=("a", "s", "d"), blocks=3, seed=2, max_run=2, exemplar_gap=0)
    for slot in range(12):
        a = cb.assignment(stimset, design, slot)
        whole = [i.split("-")[0] for block in a.training for i in block]
        assert max(sequences.longest_runs(whole).values()) <= 2
        assert max(sequences.longest_runs([i.split("-")[0] for i in a.test]).values()) <= 2
        assert sorted(i for b in a.training for i in b) == sorted(
            s.id for s in stimset.select(role="train"))
    plain = cb.assignment(stimset, cb.Design(keys=("a", "s", "d"), blocks=3, seed=2), 0)
    again = cb.assignment(stimset, cb.Design(keys=("a", "s", "d"), blocks=3, seed=2), 0)
    assert plain == again  # designs without constraints keep their plain shuffles
    result = run_embryo("assign", str(tmp_path), "--participants", "12", "--keys", "a,s,d",
                        "--blocks", "3", "--max-run", "2")
    assert result.returncode == 0, result.stderr
    line = next(x for x in result.stdout.splitlines() if "sequences:" in x)
    assert "longest run K 2, L 2, M 2" in line and "K>L" in line


def test_an_impossible_run_limit_is_one_line_and_status_2(tmp_path):
    stimset = make_set(tmp_path / "a", train=8, test=2)
    with pytest.raises(sequences.SequenceError, match="cannot be ordered with max_run = 1"):
        sequences.constrained_order(trials([6, 2], 1), np.random.default_rng(0), 1, 0)
    result = run_embryo("assign", str(stimset.root), "--participants", "2", "--max-run", "0")
    assert result.returncode == 0
    bad = run_embryo("assign", str(stimset.root), "--participants", "2", "--max-run", "-1")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "max_run" in bad.stderr
