"""``embryo pca``: principal-component shape spaces (the paper's Protocol 4, Figure 6)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from toolkit.cli.usage import examples
from toolkit.progress import say

MAX_COUNT = 100_000
"""The most objects one ``pca sample`` writes."""

FEWEST_OBJECTS = 30
"""Below this many objects ``pca fit`` warns (the paper's Protocol 4 asks for 30 or more)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("pca", help="principal-component shape spaces: fit, then sample",
                       description="Fit a shape space to corresponding meshes, then make "
                                   "new objects from it.")
    p.epilog = examples(
        "embryo pca fit --lineage lineage/ --category K --scale sd --out space.npz",
        "embryo pca sample space.npz --strip 1 --out pc1/")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    fit = verbs.add_parser("fit", help="fit a shape space to corresponding meshes",
                           description="Fit a shape space and write SPACE (.npz) with a "
                                       "summary SPACE.json and the average object.")
    fit.epilog = examples(
        "embryo pca fit --lineage lineage/ --category K --scale sd --out space.npz",
        "embryo pca fit lineage/meshes/G3-0.obj lineage/meshes/G3-1.obj lineage/meshes/G3-2.obj "
        "--out three.npz")
    fit.add_argument("meshes", nargs="*", type=Path, metavar="MESH")
    fit.add_argument("--lineage", type=Path, help="take the meshes from this lineage")
    fit.add_argument("--category", action="append",
                     help="with --lineage: only these categories (repeatable; default all)")
    fit.add_argument("--scale", choices=("eigenvalue", "sd"), default="eigenvalue",
                     help="new objects are mean + w * lambda * P (eigenvalue, as the paper "
                          "writes) or mean + w * sqrt(lambda) * P (sd: weights in standard "
                          "deviations)")
    fit.add_argument("--align", action="store_true",
                     help="Procrustes-align and size-normalise the meshes first (generalised "
                          "Procrustes analysis), so the components are shape, not size or "
                          "pose")
    fit.add_argument("--out", type=Path, required=True, help="SPACE.npz to write")
    fit.set_defaults(run=run_fit)
    sample = verbs.add_parser("sample", help="new objects from a shape space",
                              description="Write new objects from SPACE into OUT: a strip "
                                          "along one component (Figure 6), a grid over two, "
                                          "or a random sample.")
    sample.epilog = examples(
        "embryo pca sample space.npz --strip 1 --out pc1/",
        "embryo pca sample space.npz --grid 1 2 --weights 2 0 -2 --out grid/",
        "embryo pca sample space.npz --count 50 --distribution normal --seed 3 --out sample/")
    sample.add_argument("space", type=Path, metavar="SPACE")
    how = sample.add_mutually_exclusive_group(required=True)
    how.add_argument("--strip", type=int, metavar="C", help="component (1 = first)")
    how.add_argument("--grid", type=int, nargs=2, metavar=("C1", "C2"))
    how.add_argument("--count", type=int, help="draw this many objects at random")
    sample.add_argument("--weights", type=float, nargs="+",
                        help="weights for --strip/--grid (default +2 to -2 in steps of -0.2)")
    sample.add_argument("--distribution", choices=("normal", "uniform"), default="normal")
    sample.add_argument("--spread", type=float, default=1.0,
                        help="spread of random weights, in standard deviations")
    sample.add_argument("--clamp", action="store_true",
                        help="bring each object whose shape would cross itself toward the "
                             "mean, to the furthest sound one on the way (a strip's weight "
                             "shortened, a grid point's or a sample's weights scaled down "
                             "together; with a warning), instead of refusing to write")
    sample.add_argument("--seed", type=int, default=0)
    sample.add_argument("--out", type=Path, required=True, help="output folder")
    sample.set_defaults(run=run_sample)


