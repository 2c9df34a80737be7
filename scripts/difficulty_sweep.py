"""The difficulty dial: how far apart the founders grow sets how learnable the categories are.

Usage: ``.venv/bin/python scripts/difficulty_sweep.py [--dial founders|descendants]
[--levels ...] [--apart 0.6] [--seeds 1,2,3] [--azimuth 0,90] [--out DIR] [--replot CSV]``

Issue 15 asks for one recipe setting that acts as a difficulty dial. Two are measured here,
each on a Figure-3 lineage recipe whose later generations grow as ``stimuli/recipes/
figure3.toml``'s do (10 cycles each): ``--dial founders`` turns the founders' mutation (the
``mutation`` factor of generation G1: how much the genotypes of the K and L founders differ
before each grows on alone), the descendants mutating at figure3.toml's 0.3;
``--dial descendants`` turns the descendants' mutation strength (the recipe's
``[mutation] strength``, source directions turning 1.5 radians per unit as there), G1's
factor holding the founders ``--apart`` (0.6, figure3.toml's) at every level.

For each level and seed the script evolves the lineage, builds a two-category stimulus set
from it (24 exemplars per category: 16 for training, 8 novel ones for test, 256-pixel images,
the views' azimuths drawn from ``--azimuth``), selects the 8 most informative fragments from
the training images and measures the fragment ideal observer on the test images
(:func:`toolkit.inference.study.expected_accuracy`): p(F|C) counted over every training image
with one pseudo-count (add-one smoothing, so that a fragment never seen in a category does not
rule it out; the seed's exact fractions are reported beside), flat priors, the maximum a
posteriori category (ties split evenly). Each level's accuracy is pooled over the seeds'
lineages: a single pair of founders is one draw of how far apart a mutation strength takes
them. It also reports each category's mean nearest-sibling Procrustes distance (the
within-category variation at that level). It writes ``sweep.csv`` and ``difficulty.png``
(accuracy, and nearest sibling, against the level) into ``--out`` (default
``difficulty-sweep/``) and prints one line per level and seed, then one per level;
``--replot`` draws the figure again from a ``sweep.csv``.

A sweep takes one to two minutes per level and seed on two cores; it is a script, not a test.
Measured on 2026-12-20 (96 novel test images per level):

- founders 0, 0.5, 1, 2, 4, 6: accuracy 0.615, 0.875, 0.833, 0.906, 0.917, 0.844; nearest
  sibling 0.053, 0.057, 0.057, 0.083, 0.117, 0.154. From near chance to 0.9, not monotone:
  mutating the founders further also puts their genotypes where the descendants' mutations
  change more (faster growth), so the categories widen as they part.
- descendants 0.05, 0.1, 0.2, 0.3, 0.6, 1.2: accuracy 1.000, 0.979, 0.948, 0.906, 0.750,
  0.781; nearest sibling 0.026, 0.044, 0.068, 0.083, 0.129, 0.195. Monotone from 1.0 down to
  0.75 over the first five levels; the founders' own difference keeps it there however much
  the descendants vary.

Neither reaches both of the issue's ends (0.95 and 0.65) on its own.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

LINEAGE = """\
seed = {seed}
division_until = 1
[ancestor]
kind = "icosahedron"
[[generations]]
children = 2
cycles = 40
differentiate = 10
mutation = {founders}
[[generations]]
children = 6
cycles = 10
[[generations]]
children = 5
cycles = 10
[mutation]
strength = {strength}
turn = {turn}
"""

STRENGTH, FOUNDERS = 0.3, 2.0
"""figure3.toml's mutation strength and its founders' factor: founders 0.6 apart."""

DIALS = {"founders": ("0,0.5,1,2,4,6", "founder mutation (G1 mutation, times 0.3)"),
         "descendants": ("1.2,0.6,0.3,0.2,0.1,0.05", "descendants' mutation strength")}
"""Each dial's default levels and what its levels are."""


