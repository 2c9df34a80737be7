"""How varied are random embryos? Shape measures over many random genotypes, against targets.

Grows ``--count`` random genotypes (member ``i`` of ``--seed``, exactly as ``embryo grow
--count`` does, at ``--cycles``) in worker processes, measures each with
:func:`toolkit.phylogenesis.features.measure` and prints the 10th, 50th and 90th percentiles
of sphericity, convexity, oriented-bounding-box elongation and prominent lobes next to the
targets of issue 14 (the variety of body plans of the paper's Figure 1), each met or not met.
``--sheet PATH`` also writes a contact sheet of the first 16 embryos.

    .venv/bin/python scripts/shape_variety.py                      # 200 genotypes
    .venv/bin/python scripts/shape_variety.py --count 20 --sheet variety.png

Every embryo is measured, sound or not; the unsound ones (see :func:`toolkit.meshcheck.check`)
are counted and named, since ``embryo grow`` would refuse to write them.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolkit.mesh import Mesh
from toolkit.morphogenesis import DEFAULT_CYCLES

SHEET_MEMBERS = 16
"""Embryos on the contact sheet (the first ones)."""

MEASURES = (("sphericity", "compactness"), ("convexity", "convexity"),
            ("obb elongation", "obb_elongation"), ("lobes", "lobes"))
"""(printed name, feature name) of each measure reported."""


@dataclass(frozen=True)
class Target:
    """A goal on the percentiles of one measure."""

    text: str
    percentile: int
    at_most: float | None = None
    at_least: float | None = None
    span_at_least: float | None = None   # 90th minus 10th percentile

    def met(self, p: dict[int, float]) -> bool:
        ok = True
        if self.at_most is not None:
            ok &= p[self.percentile] <= self.at_most
        if self.at_least is not None:
            ok &= p[self.percentile] >= self.at_least
        if self.span_at_least is not None:
            ok &= p[90] - p[10] >= self.span_at_least
        return bool(ok)


TARGETS = {
    "compactness": Target("10th <= 0.65, 90th - 10th >= 0.25", 10, at_most=0.65,
                          span_at_least=0.25),
    "convexity": Target("10th <= 0.70", 10, at_most=0.70),
    "obb_elongation": Target("90th >= 2.5", 90, at_least=2.5),
    "lobes": Target("90th >= 5", 90, at_least=5.0),
}
"""Issue 14's targets over 200 random genotypes at the default cycles."""


@dataclass(frozen=True)
class Task:
    seed: int
    member: int
    cycles: int
    keep_mesh: bool


@dataclass(frozen=True)
class Result:
    member: int
    cells: int
    shape: dict[str, float] | None     # None when the mesh cannot be measured
    problems: tuple[str, ...]
    mesh: Mesh | None                  # kept for the contact sheet only


def grow_and_measure(task: Task) -> Result:
    """Grow member ``task.member`` of ``task.seed``, check and measure it (in a worker)."""
    from toolkit.errors import InputError
    from toolkit.meshcheck import check
    from toolkit.morphogenesis import seeded
    from toolkit.phylogenesis.features import measure

    embryo = seeded(task.seed, member=task.member, cycles=task.cycles)
    problems = tuple(check(embryo.mesh).problems())
    try:
        shape: dict[str, float] | None = measure(embryo.mesh)
    except InputError as exc:
        shape, problems = None, (*problems, f"not measurable: {exc}")
    return Result(task.member, embryo.cells, shape, problems,
                  embryo.mesh if task.keep_mesh else None)


def percentiles(results: list[Result]) -> dict[str, dict[int, float]]:
    """10th, 50th and 90th percentile of each reported measure over the measured results."""
    measured = [r.shape for r in results if r.shape is not None]
    out = {}
    for _, key in MEASURES:
        values = np.array([shape[key] for shape in measured])
        p = np.percentile(values, [10, 50, 90]) if len(values) else np.full(3, np.nan)
        out[key] = dict(zip((10, 50, 90), (float(x) for x in p), strict=True))
    return out


