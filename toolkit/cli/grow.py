"""``embryo grow``: grow one embryo, or a batch in parallel with a contact sheet.

Everything is checked before anything is written: the settings, the genotype file and the
start mesh (finite, no zero-area faces, one closed, consistently and outwardly wound, genus-0
2-manifold) are refused with one line and exit status 2. Each grown mesh is then checked
(:func:`toolkit.meshcheck.check`); if one is unsound, nothing is written and the command
exits 1 naming the problem. A batch is grown, checked and drawn whole before its folder is
made. Each sidecar records the embryo's shape measures under ``"shape"``
(:func:`toolkit.phylogenesis.features.measure`), and a batch prints them as a table.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.cli.usage import examples
from toolkit.errors import InputError, UnsoundOutputError
from toolkit.mesh import Mesh
from toolkit.morphogenesis import DEFAULT_CYCLES, Embryo, Genotype, seeded
from toolkit.progress import say

MAX_CYCLES = 400
MAX_SEED = 2**32 - 1

SHAPE_COLUMNS = (("sphericity", "compactness"), ("convexity", "convexity"),
                 ("obb elongation", "obb_elongation"), ("lobes", "lobes"))
"""The measures a batch prints: (column heading, name in
:data:`toolkit.phylogenesis.features.FEATURES`)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "grow", help="grow digital embryos by virtual morphogenesis",
        description="Grow a digital embryo from an icosahedron (or --start MESH). Writes "
                    "X.obj and its provenance X.json (with the shape measures under "
                    "\"shape\"); with --count, a folder of embryos and a contact sheet, and "
                    "prints each embryo's sphericity, convexity, oriented-box elongation and "
                    "lobes. An embryo whose mesh is unsound is not written (exit status 1).")
    p.epilog = examples(
        "embryo grow --seed 7 --out e.obj",
        "embryo grow --count 4 --seed 1 --out batch/",
        "embryo grow --genotype e.json --seed 1 --cycles 60 --out e1.obj")
    p.add_argument("--seed", type=int, default=0, help=f"root seed, 0..{MAX_SEED} (default 0)")
    p.add_argument("--member", type=int, default=None,
                   help="grow only member I (>= 0) of the batch that --seed names")
    p.add_argument("--genotype", type=Path,
                   help="genotype JSON, or a grown embryo's sidecar X.json (its \"genotype\" "
                        "is used; --seed and --cycles still come from here); default: drawn "
                        "from the seed")
    p.add_argument("--cycles", type=int, default=DEFAULT_CYCLES,
                   help=f"growth cycles (default {DEFAULT_CYCLES})")
    p.add_argument("--start", type=Path, help="closed triangle mesh to grow from")
    p.add_argument("--count", type=int, help="grow a batch of this many embryos into --out")
    p.add_argument("--jobs", type=int, default=None, help="worker processes for a batch")
    p.add_argument("--out", type=Path, required=True,
                   help="X.obj for one embryo; a folder with --count")
    p.set_defaults(run=run)


@dataclass(frozen=True)
class Job:
    """One embryo to grow: everything a worker process needs."""

    seed: int
    member: int | None
    genotype: Genotype | None
    cycles: int
    start: Path | None
    start_mesh: Mesh | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Grown:
    """A grown embryo with its sidecar record and what is wrong with its mesh, if anything."""

    embryo: Embryo
    record: dict[str, Any]
    problems: tuple[str, ...]

    @property
    def shape(self) -> dict[str, float]:
        return dict(self.record.get("shape") or {})


def grow_job(job: Job) -> Grown:
    """Grow, check and measure one embryo (module level, so worker processes can run it)."""
    from toolkit.meshcheck import MeshReport
    from toolkit.phylogenesis.features import measure

    start = job.start_mesh
    if start is None and job.start is not None:
        start = read_start(job.start)
    try:
        embryo = seeded(job.seed, job.member, job.genotype, job.cycles, start)
    except InputError as exc:
        where = f"{job.start}: " if job.start is not None else ""
        raise InputError(f"{where}{exc}") from None
    record: dict[str, Any] = {"seed": job.seed, "member": job.member,
                              "start": str(job.start) if job.start else "icosahedron",
                              **embryo.summary()}
    checks = {k: v for k, v in record["checks"].items() if k != "ok"}
    problems = tuple(MeshReport(**checks).problems())
    if not problems:
        record["shape"] = {name: (int(value) if name == "lobes" else round(value, 6))
                           for name, value in measure(embryo.mesh).items()}
    return Grown(embryo, record, problems)


