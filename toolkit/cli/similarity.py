"""``embryo similarity``: how far apart a lineage's categories are, and is it the genealogy?"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "similarity", help="category similarity by hierarchical clustering",
        description="Cluster the members of a lineage's categories by shape and write "
                    "OUT/similarity.json (within- and between-category distances, the height "
                    "at which categories merge, the cophenetic correlation with the true "
                    "family tree) and OUT/dendrogram.png.")
    p.epilog = examples(
        "embryo similarity lineage/ --out similarity/",
        "embryo similarity lineage/ --method descriptor --linkage complete --out similarity-d2/")
    p.add_argument("lineage", type=Path, metavar="LINEAGE",
                   help="lineage.json or the folder that holds it")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--method", choices=("auto", "procrustes", "descriptor"), default="auto",
                   help="shape distance (auto: procrustes when all meshes correspond)")
    p.add_argument("--linkage", choices=("average", "complete", "single", "weighted"),
                   default="average", help="hierarchical clustering linkage")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.cli.inputs import lineage_inputs, load_lineage
    from toolkit.errors import InputError
    from toolkit.io import folder_out, staged, write_text
    from toolkit.phylogenesis.compare import compare

    folder_out(args.out)
    data, meshes = load_lineage(args.lineage)
    categories = data.get("categories") or {}
    if not categories or sum(len(v) for v in categories.values()) < 2:
        raise InputError(f"{args.lineage}: the lineage has fewer than two category members; "
                         "expected categories to compare")
    records = data["specimens"]
    with staged(args.out, inputs=lineage_inputs(args.lineage, data)) as stage:
        report = compare([r["id"] for r in records], meshes,
                         {r["id"]: r["parent"] for r in records}, categories,
                         method=args.method, linkage_method=args.linkage,
                         dendrogram=stage / "dendrogram.png",
                         title=f"{args.lineage}: {args.linkage} linkage")
        write_text(stage / "similarity.json",
                   json.dumps(report, indent=2, sort_keys=True) + "\n")
    pairs = "; ".join(f"{k}: merge at {v['merge_height']:.3f}" for k, v in report["pairs"].items())
    say(f"{args.out}/similarity.json: {pairs}; genealogy correlation "
        f"{report['genealogy_correlation']:.3f}")
    return 0
