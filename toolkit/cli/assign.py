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
    for option in ("seed", "max_run", "exemplar_gap"):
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
    say("  " + _sequences(stimset, chosen))
    return 0


def _sequences(stimset: Any, chosen: list[Any]) -> str:
    """The sequence statistics over these assignments: runs, gaps, transitions."""
    from toolkit.stimset.counterbalance import longest_runs

    of = {s.id: s for s in stimset.stimuli}
    runs: dict[str, int] = {}
    gap: int | None = None
    transitions: Counter[tuple[str, str]] = Counter()
    for a in chosen:
        for phase in ([i for block in a.training for i in block], list(a.test)):
            labels = [of[i].category for i in phase]
            for c, n in longest_runs(labels).items():
                runs[c] = max(runs.get(c, 0), n)
            transitions.update(pairwise(labels))
            last: dict[str, int] = {}
            for position, i in enumerate(phase):
                e = of[i].exemplar
                if e in last:
                    between = position - last[e] - 1
                    gap = between if gap is None else min(gap, between)
                last[e] = position
    longest = ", ".join(f"{c} {n}" for c, n in sorted(runs.items()))
    pairs = ", ".join(f"{a}>{b} {n}" for (a, b), n in sorted(transitions.items()))
    fewest = "no exemplar shown twice" if gap is None else f"fewest trials between two " \
        f"images of one exemplar {gap}"
    return f"sequences: longest run {longest}; {fewest}; transitions {pairs}"