def read_start(path: Path) -> Mesh:
    """Read a start mesh and refuse one that growth cannot turn into a sound embryo.

    Raises
    ------
    InputError
        Unreadable, not finite, with zero-area faces, or not one closed, consistently and
        outwardly wound, genus-0 2-manifold (the message names the file and the first fault).
    """
    from toolkit.io import read_mesh
    from toolkit.meshcheck import check

    try:
        mesh = read_mesh(path)
    except InputError as exc:
        if str(path) in str(exc):
            raise
        raise InputError(f"{path}: {exc}") from None
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError(f"{path}: vertex coordinates include NaN or infinity; expected "
                         "finite numbers")
    report = check(mesh, self_intersection=False)
    expected = "expected one closed, consistently wound, sphere-like triangle mesh"
    if report.degenerate_faces:
        raise InputError(f"{path}: {report.degenerate_faces} of {report.faces} faces have zero "
                         f"area (coincident or collinear corners); {expected}")
    problems = [p for p in report.problems() if "sliver" not in p]
    if problems:
        raise InputError(f"{path}: {problems[0]}; {expected}")
    return mesh


def read_genotype(path: Path) -> Genotype:
    """The genotype in the JSON file ``path``: a genotype, or a grown embryo's sidecar.

    A sidecar (``X.json`` beside ``X.obj``, written by ``embryo grow``) holds its embryo's
    genotype under ``"genotype"`` (no gene group has that name), and that is what is used;
    its other fields (seed, cycles, shape) are not.

    Parameters
    ----------
    path : pathlib.Path
        The JSON file.

    Returns
    -------
    Genotype
        The genotype, validated.

    Raises
    ------
    InputError
        Missing, not UTF-8, not JSON, an unknown gene or a value out of range (one line,
        naming the file).
    """
    from toolkit.morphogenesis.genotype import GenotypeError

    if not path.is_file():
        raise InputError(f"genotype file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file; expected a genotype in "
                         "JSON") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        data = None  # from_json names the fault
    if isinstance(data, dict) and isinstance(data.get("genotype"), dict):
        try:
            return Genotype.from_dict(data["genotype"])
        except GenotypeError as exc:
            raise GenotypeError(f"{path}: \"genotype\": {exc}") from None
    return Genotype.from_json(text, str(path))


def run(args: argparse.Namespace) -> int:
    from toolkit.io import write_mesh

    if not 0 <= args.cycles <= MAX_CYCLES:
        raise InputError(f"--cycles {args.cycles} is out of range; expected 0..{MAX_CYCLES}")
    if not 0 <= args.seed <= MAX_SEED:
        raise InputError(f"--seed {args.seed} is out of range; expected 0..{MAX_SEED}")
    if args.member is not None and not 0 <= args.member <= MAX_SEED:
        raise InputError(f"--member {args.member} is out of range; expected 0..{MAX_SEED}")
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}; expected a positive number of processes")
    if args.count is not None:
        if args.count < 1:
            raise InputError(f"--count {args.count}; expected a positive number of embryos")
        if args.member is not None:
            raise InputError("--member names one embryo; it cannot be combined with --count")
        if args.out.suffix:
            raise InputError(f"--out {args.out}: with --count, expected a folder name")
        if args.out.exists() and not args.out.is_dir():
            raise InputError(f"--out {args.out} is a file; expected a folder")
    else:
        if args.out.suffix.lower() != ".obj":
            raise InputError(f"--out {args.out}: expected a file name ending in .obj "
                             "(or use --count N with a folder)")
        if args.out.is_dir():
            raise InputError(f"--out {args.out} is a folder; expected a file name ending "
                             "in .obj")
        if not args.out.parent.is_dir():
            raise InputError(f"--out {args.out}: folder {args.out.parent} not found")
    genotype = read_genotype(args.genotype) if args.genotype is not None else None
    start = None
    if args.start is not None:
        if not args.start.is_file():
            raise InputError(f"mesh file not found: {args.start}")
        start = read_start(args.start)
    if args.count is not None:
        return grow_batch(args.out, args.count, args.seed, genotype, args.cycles, args.start,
                          args.jobs, start, inputs=(args.start, args.genotype))
    outputs = [args.out, args.out.with_suffix(".json")]
    _refuse_overwriting(outputs, (args.start, args.genotype))
    job = Job(args.seed, args.member, genotype, args.cycles, args.start, start)
    grown = grow_job(job)
    if grown.problems:
        raise UnsoundOutputError(f"{args.out.stem}: {', '.join(grown.problems)} after "
                                 f"{_cycles(args.cycles)}; nothing written")
    write_mesh(grown.embryo.mesh, args.out, grown.record)
    shape = grown.shape
    say(f"{args.out}: {grown.embryo.cells} cells; "
        + ", ".join(f"{heading} {_value(name, shape[name])}"
                    for heading, name in SHAPE_COLUMNS))
    return 0