def _meshes(args: argparse.Namespace) -> tuple[list[str], list[Any], list[Path]]:
    """The objects' names, their meshes, and the files they were read from."""
    from toolkit.errors import InputError
    from toolkit.io import read_mesh

    if args.lineage is not None:
        from toolkit.cli.inputs import lineage_inputs, load_lineage

        data, meshes = load_lineage(args.lineage)
        categories = data.get("categories") or {}
        names = args.category or list(categories)
        unknown = [n for n in names if n not in categories]
        if unknown:
            raise InputError(f"category '{unknown[0]}' is not in {args.lineage}; expected one "
                             f"of {', '.join(categories)}")
        ids = list(dict.fromkeys(m for n in names for m in categories[n]))
        return ids, [meshes[i] for i in ids], lineage_inputs(args.lineage, data)
    if len(args.meshes) < 2:
        raise InputError("a shape space needs at least 2 corresponding meshes (give MESH "
                         "files or --lineage)")
    return ([str(p) for p in args.meshes], [read_mesh(p) for p in args.meshes],
            list(args.meshes))


def run_fit(args: argparse.Namespace) -> int:
    from toolkit.errors import InputError
    from toolkit.io import staged, write_mesh, write_text
    from toolkit.shapespace.pca import fit

    if args.out.suffix != ".npz":
        raise InputError(f"--out {args.out}; expected a file name ending in .npz")
    if args.out.is_dir():
        raise InputError(f"--out {args.out} is a folder; expected a .npz file to write")
    ids, meshes, inputs = _meshes(args)
    space = fit(meshes, scale=args.scale, align=args.align)
    if len(meshes) < FEWEST_OBJECTS:
        say(f"warning: a shape space of {len(meshes)} objects; the paper fits at least "
            f"{FEWEST_OBJECTS}, and fewer give noisy components", sys.stderr)
    ratio = space.explained_variance_ratio
    summary = {"space": args.out.name, "objects": ids, "scale": space.scale,
               "aligned": args.align,
               "components": len(space.eigenvalues),
               "eigenvalues": [float(x) for x in space.eigenvalues],
               "explained_variance_ratio": [round(float(x), 9) for x in ratio]}
    with staged(args.out.parent, inputs=inputs) as stage:
        path = space.save(stage / args.out.name)
        write_text(path.with_suffix(".json"), json.dumps(summary, indent=2) + "\n")
        write_mesh(space.mean_mesh(), path.with_name(path.stem + "-mean.obj"),
                   {"space": path.name, "what": "average object"},
                   vertex_normals=space.mean_normals)
    top = ", ".join(f"PC{i + 1} {100 * r:.0f}%" for i, r in enumerate(ratio[:3]))
    say(f"{args.out}: {len(meshes)} objects, {len(ratio)} components ({top})")
    return 0


