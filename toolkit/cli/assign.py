"""``embryo assign``: counterbalanced assignments for the participants of a stimulus set."""

from __future__ import annotations

import argparse
from collections import Counter
from itertools import pairwise
from pathlib import Path
from typing import Any

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "assign", help="write counterbalanced per-participant assignments",
        description="Write DIR/assignments/: the design and one slot-NNN.json per participant "
                    "(response key per category, training blocks in a balanced Latin-square "
                    "order, test order). The design comes from the recipe's [counterbalance] "
                    "table unless given here. Sessions then take the next free slot.")
    p.epilog = examples(
        "embryo assign stimuli/sets/pilot --participants 24",
        "embryo assign stimuli/sets/pilot --participants 8 --keys f,j --blocks 2 --seed 3")
    p.add_argument("folder", type=Path, metavar="DIR")
    p.add_argument("--participants", type=int, required=True, help="slots to write")
    p.add_argument("--keys", help="response keys, one per category, comma-separated (f,j)")
    p.add_argument("--blocks", type=int, help="training blocks")
    p.add_argument("--seed", type=int, help="seed of the trial orders")
    p.add_argument("--max-run", type=int,
                   help="most trials of one category in a row (0: any)")
    p.add_argument("--exemplar-gap", type=int,
                   help="least other trials between two images of one exemplar (0: any)")
    p.add_argument("--folds", type=int,
                   help="deal each category's exemplars into this many folds and rotate "
                        "which train and which test (0: the manifest's roles)")
    p.add_argument("--test-folds", type=int, help="folds each participant is tested on (1)")
    p.add_argument("--block-sizes",
                   help="training trials per block, comma-separated (default: as equal as "
                        "the counts allow)")
    p.add_argument("--carryover", action=argparse.BooleanOptionalAction, default=None,
                   help="every category follows every category equally often in each block "
                        "and the test")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.stimset import counterbalance as cb
    from toolkit.stimset.manifest import load_set, require_intact

    stimset = load_set(args.folder)
    require_intact(stimset)
    design = cb.recipe_design(stimset)
    changes = {}
    if args.keys is not None:
        changes["keys"] = tuple(k.strip() for k in args.keys.split(","))
    if args.blocks is not None:
        changes["blocks"] = args.blocks
    if args.block_sizes is not None:
        changes["block_sizes"] = tuple(_integers(args.block_sizes, "--block-sizes"))
    for option in ("seed", "max_run", "exemplar_gap", "folds", "test_folds", "carryover"):
        if getattr(args, option) is not None:
            changes[option] = getattr(args, option)
    design = cb.Design.from_dict({**design.to_dict(), **changes}, "counterbalance")
    paths = cb.prepare(stimset, design, args.participants)
    chosen = [cb.assignment(stimset, design, slot) for slot in range(args.participants)]
    mappings = Counter(", ".join(f"{c}={k}" for c, k in a.keys.items()) for a in chosen)
    orders = Counter("-".join(map(str, a.block_order)) for a in chosen)
    say(f"{paths[0].parent}: {len(paths)} assignments; one cycle is "
        f"{cb.cycle(stimset, design)} participants")
    say("  keys: " + "; ".join(f"{m} x{n}" for m, n in sorted(mappings.items())))
    say("  block orders: " + "; ".join(f"{o} x{n}" for o, n in sorted(orders.items())))
    say("  " + _roles(chosen, cb.cycle(stimset, design)))
    say("  " + _sequences(stimset, chosen))
    return 0


def _integers(text: str, option: str) -> list[int]:
    from toolkit.errors import InputError

    try:
        return [int(x) for x in text.split(",")]
    except ValueError:
        raise InputError(f"{option} {text!r}; expected integers separated by commas, such as "
                         "40,40") from None


def _roles(chosen: list[Any], cycle: int) -> str:
    """How many of these participants train and test on each exemplar."""
    train: Counter[str] = Counter()
    test: Counter[str] = Counter()
    for a in chosen:
        for exemplar, role in a.roles.items():
            (train if role == "train" else test)[exemplar] += 1
    shares = Counter(f"{train[e]}/{test[e]}" for e in chosen[0].roles)
    table = "; ".join(f"{share} x{n}" for share, n in sorted(shares.items()))
    whole = "" if len(chosen) % cycle == 0 else f", part of a cycle of {cycle}"
    return (f"roles (training/test participants per exemplar, over {len(chosen)}{whole}): "
            f"{table}")


def _sequences(stimset: Any, chosen: list[Any]) -> str:
    """The sequence statistics over these assignments: runs, gaps, transitions, and the
    largest spread of the pair counts within one order (a block or a test)."""
    from toolkit.stimset.sequences import longest_runs, transitions

    of = {s.id: s for s in stimset.stimuli}
    runs: dict[str, int] = {}
    gap: int | None = None
    pairs: Counter[tuple[str, str]] = Counter()
    spread = 0
    for a in chosen:
        for order in (*a.training, a.test):
            counted = transitions([of[i].category for i in order], list(stimset.categories))
            spread = max(spread, max(counted.values()) - min(counted.values()))
        for phase in ([i for block in a.training for i in block], list(a.test)):
            labels = [of[i].category for i in phase]
            for c, n in longest_runs(labels).items():
                runs[c] = max(runs.get(c, 0), n)
            pairs.update(pairwise(labels))
            last: dict[str, int] = {}
            for position, i in enumerate(phase):
                e = of[i].exemplar
                if e in last:
                    between = position - last[e] - 1
                    gap = between if gap is None else min(gap, between)
                last[e] = position
    longest = ", ".join(f"{c} {n}" for c, n in sorted(runs.items()))
    counts = ", ".join(f"{a}>{b} {n}" for (a, b), n in sorted(pairs.items()))
    fewest = "no exemplar shown twice" if gap is None else f"fewest trials between two " \
        f"images of one exemplar {gap}"
    return (f"sequences: longest run {longest}; {fewest}; transitions {counts}; "
            f"within any one block or test the pair counts differ by at most {spread}")
