"""``embryo grow``: grow one embryo, or a batch in parallel with a contact sheet."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from toolkit.errors import InputError
from toolkit.morphogenesis import DEFAULT_CYCLES, Embryo, Genotype, seeded

MAX_CYCLES = 400


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "grow", help="grow digital embryos by virtual morphogenesis",
        description="Grow a digital embryo from an icosahedron (or --start MESH). Writes "
                    "X.obj and its provenance X.json; with --count, a folder of embryos and a "
                    "contact sheet.")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--member", type=int, default=None,
                   help="grow only member I of the batch that --seed names")
    p.add_argument("--genotype", type=Path, help="genotype JSON (default: drawn from the seed)")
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


def grow_job(job: Job) -> Embryo:
    """Grow one embryo (module level, so worker processes can run it)."""
    start = None
    if job.start is not None:
        from toolkit.io import read_mesh

        start = read_mesh(job.start)
    try:
        return seeded(job.seed, job.member, job.genotype, job.cycles, start)
    except InputError as exc:
        where = f"{job.start}: " if job.start is not None else ""
        raise InputError(f"{where}{exc}") from None


def provenance(job: Job, embryo: Embryo) -> dict:
    return {"seed": job.seed, "member": job.member,
            "start": str(job.start) if job.start else "icosahedron", **embryo.summary()}


def run(args: argparse.Namespace) -> int:
    from toolkit.io import write_mesh

    if not 0 <= args.cycles <= MAX_CYCLES:
        raise InputError(f"--cycles {args.cycles} is out of range; expected 0..{MAX_CYCLES}")
    genotype = None
    if args.genotype is not None:
        if not args.genotype.is_file():
            raise InputError(f"genotype file not found: {args.genotype}")
        genotype = Genotype.from_json(args.genotype.read_text(encoding="utf-8"),
                                      str(args.genotype))
    if args.start is not None and not args.start.is_file():
        raise InputError(f"mesh file not found: {args.start}")
    if args.count is None:
        if args.out.suffix.lower() != ".obj":
            raise InputError(f"--out {args.out}: expected a file name ending in .obj "
                             "(or use --count N with a folder)")
        job = Job(args.seed, args.member, genotype, args.cycles, args.start)
        embryo = grow_job(job)
        write_mesh(embryo.mesh, args.out, provenance(job, embryo))
        print(f"{args.out}: {embryo.cells} cells")
        return 0
    if args.count < 1:
        raise InputError(f"--count {args.count}; expected a positive number of embryos")
    if args.member is not None:
        raise InputError("--member names one embryo; it cannot be combined with --count")
    if args.out.suffix:
        raise InputError(f"--out {args.out}: with --count, expected a folder name")
    return grow_batch(args.out, args.count, args.seed, genotype, args.cycles, args.start,
                      args.jobs)


def grow_batch(out: Path, count: int, seed: int, genotype: Genotype | None, cycles: int,
               start: Path | None, jobs: int | None) -> int:
    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import atomic_path, write_mesh
    from toolkit.parallel import map_processes
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Background, Scene

    thumbnail = Scene(width=256, height=256, background=Background(color=(255, 255, 255)))

    jobs_list = [Job(seed, i, genotype, cycles, start) for i in range(count)]
    out.mkdir(parents=True, exist_ok=True)
    embryos = map_processes(grow_job, jobs_list, jobs, label="growing")
    images, labels = [], []
    for job, embryo in zip(jobs_list, embryos, strict=True):
        name = f"embryo-{job.member:03d}"
        write_mesh(embryo.mesh, out / f"{name}.obj", provenance(job, embryo))
        images.append(Image.fromarray(render(embryo.mesh, thumbnail).image[..., :3]))
        labels.append(f"{name}: {embryo.cells} cells")
    sheet = contact_sheet(images, labels, title=f"embryo grow --seed {seed} --count {count}")
    with atomic_path(out / "contact-sheet.png") as tmp:
        sheet.save(tmp, format="PNG")
    print(f"{out}: {count} embryos and contact-sheet.png")
    return 0
