"""The README's pictures, from a script anyone can rerun.

Usage: ``.venv/bin/python scripts/readme_figures.py [--out docs/images] [--jobs N]
[--only NAME] [--demo out/demo] [--morph out/morph]``

Writes (each a contact sheet of renders, labelled with the shape measures):

- ``embryos.png``: a Figure-1 gallery, 16 random genotypes (``embryo grow --count 16``'s
  seed 1), 40 cycles;
- ``cycles.png``: one genotype grown for 10 to 120 cycles;
- ``processes.png``: each process on its own on a small body (limb, forked limb, two forked
  limbs, plate, pocket, plant mode, programmed cell death, weathering of the rock ancestor);
- ``complexity.png``: the complexity dial, growth cycles, over five levels, and on stdout the
  mean convex deficiency (1 - convexity) and lobes of 20 genotypes at each level.

- ``figure4.png``: the Figure-4 lineage, ``embryo evolve stimuli/recipes/figure4.toml``'s
  family tree: the six ancestors as G1, the rock's children (G2) and grandchildren (G3).
- ``figure4-children.png``: one default generation (two children, ten cycles) from each of the
  six ancestors: the ancestors in the top row, each one's children below it, labelled with
  how far the child's furthest vertex moved (share of the parent's extent);
- ``weathered-rock.png``: the mineral lineage of ``stimuli/recipes/weathered-rock.toml``.

``--only NAME`` draws one of them (``embryos``, ``cycles``, ``processes``, ``complexity``,
``figure4``, ``figure4-children``, ``weathered``).

The pictures of the pipeline come from the outputs of ``embryo demo`` (the same seed gives the
same files), shrunk to the README's widths (Lanczos), when their folders are given:

- ``--demo out/demo`` (``make run``'s): ``family-tree.png``, ``sheet-K.png``,
  ``sheet-L.png``, ``morph.png``, ``pca.png``, ``fragments.png``,
  ``model-vs-behaviour.png`` (:data:`FROM_DEMO`), and ``render.png``: the set's first K
  exemplar in marble on a noise backdrop and camouflaged in leaves among four distractors
  (:data:`RENDER`);
- ``--morph out/morph`` (``embryo demo --recipe stimuli/recipes/morph.toml --out
  out/morph --participants 8``'s): ``morph-continuum.png``.

With either, only those are drawn (unless ``--only`` names another too).
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np

from toolkit.mesh import Mesh
from toolkit.morphogenesis import (
    Death,
    Division,
    Elongation,
    Genotype,
    Plant,
    Source,
    Weathering,
    grow,
    seeded,
)
from toolkit.parallel import map_processes
from toolkit.phylogenesis.features import measure

CYCLES = (10, 20, 40, 60, 80, 120)
DIAL = (10, 20, 40, 60, 80)
SIDE = (1.0, 0.0, 0.0)


def _body(*sources: Source, **genes: object) -> Genotype:
    base = Genotype(sources=(Source(0, (0.0, 0.0, 1.0), 0.8), Source(1, (0.0, 0.9, 0.44), 1.0),
                             *sources))
    return base.with_(**genes)


def _process_bodies() -> list[tuple[str, Genotype, Mesh | None]]:
    from toolkit.io import read_mesh

    rock = read_mesh(Path(__file__).resolve().parent.parent / "stimuli/ancestors/rock.obj")
    still = Genotype(sources=(), division=Division(enabled=False))
    still = replace(still, growth=replace(still.growth, enabled=False),
                    movement=replace(still.movement, enabled=False))
    return [
        ("body only", _body(), None),
        ("limb (elongation), fork 0", _body(Source(2, SIDE, 2.0, 0.3),
                                            elongation=Elongation(fork=0.0)), None),
        ("forked limb (defaults)", _body(Source(2, SIDE, 2.0, 0.3)), None),
        ("two forked limbs", _body(Source(2, SIDE, 2.0, 0.3),
                                   Source(2, (-0.5, 0.3, -0.8), 1.8, 0.3)), None),
        ("plate (flattening)", _body(Source(3, SIDE, 2.0, 0.3)), None),
        ("pocket (invagination)", _body(Source(4, SIDE, 1.6, 0.2)), None),
        ("plant mode, limb", _body(Source(2, SIDE, 2.0, 0.3), plant=Plant(enabled=True)), None),
        ("cell death (defaults)", _body(Source(1, SIDE, 1.5), death=Death(enabled=True)), None),
        ("rock", still, rock),
        ("rock weathered", still.with_(weathering=Weathering(enabled=True, erosion=0.01,
                                                             durability=1.0)), rock),
    ]


def _grow_process(item: tuple[str, Genotype, Mesh | None]) -> Mesh:
    _, genotype, start = item
    return grow(genotype, cycles=40 if start is None else 30, rng=1, start=start).mesh


def _grow_cycles(cycles: int) -> Mesh:
    return seeded(1, member=4, cycles=cycles).mesh


def _grow_dial(job: tuple[int, int]) -> dict[str, float]:
    member, cycles = job
    return measure(seeded(2, member=member, cycles=cycles).mesh)


def _label(name: str, mesh: Mesh) -> str:
    f = measure(mesh)
    return (f"{name}: sph {f['compactness']:.2f}, conv {f['convexity']:.2f}, "
            f"elong {f['obb_elongation']:.1f}, lobes {int(f['lobes'])}")


def _sheet(meshes: list[Mesh], labels: list[str], title: str, path: Path,
           columns: int = 4, size: int = 256) -> None:
    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import atomic_path
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Background, Scene

    scene = Scene(width=size, height=size, background=Background(color=(255, 255, 255)))
    images = [Image.fromarray(render(m, scene).image[..., :3]) for m in meshes]
    sheet = contact_sheet(images, labels, columns=columns, title=title)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    parser.add_argument("--jobs", type=int, default=None)
    parser.add_argument("--only", choices=list(FIGURES), help="draw only this figure")
    parser.add_argument("--demo", type=Path, metavar="DIR",
                        help="redraw the pictures taken from embryo demo's output in DIR")
    parser.add_argument("--morph", type=Path, metavar="DIR",
                        help="redraw the morph-continuum figure from the morph study's demo "
                             "output in DIR")
    args = parser.parse_args()
    sources = _demo_sources(args.demo, args.morph)
    missing = [str(p) for p in sources.values() if not p.is_file()]
    if missing:
        parser.error(f"{missing[0]}: no such file; expected the output of embryo demo "
                     f"({len(missing)} of {len(sources)} pictures missing)")
    args.out.mkdir(parents=True, exist_ok=True)
    for name, source in sources.items():
        _shrunk(source, args.out / name, FROM_DEMO[name][1])
    if args.demo is not None:
        _render(args.demo, args.out / "render.png")
    drawn = [args.only] if args.only else [] if sources else list(FIGURES)
    for name in drawn:
        FIGURES[name](args)


FROM_DEMO = {"family-tree.png": ("stimuli/lineage/family-tree.png", 1800),
             "sheet-K.png": ("stimuli/sheets/K.png", 640),
             "sheet-L.png": ("stimuli/sheets/L.png", 640),
             "morph.png": ("figures/morph.png", 800),
             "pca.png": ("figures/pca.png", 800),
             "fragments.png": ("report/informative-fragments.png", 640),
             "model-vs-behaviour.png": ("report/model-against-behaviour.png", 420),
             "morph-continuum.png": ("report/morph-continuum.png", 990)}
"""Each README picture taken from a demo's output: its file there, and its width here."""