def lineage_recipe(dial: str, level: float, seed: int, apart: float = STRENGTH * FOUNDERS
                   ) -> str:
    """The lineage of one level: ``founders`` sets G1's mutation factor; ``descendants`` sets
    the recipe's mutation strength, with G1's factor holding the founders' at ``apart``
    (figure3.toml's 0.6 by default). Source directions turn 1.5 radians per unit of
    strength, as there."""
    if dial == "founders":
        founders, strength = level, STRENGTH
    else:
        founders, strength = round(apart / level, 4), level
    return LINEAGE.format(seed=seed, founders=founders, strength=strength,
                          turn=round(1.5 * strength, 4))

SET = """\
name = "difficulty"
seed = {seed}
lineage = "lineage.toml"
[[categories]]
name = "K"
exemplars = 24
train = 16
[[categories]]
name = "L"
exemplars = 24
train = 16
[rendering]
views_train = 3
views_test = 2
[rendering.scene]
width = 256
height = 256
[rendering.vary]
azimuth = [{azimuth}]
elevation = [-15.0, 30.0]
fill = [0.6, 0.75]
texture_seed = false
"""


def level_result(level: float, seed: int, folder: Path, workers: int, azimuth: str = "0.0, 360.0",
                 dial: str = "founders", apart: float = STRENGTH * FOUNDERS
                 ) -> dict[str, float]:
    """Build the set of one level and measure its fragment ideal observer."""
    from toolkit.inference.study import FragmentSettings, expected_accuracy
    from toolkit.io import read_mesh
    from toolkit.phylogenesis.similarity import distance_matrix
    from toolkit.stimset.build import build
    from toolkit.stimset.executors import Local
    from toolkit.stimset.recipe import read_recipe

    (folder / "lineage.toml").write_text(lineage_recipe(dial, level, seed, apart))
    (folder / "set.toml").write_text(SET.format(seed=seed, azimuth=azimuth))
    with Local(workers) as executor:
        stimset = build(read_recipe(folder / "set.toml"), folder / "set", executor)
    observer = expected_accuracy(stimset, FragmentSettings(
        k=8, sizes=(24, 32, 48), candidates=400, controls=False, seed=seed))
    nearest = {}
    for category in stimset.categories:
        members = [e for e in stimset.exemplars if e.category == category]
        d = distance_matrix([read_mesh(stimset.path(e.mesh)) for e in members])
        np.fill_diagonal(d, np.inf)
        nearest[category] = float(d.min(axis=1).mean())
    return {"level": level, "seed": seed, "accuracy": observer["accuracy"],
            "accuracy_exact": observer["accuracy_exact"],
            "test_images": observer["test_images"], "mi_bits": observer["mi_bits"],
            "nearest_sibling_K": nearest["K"], "nearest_sibling_L": nearest["L"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dial", choices=tuple(DIALS), default="founders",
                        help="what the levels set: the founders' mutation (G1's factor) or "
                             "the descendants' mutation strength (default: founders)")
    parser.add_argument("--levels",
                        help="the dial's levels, comma-separated (founders: "
                             f"{DIALS['founders'][0]}; descendants: {DIALS['descendants'][0]})")
    parser.add_argument("--apart", type=float, default=STRENGTH * FOUNDERS,
                        help="descendants dial: the founders' own mutation strength, held at "
                             "every level (default 0.6, figure3.toml's)")
    parser.add_argument("--seeds", default="1,2,3",
                        help="lineage and set seeds, comma-separated: each level is measured "
                             "on a lineage of each, and the accuracies pooled")
    parser.add_argument("--azimuth", default="0,90",
                        help="the range the views' azimuths are drawn from, degrees (0,90)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("difficulty-sweep"))
    parser.add_argument("--replot", type=Path, metavar="CSV",
                        help="draw the figure and summary from an earlier run's sweep.csv "
                             "instead of sweeping")
    args = parser.parse_args(argv)
    import pandas as pd

    from toolkit.io import write_text

    if args.replot:
        table = pd.read_csv(args.replot)
        dial = str(table["dial"].iloc[0]) if "dial" in table else "founders"
    else:
        dial = args.dial
        levels = [float(v) for v in (args.levels or DIALS[dial][0]).split(",")]
        if dial == "descendants" and min(levels) <= 0:
            parser.error("--levels: the descendants' mutation strengths must be above 0")
        seeds = [int(v) for v in args.seeds.split(",")]
        azimuth = ", ".join(f"{float(v):.1f}" for v in args.azimuth.split(","))
        rows = []
        with tempfile.TemporaryDirectory() as scratch:
            for level in levels:
                for seed in seeds:
                    folder = Path(scratch) / f"level-{level:g}-seed-{seed}"
                    folder.mkdir()
                    row = {"dial": dial, **level_result(level, seed, folder, args.workers,
                                                        azimuth, dial, args.apart)}
                    rows.append(row)
                    print(f"{dial} {level:g}, seed {seed}: ideal-observer accuracy on novel "
                          f"exemplars {row['accuracy']:.3f} (exact fractions: "
                          f"{row['accuracy_exact']:.3f}), fragments' MI {row['mi_bits']:.2f} "
                          f"bits, nearest sibling (Procrustes) K "
                          f"{row['nearest_sibling_K']:.4f}, L {row['nearest_sibling_L']:.4f}",
                          flush=True)
        table = pd.DataFrame(rows)
        args.out.mkdir(parents=True, exist_ok=True)
        write_text(args.out / "sweep.csv", table.to_csv(index=False, lineterminator="\n"))
    args.out.mkdir(parents=True, exist_ok=True)
    summary = summarise(table)
    lineages = table["seed"].nunique()
    for level, row in summary.iterrows():
        print(f"{dial} {level:g}: accuracy {row['accuracy']:.3f} over "
              f"{int(row['test_images'])} novel test images ({lineages} lineages); nearest "
              f"sibling {row['nearest']:.3f}")
    figure(summary, DIALS[dial][1], args.out / "difficulty.png")
    print(f"{args.out / 'sweep.csv'}, {args.out / 'difficulty.png'}")
    return 0


def summarise(table: Any) -> Any:
    """Per level: the accuracy pooled over the seeds' test images (each seed's set has as
    many), their number, and the mean nearest-sibling distance of the two categories."""
    table = table.assign(nearest=(table["nearest_sibling_K"] + table["nearest_sibling_L"]) / 2)
    return table.groupby("level", sort=True).agg(accuracy=("accuracy", "mean"),
                                                 test_images=("test_images", "sum"),
                                                 nearest=("nearest", "mean"))


def figure(summary: Any, label: str, path: Path) -> None:
    """Accuracy against the dial (one binomial standard error over the pooled test
    images), and beside it how far each exemplar's nearest sibling is at that level."""
    from toolkit.inference.report import new_figure, save_figure

    fig = new_figure((8.4, 3.4))
    ax, near = fig.subplots(1, 2)
    se = np.sqrt(summary["accuracy"] * (1 - summary["accuracy"]) / summary["test_images"])
    ax.errorbar(summary.index, summary["accuracy"], yerr=se, fmt="o-", color="tab:blue",
                capsize=3)
    ax.axhline(0.5, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel(label)
    ax.set_ylabel("ideal observer, novel exemplars")
    ax.set_ylim(0.4, 1.02)
    near.plot(summary.index, summary["nearest"], "o-", color="tab:orange")
    near.axhline(0.05, color="0.6", lw=0.8, ls=":")
    near.set_xlabel(label)
    near.set_ylabel("nearest sibling, Procrustes distance")
    near.set_ylim(0.0, None)
    save_figure(fig, path)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main())