def report(results: list[Result], seed: int, cycles: int) -> str:
    """The printed report: the percentiles of each measure beside its target."""
    p = percentiles(results)
    unsound = [r for r in results if r.problems]
    cells = np.array([r.cells for r in results])
    lines = [f"shape variety: {len(results)} random genotypes (seed {seed}, {cycles} cycles), "
             f"cells {int(cells.min())}..{int(cells.max())} (median {np.median(cells):.0f})",
             f"{'measure':<15}{'10th':>7}{'50th':>7}{'90th':>7}   {'target':<36}result"]
    met = 0
    for name, key in MEASURES:
        target = TARGETS[key]
        ok = target.met(p[key])
        met += ok
        values = "".join(f"{p[key][q]:>7.2f}" for q in (10, 50, 90))
        lines.append(f"{name:<15}{values}   {target.text:<36}{'met' if ok else 'not met'}")
    lines.append(f"targets met: {met} of {len(TARGETS)}")
    if unsound:
        first = ", ".join(f"member {r.member} ({r.problems[0]})" for r in unsound[:3])
        more = f", and {len(unsound) - 3} more" if len(unsound) > 3 else ""
        lines.append(f"unsound meshes (embryo grow would refuse them): {len(unsound)} of "
                     f"{len(results)}: {first}{more}")
    else:
        lines.append("unsound meshes: none")
    return "\n".join(lines)


def write_sheet(results: list[Result], path: Path, seed: int, cycles: int) -> None:
    """A contact sheet of the first :data:`SHEET_MEMBERS` embryos, labelled with measures."""
    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import atomic_path
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Background, Scene

    thumbnail = Scene(width=256, height=256, background=Background(color=(255, 255, 255)))
    shown = [r for r in results if r.mesh is not None]
    images, labels = [], []
    for r in shown:
        assert r.mesh is not None
        images.append(Image.fromarray(render(r.mesh, thumbnail).image[..., :3]))
        s = r.shape
        labels.append(f"{r.member}: sph {s['compactness']:.2f} cvx {s['convexity']:.2f} "
                      f"obb {s['obb_elongation']:.1f} lobes {s['lobes']:.0f}"
                      if s is not None else f"{r.member}: not measurable")
    sheet = contact_sheet(images, labels, title=f"shape variety: seed {seed}, {cycles} "
                                                f"cycles, members 0-{len(shown) - 1}")
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Shape measures over random genotypes, against issue 14's targets.")
    parser.add_argument("--count", type=int, default=200, help="genotypes (default 200)")
    parser.add_argument("--cycles", type=int, default=DEFAULT_CYCLES,
                        help=f"growth cycles (default {DEFAULT_CYCLES})")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="worker processes (default: one per CPU)")
    parser.add_argument("--sheet", type=Path, default=None,
                        help=f"also write a contact sheet of the first {SHEET_MEMBERS}")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error(f"--count {args.count}; expected a positive number")
    if not 0 <= args.cycles <= 400:
        parser.error(f"--cycles {args.cycles}; expected 0..400")
    if not 0 <= args.seed < 2**32:
        parser.error(f"--seed {args.seed}; expected 0..{2**32 - 1}")
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs {args.jobs}; expected a positive number")
    if args.sheet is not None and (args.sheet.suffix.lower() != ".png"
                                   or not args.sheet.parent.is_dir()):
        parser.error(f"--sheet {args.sheet}: expected a .png file in an existing folder")

    from toolkit.parallel import map_processes

    tasks = [Task(args.seed, i, args.cycles, args.sheet is not None and i < SHEET_MEMBERS)
             for i in range(args.count)]
    results = map_processes(grow_and_measure, tasks, args.jobs, label="growing")
    print(report(results, args.seed, args.cycles))
    if args.sheet is not None:
        write_sheet(results, args.sheet, args.seed, args.cycles)
        print(f"contact sheet: {args.sheet}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
