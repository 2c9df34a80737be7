"""``embryo check``: is each mesh a closed, manifold, genus-0 solid without crossings?"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check", help="check meshes: closed, manifold, winding, genus, slivers, crossings",
        description="Check each mesh. Exit status 0 when all are sound, 1 when any has a "
                    "problem, 2 when a file cannot be read.")
    p.epilog = examples(
        "embryo check e.obj batch/*.obj",
        "embryo check --json e.obj")
    p.add_argument("meshes", nargs="+", type=Path, metavar="MESH")
    p.add_argument("--json", action="store_true", help="print the full reports as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.io import read_mesh
    from toolkit.meshcheck import check

    reports = {str(path): check(read_mesh(path)) for path in args.meshes}
    if args.json:
        print(json.dumps({k: r.to_dict() for k, r in reports.items()}, indent=2))
    else:
        for path, report in reports.items():
            verdict = "ok" if report.ok else "; ".join(report.problems())
            line = (f"{path}: {report.faces} faces, genus {report.genus}, min angle "
                    f"{report.min_angle:.1f} deg: {verdict}")
            if report.ok:
                say(line)  # -q: only the meshes with problems
            else:
                print(line)
    return 0 if all(r.ok for r in reports.values()) else 1