RENDER = 288
"""Side of each of the two renders in ``render.png``, pixels."""


def _demo_sources(demo: Path | None, morph: Path | None) -> dict[str, Path]:
    """The README pictures to take from the demos given, and the file each comes from."""
    sources = {}
    for name, (source, _) in FROM_DEMO.items():
        folder = morph if name == "morph-continuum.png" else demo
        if folder is not None:
            sources[name] = folder / source
    return sources


def _shrunk(source: Path, out: Path, width: int) -> None:
    """``source`` at ``width`` pixels (height in proportion), as RGB, into ``out``; as it is
    if it is that wide already."""
    from PIL import Image

    from toolkit.io import atomic_path, write_bytes

    with Image.open(source) as image:
        if image.width == width:
            write_bytes(out, source.read_bytes())
            print(f"wrote {out} (a copy of {source})")
            return
        height = round(image.height * width / image.width)
        small = image.convert("RGB").resize((width, height), Image.Resampling.LANCZOS)
    with atomic_path(out) as tmp:
        small.save(tmp, format="PNG")
    print(f"wrote {out} (from {source})")


def _render(demo: Path, out: Path) -> None:
    """The demo set's first K exemplar, in marble on noise and camouflaged, side by side."""
    from PIL import Image

    from toolkit.io import atomic_path, read_mesh
    from toolkit.rendering.renderer import render
    from toolkit.rendering.scene import Background, Material, Scene, Size, camouflage
    from toolkit.stimset.manifest import load_set

    stimset = load_set(demo / "stimuli")
    exemplar = next(e for e in stimset.exemplars if e.category == "K")
    mesh = read_mesh(stimset.path(exemplar.mesh))
    plain = Scene(width=RENDER, height=RENDER, size=Size(fill=0.75),
                  material=Material(kind="marble", tile=120.0),
                  background=Background(kind="noise", tile=120.0))
    hidden = camouflage(plain.with_(size=Size(fill=0.45), position=(0.2, -0.15)),
                        texture="leafy", seed=2, tile=120.0, distractors=4)
    sheet = Image.new("RGB", (2 * RENDER + 6, RENDER), (255, 255, 255))
    for k, scene in enumerate((plain, hidden)):
        image = render(mesh, scene).image[..., :3]
        sheet.paste(Image.fromarray(image), (k * (RENDER + 6), 0))
    with atomic_path(out) as tmp:
        sheet.save(tmp, format="PNG")
    print(f"wrote {out} ({exemplar.id}, from {stimset.path(exemplar.mesh)})")