def _refuse_overwriting(outputs: list[Path], inputs: tuple[Path | None, ...]) -> None:
    """Refuse (InputError) when an output would replace an input or the input's sidecar."""
    guard: dict[Path, Path] = {}
    for given in inputs:
        if given is not None:
            for path in (given, given.with_suffix(".json")):
                if path.exists():
                    guard.setdefault(path.resolve(), path)
    for out in outputs:
        clash = guard.get(out.resolve())
        if clash is not None:
            raise InputError(f"output {out} would overwrite the input {clash}; expected an "
                             "output apart from the inputs")


def grow_batch(out: Path, count: int, seed: int, genotype: Genotype | None, cycles: int,
               start: Path | None, jobs: int | None, start_mesh: Mesh | None = None,
               inputs: tuple[Path | None, ...] = ()) -> int:
    """Grow ``count`` embryos into the folder ``out``, with a contact sheet and a table.

    All members are grown, checked and drawn before the folder is made: an unsound member
    raises :class:`UnsoundOutputError` (naming it) and nothing is written.
    """
    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import atomic_path, write_mesh
    from toolkit.parallel import map_processes
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Background, Scene

    thumbnail = Scene(width=256, height=256, background=Background(color=(255, 255, 255)))

    names = [f"embryo-{i:03d}" for i in range(count)]
    outputs = [out / f"{n}{s}" for n in names for s in (".obj", ".json")]
    _refuse_overwriting([*outputs, out / "contact-sheet.png"], inputs)
    jobs_list = [Job(seed, i, genotype, cycles, start, start_mesh) for i in range(count)]
    grown = map_processes(grow_job, jobs_list, jobs, label="growing")
    unsound = [(name, g) for name, g in zip(names, grown, strict=True) if g.problems]
    if unsound:
        name, first = unsound[0]
        more = f" (and {len(unsound) - 1} more unsound)" if len(unsound) > 1 else ""
        raise UnsoundOutputError(f"{name}: {', '.join(first.problems)} after "
                                 f"{_cycles(cycles)}{more}; nothing written")
    images = [Image.fromarray(render(g.embryo.mesh, thumbnail).image[..., :3]) for g in grown]
    labels = [f"{name}: {g.embryo.cells} cells" for name, g in zip(names, grown, strict=True)]
    sheet = contact_sheet(images, labels, title=f"embryo grow --seed {seed} --count {count}")
    out.mkdir(parents=True, exist_ok=True)
    for name, g in zip(names, grown, strict=True):
        write_mesh(g.embryo.mesh, out / f"{name}.obj", g.record)
    with atomic_path(out / "contact-sheet.png") as tmp:
        sheet.save(tmp, format="PNG")
    say(shape_table(names, [g.embryo.cells for g in grown], [g.shape for g in grown]))
    say(f"{out}: {count} embryos and contact-sheet.png")
    return 0


def shape_table(names: list[str], cells: list[int], shapes: list[dict[str, float]]) -> str:
    """One line per embryo (name, cells, the :data:`SHAPE_COLUMNS`), then the 10th, 50th and
    90th percentiles of each measure over the batch."""
    headings = ["embryo", "cells", *(heading for heading, _ in SHAPE_COLUMNS)]
    rows = [[name, str(n), *(_value(key, shape[key]) for _, key in SHAPE_COLUMNS)]
            for name, n, shape in zip(names, cells, shapes, strict=True)]
    widths = [max(len(r[i]) for r in [headings, *rows]) for i in range(len(headings))]
    lines = ["  ".join(text.rjust(w) if i else text.ljust(w)
                       for i, (text, w) in enumerate(zip(row, widths, strict=True)))
             for row in [headings, *rows]]
    summary = []
    for heading, key in SHAPE_COLUMNS:
        p10, p50, p90 = np.percentile([shape[key] for shape in shapes], [10, 50, 90])
        summary.append(f"{heading} " + "/".join(_value(key, p) for p in (p10, p50, p90)))
    lines.append("10th/50th/90th percentiles: " + ", ".join(summary))
    return "\n".join(lines)


def _cycles(n: int) -> str:
    return f"{n} cycle" if n == 1 else f"{n} cycles"


def _value(name: str, x: float) -> str:
    """A measure as printed: a count as a count (a percentile may fall between two), the
    ratios to two decimals."""
    return f"{x:g}" if name == "lobes" else f"{x:.2f}"
