"""``embryo morph``: a series of morphs between two corresponding meshes (Figure 5)."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say

MAX_STEPS = 100_000
"""The most morphs one command writes."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "morph", help="morph between two corresponding meshes",
        description="Write OUT/morph-NNN.obj (vertices and normals interpolated) with a "
                    "provenance sidecar each, and OUT/strip.png (as in Figure 5).")
    p.epilog = examples(
        "embryo morph lineage/meshes/G3-0.obj lineage/meshes/G3-59.obj --steps 9 --out morphs/",
        "embryo morph lineage/meshes/G3-0.obj lineage/meshes/G3-1.obj --schedule ease-in-out "
        "--region 0.5 0 0 0.6 --out m/")
    p.add_argument("a", type=Path, metavar="A")
    p.add_argument("b", type=Path, metavar="B")
    p.add_argument("--steps", type=int, default=9, help="morphs, both ends included")
    p.add_argument("--schedule", default="linear",
                   choices=("linear", "ease-in", "ease-out", "ease-in-out"),
                   help="spacing of the interpolation points")
    p.add_argument("--distribution", choices=("uniform", "normal", "bimodal"),
                   help="instead of a schedule: points that follow this distribution over "
                        "[0, 1] (Protocol 3.2)")
    p.add_argument("--region", type=float, nargs=4, metavar=("X", "Y", "Z", "RADIUS"),
                   help="morph only within RADIUS of the point X Y Z of A")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--no-strip", action="store_true", help="skip strip.png")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.errors import InputError
    from toolkit.io import folder_out, read_mesh, sha256_of, staged, write_mesh
    from toolkit.shapespace import morph

    if not 2 <= args.steps <= MAX_STEPS:
        raise InputError(f"--steps {args.steps}; expected 2 to {MAX_STEPS} morphs")
    a, b = read_mesh(args.a), read_mesh(args.b)
    try:
        morph.require_correspondence(a, b)
    except InputError as exc:
        raise InputError(f"{args.a} and {args.b}: {exc}") from None
    if args.distribution:
        from toolkit.phylogenesis.selection import Target

        t = morph.points(args.steps, Target(kind=args.distribution))
        how = f"{args.distribution} distribution"
    else:
        t = morph.schedule(args.steps, args.schedule)
        how = f"{args.schedule} schedule"
    weights = None
    if args.region is not None:
        *centre, radius = args.region
        weights = morph.region(a, centre, radius)
    folder_out(args.out)
    meshes = []
    sources = {"a": str(args.a), "a_sha256": sha256_of(args.a), "b": str(args.b),
               "b_sha256": sha256_of(args.b), "spacing": how,
               "region": list(args.region) if args.region else None}
    with staged(args.out, inputs=[args.a, args.b]) as stage:
        for i, value in enumerate(t):
            mesh, normals = morph.interpolate(a, b,
                                              value if weights is None else value * weights)
            write_mesh(mesh, stage / f"morph-{i:03d}.obj", {**sources, "t": float(value)},
                       vertex_normals=normals)
            meshes.append(mesh)
        if not args.no_strip:
            from toolkit.shapespace.figures import strip

            strip(meshes, [f"t = {v:.2f}" for v in t], stage / "strip.png",
                  title=f"morph {args.a.name} -> {args.b.name} ({how})")
    say(f"{args.out}: {len(meshes)} morphs ({how})")
    return 0
