"""``embryo print``: scale (and optionally smooth) meshes for a 3-D printer, as binary STL.

Hauffen et al. (2012), Protocol 5: "'Print-out' 3-D objects using a 3-D prototyper. If
necessary, adjust the object's size and smooth the object's surface prior to printing."
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.errors import InputError
from toolkit.progress import say

MAX_SIZE_MM = 1e6
"""The largest size accepted, mm: a kilometre (beyond any printer, well within STL's 32-bit
floats)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "print", help="prepare meshes for 3-D printing: smooth, scale to mm, binary STL",
        description="For each mesh: optionally Taubin-smooth it (keeping its volume), scale "
                    "its largest extent to --size-mm, and write OUT/<name>.stl (binary), "
                    "OUT/<name>.obj and OUT/<name>.json (printability report and settings). "
                    "Exit status 0 when all are printable; 1 when any is not (a mesh that is "
                    "not a sound solid, open or crossing itself, is refused and nothing is "
                    "written); 2 on bad input.")
    p.epilog = examples(
        "embryo print lineage/meshes/G3-0.obj lineage/meshes/G3-59.obj --size-mm 60 --out print/",
        "embryo print e.obj --smooth 10 --size-mm 40 --min-wall-mm 1.5 --out print-e/")
    p.add_argument("meshes", nargs="+", type=Path, metavar="MESH")
    p.add_argument("--size-mm", type=float, default=60.0,
                   help="largest extent in millimetres (default 60, as in the paper)")
    p.add_argument("--smooth", type=int, default=0, metavar="N",
                   help="Taubin smoothing iterations before scaling (default 0: none)")
    p.add_argument("--min-wall-mm", type=float, default=1.0,
                   help="thinnest wall the printer makes (default 1.0 mm)")
    p.add_argument("--out", type=Path, required=True, help="output folder (created if needed)")
    p.set_defaults(run=run)


def _validate(args: argparse.Namespace) -> None:
    if not (math.isfinite(args.size_mm) and 0 < args.size_mm <= MAX_SIZE_MM):
        raise InputError(f"--size-mm {args.size_mm}; expected a positive number of mm, at "
                         f"most {MAX_SIZE_MM:g} (STL stores 32-bit floats)")
    if args.smooth < 0:
        raise InputError(f"--smooth {args.smooth}; expected an iteration count >= 0")
    if not (math.isfinite(args.min_wall_mm) and args.min_wall_mm >= 0):
        raise InputError(f"--min-wall-mm {args.min_wall_mm}; expected a number >= 0")
    stems: dict[str, Path] = {}
    for path in args.meshes:
        if path.stem in stems:
            raise InputError(f"{path} and {stems[path.stem]} would both be written as "
                             f"{path.stem}.stl; expected distinct file names")
        stems[path.stem] = path


def run(args: argparse.Namespace) -> int:
    from toolkit.fabrication.printability import report
    from toolkit.fabrication.size import scale_to
    from toolkit.fabrication.smoothing import smooth
    from toolkit.io import read_mesh, sha256_of, staged, write_mesh, write_sidecar
    from toolkit.io.stl import write_stl
    from toolkit.meshcheck import require_sound

    _validate(args)
    # Read and prepare everything first, so that a bad file or an unsound result stops the
    # run before anything is written.
    prepared = []
    for path in args.meshes:
        mesh = read_mesh(path)
        if args.smooth:
            mesh = smooth(mesh, args.smooth, preserve_volume=True)
        mesh = scale_to(mesh, args.size_mm)
        require_sound(mesh, path.name)
        prepared.append((path, mesh))
    printable, lines = True, list[tuple[bool, str]]()
    with staged(args.out, inputs=args.meshes) as stage:
        for path, mesh in prepared:
            stl = write_stl(mesh, stage / f"{path.stem}.stl",
                            name=f"embryo-toolkit {path.stem}")
            obj = write_mesh(mesh, stage / f"{path.stem}.obj", refuse_unsound=False)  # checked
            result = report(mesh, min_wall_mm=args.min_wall_mm)
            write_sidecar(stl, {
                "source": str(path), "obj": obj.name, "obj_sha256": sha256_of(obj),
                "settings": {"size_mm": args.size_mm, "smooth_iterations": args.smooth,
                             "preserve_volume": True, "min_wall_mm": args.min_wall_mm},
                "faces": len(mesh.faces), "report": result.to_dict(),
            })
            ext = " x ".join(f"{x:.1f}" for x in result.extent_mm)
            verdict = "printable" if result.printable else "NOT printable: " + "; ".join(
                result.problems())
            lines.append((result.printable, f"{args.out / stl.name}: {ext} mm, thinnest wall "
                                            f"{result.thinnest_mm:.2f} mm: {verdict}"))
            printable &= result.printable
    for ok, line in lines:
        if ok:
            say(line)  # -q: only the meshes that are not printable
        else:
            print(line)
    return 0 if printable else 1
