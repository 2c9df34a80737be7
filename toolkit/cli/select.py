"""``embryo select``: choose category members so that a feature follows a target distribution."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "select", help="choose category members to reach a feature distribution",
        description="Choose COUNT members of a lineage's CATEGORY whose FEATURE follows a "
                    "target distribution (e.g. bimodal size: mid-sized objects left out), "
                    "growing more candidates when the category has too few. The lineage is "
                    "regrown from its recipe (and checked against its files); OUT receives "
                    "the lineage with any new candidates, selection.json and "
                    "distribution.png.")
    p.epilog = examples(
        "embryo select lineage/ --category K --feature size --target bimodal --count 30 --out "
        "sizes/",
        "embryo select lineage/ --category L --feature elongation --target uniform --count 20 "
        "--out long/")
    p.add_argument("lineage", type=Path, metavar="LINEAGE",
                   help="lineage.json or the folder that holds it")
    p.add_argument("--category", required=True)
    p.add_argument("--feature", default="size", help="feature to shape (default: size)")
    p.add_argument("--target", default="bimodal",
                   choices=("uniform", "normal", "bimodal", "histogram"),
                   help="target distribution (default bimodal)")
    p.add_argument("--target-file", type=Path, help="TOML with the target's settings")
    p.add_argument("--count", type=int, required=True, help="members to choose")
    p.add_argument("--tolerance", type=float, default=0.1,
                   help="largest Kolmogorov-Smirnov distance accepted (default 0.1)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(run=run)


def _target(args: argparse.Namespace) -> Any:
    from toolkit.errors import InputError
    from toolkit.params import read_toml
    from toolkit.phylogenesis.selection import Target

    if args.target_file is None:
        return Target(kind=args.target)
    data = read_toml(args.target_file, "target")
    try:
        return Target.from_dict({"kind": args.target, **data})
    except InputError as exc:
        raise InputError(f"{args.target_file}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    from toolkit.cli.inputs import lineage_inputs, load_lineage
    from toolkit.errors import InputError
    from toolkit.io import folder_out, staged, write_text
    from toolkit.phylogenesis.distribution import select_members
    from toolkit.phylogenesis.lineage import Recipe, evolve, save
    from toolkit.phylogenesis.selection import bimodality_coefficient, mid_dip, plot_distribution

    if not 0.0 < args.tolerance <= 1.0:
        raise InputError(f"--tolerance {args.tolerance}; expected a value in (0, 1]")
    if args.count < 1:
        raise InputError(f"--count {args.count}; expected at least 1")
    folder_out(args.out)
    target = _target(args)
    data, _ = load_lineage(args.lineage)
    recipe = Recipe.from_dict(data["recipe"])
    lineage = evolve(recipe, jobs=args.jobs)
    stored = {r["id"]: r["sha256"] for r in data["specimens"]}
    chosen = select_members(lineage, args.category, args.feature, target, args.count,
                            tolerance=args.tolerance, jobs=args.jobs)
    with staged(args.out, inputs=lineage_inputs(args.lineage, data)) as stage:
        path = save(chosen.lineage, stage)
        regrown = {r["id"]: r["sha256"] for r in json.loads(path.read_text())["specimens"]}
        differs = [i for i, h in stored.items() if regrown.get(i) != h]
        if differs:
            raise InputError(f"{args.lineage}: regrowing its recipe gave a different specimen "
                             f"{differs[0]} (was it made by another toolkit version?); "
                             "expected the same meshes")
        before, after = chosen.values, chosen.values[chosen.selection.indices]
        plot_distribution(before, after, args.feature, stage / "distribution.png", target)
        report = {
            "category": args.category, "feature": args.feature, "target": target.to_dict(),
            "count": args.count, "pool": len(chosen.pool), "grown": chosen.grown,
            "ks_distance": round(float(chosen.selection.distance), 6),
            "members": chosen.members,
            "values": {m: round(float(v), 9) for m, v in zip(chosen.pool, chosen.values,
                                                               strict=True)},
            "pool_statistics": _stats(before, bimodality_coefficient, mid_dip),
            "selected_statistics": _stats(after, bimodality_coefficient, mid_dip),
        }
        write_text(stage / "selection.json",
                   json.dumps(report, indent=2, sort_keys=True) + "\n")
    s = report["selected_statistics"]
    bc = s["bimodality_coefficient"]
    say(f"{args.out}/selection.json: {args.count} of {len(chosen.pool)} ({chosen.grown} "
        f"grown); KS {report['ks_distance']:.3f}; mid-dip {s['mid_dip']:.2f}, bimodality "
        f"coefficient {'n/a (4 or more members needed)' if bc is None else f'{bc:.2f}'}")
    return 0


def _stats(values: np.ndarray, bc: Callable[[np.ndarray], float],
           dip: Callable[[np.ndarray], float]) -> dict[str, Any]:
    return {"n": len(values), "mean": round(float(values.mean()), 9),
            "sd": round(float(values.std()), 9),
            "bimodality_coefficient": round(float(bc(values)), 6) if len(values) > 3 else None,
            "mid_dip": round(float(dip(values)), 6)}