def _family(recipe_name: str, out: Path, title: str, jobs: int | None) -> None:
    """Evolve a committed recipe and draw its family tree into ``out``."""
    from toolkit.phylogenesis.familytree import family_tree
    from toolkit.phylogenesis.lineage import Recipe, evolve

    recipe = Path(__file__).resolve().parent.parent / "stimuli" / "recipes" / recipe_name
    lineage = evolve(Recipe.from_toml(recipe), jobs=jobs)
    print(f"wrote {family_tree(lineage, out, thumbnail=150, title=title)}")


def _figure4(args: argparse.Namespace) -> None:
    _family("figure4.toml", args.out / "figure4.png",
            "Figure 4: six ancestors (G1); the rock's children (G2) and grandchildren (G3), "
            "no cell division", args.jobs)


def _figure4_children(args: argparse.Namespace) -> None:
    from toolkit.phylogenesis.lineage import Generation, Recipe, evolve

    recipe = Recipe.from_toml(Path(__file__).resolve().parent.parent / "stimuli" / "recipes"
                              / "figure4.toml")
    lineage = evolve(replace(recipe, generations=(Generation(),)), jobs=args.jobs)
    parents = lineage.generation(1)
    names = [f.name for f in recipe.founders]
    rows: list[list[tuple[Mesh, str]]] = [[(p.mesh, n) for p, n in zip(parents, names,
                                                                        strict=True)]]
    for k in range(Generation().children):
        row = []
        for parent in parents:
            child = lineage.children(parent.id)[k]
            moved = np.linalg.norm(child.mesh.vertices - parent.mesh.vertices, axis=1).max()
            share = moved / measure(parent.mesh)["extent"]
            row.append((child.mesh, f"{child.id}: moved {100 * share:.1f} %"))
        rows.append(row)
    cells = [cell for row in rows for cell in row]
    _sheet([m for m, _ in cells], [label for _, label in cells],
           "One default generation from each Figure-4 ancestor: siblings swell in different "
           "places", args.out / "figure4-children.png", columns=len(parents))


def _embryos(args: argparse.Namespace) -> None:
    gallery = map_processes(seeded_member, list(range(16)), args.jobs, label="gallery")
    _sheet(gallery, [_label(f"embryo-{i:03d}", m) for i, m in enumerate(gallery)],
           "16 random genotypes, 40 cycles (embryo grow --count 16 --seed 1)",
           args.out / "embryos.png")


def _cycles(args: argparse.Namespace) -> None:
    strip = map_processes(_grow_cycles, list(CYCLES), args.jobs, label="cycles")
    _sheet(strip, [_label(f"{c} cycles", m) for c, m in zip(CYCLES, strip, strict=True)],
           "one genotype (seed 1, member 4) grown for 10 to 120 cycles", args.out / "cycles.png",
           columns=6)


def _processes(args: argparse.Namespace) -> None:
    items = _process_bodies()
    panel = map_processes(_grow_process, items, args.jobs, label="processes")
    _sheet(panel, [_label(name, m) for (name, _, _), m in zip(items, panel, strict=True)],
           "each process on its own", args.out / "processes.png", columns=5, size=384)


def _complexity(args: argparse.Namespace) -> None:
    jobs = [(member, cycles) for cycles in DIAL for member in range(20)]
    measures = map_processes(_grow_dial, jobs, args.jobs, label="complexity dial")
    print("cycles  1 - convexity  lobes  (mean of 20 genotypes, seed 2)")
    means = []
    for level, cycles in enumerate(DIAL):
        rows = measures[level * 20:(level + 1) * 20]
        deficiency = float(np.mean([1.0 - r["convexity"] for r in rows]))
        lobes = float(np.mean([r["lobes"] for r in rows]))
        means.append(deficiency)
        print(f"{cycles:6d}  {deficiency:13.3f}  {lobes:5.2f}")
    print("monotonic:", all(b > a for a, b in itertools.pairwise(means)))
    dial = map_processes(_grow_dial_mesh, list(DIAL), args.jobs, label="dial strip")
    _sheet(dial, [_label(f"{c} cycles", m) for c, m in zip(DIAL, dial, strict=True)],
           "the complexity dial: growth cycles (seed 2, member 0)", args.out / "complexity.png",
           columns=5)


def seeded_member(member: int) -> Mesh:
    return seeded(1, member=member).mesh


def _grow_dial_mesh(cycles: int) -> Mesh:
    return seeded(2, member=0, cycles=cycles).mesh


def _weathered(args: argparse.Namespace) -> None:
    _family("weathered-rock.toml", args.out / "weathered-rock.png",
            "A mineral lineage: the rock weathers (erosion and sedimentation, its own hard "
            "and soft patches in each stone)", args.jobs)


FIGURES = {"embryos": _embryos, "cycles": _cycles, "processes": _processes,
           "complexity": _complexity, "figure4": _figure4, "figure4-children": _figure4_children,
           "weathered": _weathered}
"""Each figure's name and the function that draws it."""


if __name__ == "__main__":
    main()