def _samples(args: argparse.Namespace, space: Any, weights: Any
             ) -> tuple[list[tuple[str, Any, dict[str, Any]]], tuple[str, dict[str, Any]] | None]:
    """The objects to write (file name, mesh, sidecar record) and the figure (name, settings),
    all made before anything is written."""
    import numpy as np

    from toolkit.errors import InputError

    k = len(space.eigenvalues)
    chosen = [args.strip] if args.strip is not None else list(args.grid or [])
    for c in chosen:
        if not 1 <= c <= k:
            raise InputError(f"component {c}; this space has components 1..{k}")
    source = {"space": str(args.space), "scale": space.scale}
    if args.strip is not None:
        asked = weights
        if args.clamp:
            weights = np.array([space.soundest(args.strip - 1, float(w)) for w in asked])
            clamped = [(a, w) for a, w in zip(asked, weights, strict=True) if w != a]
            if clamped:
                say(f"warning: {len(clamped)} weights clamped where PC{args.strip}'s shapes "
                    f"would cross themselves ({clamped[0][0]:+g} -> {clamped[0][1]:+.3g}, "
                    f"{clamped[-1][0]:+g} -> {clamped[-1][1]:+.3g})", sys.stderr)
        meshes = space.strip(args.strip - 1, weights)
        out = [(f"pc{args.strip}-{i:02d}.obj", m,
                {**source, "component": args.strip, "weight": float(w),
                 **({"asked": float(a)} if w != a else {})})
               for i, (a, w, m) in enumerate(zip(asked, weights, meshes, strict=True))]
        return out, ("strip.png", {
            "labels": [f"{w:+.1f}" for w in weights], "size": 96,
            "title": f"PC{args.strip}, weights {weights[0]:+.1f} to {weights[-1]:+.1f} "
                     f"({space.scale} scale)"})
    if args.grid:
        c1, c2 = args.grid
        rows = []
        for a in weights:  # rows along the first component, as ShapeSpace.grid has them
            for b in weights:
                row = np.zeros(max(c1, c2))
                row[c1 - 1], row[c2 - 1] = a, b
                rows.append(row)
        factors = _clamped(space, rows, "grid points") if args.clamp else [1.0] * len(rows)
        labels = [f"{a:+.1f},{b:+.1f}" for a in weights for b in weights]
        out = [(f"grid-{i:03d}.obj", space.shape(f * row),
                {**source, "components": [c1, c2], "weights": label,
                 **({"scaled": f} if f != 1.0 else {})})
               for i, (row, f, label) in enumerate(zip(rows, factors, labels, strict=True))]
        return out, ("grid.png", {"labels": labels, "size": 72, "columns": len(weights),
                                  "title": f"PC{c1} x PC{c2}"})
    if not 1 <= args.count <= MAX_COUNT:
        raise InputError(f"--count {args.count}; expected 1 to {MAX_COUNT} objects")
    drawn = space.sample_weights(args.count, args.seed, distribution=args.distribution,
                                 spread=args.spread)
    factors = _clamped(space, list(drawn), "samples") if args.clamp else [1.0] * len(drawn)
    return [(f"sample-{i:03d}.obj", space.shape(f * row),
             {**source, "seed": args.seed, "index": i, "distribution": args.distribution,
              "spread": args.spread, **({"scaled": f} if f != 1.0 else {})})
            for i, (row, f) in enumerate(zip(drawn, factors, strict=True))], None


def _clamped(space: Any, rows: list[Any], what: str) -> list[float]:
    """For each weight vector, the factor that brings its shape to the furthest sound one
    toward the mean (1 where it is sound); a warning line when any is below 1."""
    factors = [space.sound_factor(row) for row in rows]
    scaled = [f for f in factors if f != 1.0]
    if scaled:
        say(f"warning: {len(scaled)} of {len(rows)} {what} brought toward the mean where "
            f"their shapes would cross themselves (weights scaled by {min(scaled):.3g} to "
            f"{max(scaled):.3g})", sys.stderr)
    return factors


def run_sample(args: argparse.Namespace) -> int:
    import numpy as np

    from toolkit.errors import InputError
    from toolkit.io import folder_out, staged, write_mesh
    from toolkit.shapespace.figures import strip
    from toolkit.shapespace.pca import ShapeSpace

    folder_out(args.out)
    space = ShapeSpace.load(args.space)
    weights = np.asarray(args.weights if args.weights else np.round(
        np.arange(2.0, -2.0 - 1e-9, -0.2), 10))
    with np.errstate(over="ignore", invalid="ignore"):
        objects, figure = _samples(args, space, weights)
        # Beyond a million times the average object's size no geometry (normals, pictures)
        # is computed reliably, and no weight meant as a shape gets there.
        limit = 1e6 * max(float(np.ptp(space.mean_mesh().vertices, axis=0).max()), 1e-300)
        sizes = [float(np.ptp(m.vertices, axis=0).max()) for _, m, _ in objects]
    for (name, _, _), size in zip(objects, sizes, strict=True):
        if not size <= limit:
            raise InputError(f"{name}: the weights (up to {np.max(np.abs(weights)):g}) make an "
                             f"object {size:.3g} across, over a million times the average "
                             "object; expected weights of a few units")
    with staged(args.out, inputs=[args.space]) as stage:
        for name, mesh, record in objects:
            write_mesh(mesh, stage / name, record)
        if figure is not None:
            name, settings = figure
            strip([m for _, m, _ in objects], settings.pop("labels"), stage / name,
                  **settings)
    say(f"{args.out}: {len(objects)} objects")
    return 0
