"""The difficulty dial: how far apart the founders grow sets how learnable the categories are.

Usage: ``.venv/bin/python scripts/difficulty_sweep.py [--levels 0,0.5,1,2,4,6] [--seeds 1,2,3]
[--azimuth 0,90] [--out DIR] [--replot sweep.csv]``

Issue 15 asks for one recipe setting that acts as a difficulty dial. Here it is the founders'
mutation strength (the ``mutation`` of generation G1 in a Figure-3 lineage recipe: how much the
genotypes of the K and L founders differ before each grows on alone); the later generations
mutate and grow as ``stimuli/recipes/figure3.toml``'s do (strength 0.3, 10 cycles). For each
level and seed the script evolves the lineage, builds a two-category stimulus set from it (24
exemplars per category: 16 for training, 8 novel ones for test, 256-pixel images, the views'
azimuths drawn from ``--azimuth``), selects the 8 most informative fragments from the training
images and measures the fragment ideal observer on the test images
(:func:`toolkit.inference.study.expected_accuracy`): p(F|C) counted over every training image
with one pseudo-count (add-one smoothing, so that a fragment never seen in a category does not
rule it out; the seed's exact fractions are reported beside), flat priors, the maximum a
posteriori category (ties split evenly). Each level's accuracy is pooled over the seeds'
lineages: a single pair of founders is one draw of how far apart a mutation strength takes
them. It also reports each category's mean nearest-sibling Procrustes distance (the
within-category variation at that level). It writes ``sweep.csv`` and ``difficulty.png``
(accuracy, and nearest sibling, against the level) into ``--out`` (default
``difficulty-sweep/``) and prints one line per level and seed, then one per level; ``--replot``
draws the figure again from a ``sweep.csv``.

A sweep takes one to two minutes per level and seed on two cores; it is a script, not a test.
Measured on 2026-12-20 with the defaults (96 novel test images per level): accuracy 0.615,
0.875, 0.833, 0.906, 0.917, 0.844 at founder mutation 0, 0.5, 1, 2, 4, 6, the nearest sibling
0.053, 0.057, 0.057, 0.083, 0.117, 0.154. From chance to 0.9, but not monotone and short of the
0.95 the issue asks for: the founders' mutation also moves their genotypes to where the later
generations' mutations change more (faster growth), so within-category variation grows with
the dial and the accuracy levels off, then falls.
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
mutation = {level}
[[generations]]
children = 6
cycles = 10
[[generations]]
children = 5
cycles = 10
[mutation]
strength = 0.3
turn = 0.45
"""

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


def level_result(level: float, seed: int, folder: Path, workers: int, azimuth: str = "0.0, 360.0"
                 ) -> dict[str, float]:
    """Build the set of one level and measure its fragment ideal observer."""
    from toolkit.inference.study import FragmentSettings, expected_accuracy
    from toolkit.io import read_mesh
    from toolkit.phylogenesis.similarity import distance_matrix
    from toolkit.stimset.build import build
    from toolkit.stimset.executors import Local
    from toolkit.stimset.recipe import read_recipe

    (folder / "lineage.toml").write_text(LINEAGE.format(seed=seed, level=level))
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
    parser.add_argument("--levels", default="0,0.5,1,2,4,6",
                        help="founder mutation strengths, comma-separated")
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
    else:
        levels = [float(v) for v in args.levels.split(",")]
        seeds = [int(v) for v in args.seeds.split(",")]
        azimuth = ", ".join(f"{float(v):.1f}" for v in args.azimuth.split(","))
        rows = []
        with tempfile.TemporaryDirectory() as scratch:
            for level in levels:
                for seed in seeds:
                    folder = Path(scratch) / f"level-{level:g}-seed-{seed}"
                    folder.mkdir()
                    row = level_result(level, seed, folder, args.workers, azimuth)
                    rows.append(row)
                    print(f"founder mutation {level:g}, seed {seed}: ideal-observer accuracy "
                          f"on novel exemplars {row['accuracy']:.3f} (exact fractions: "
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
        print(f"founder mutation {level:g}: accuracy {row['accuracy']:.3f} over "
              f"{int(row['test_images'])} novel test images ({lineages} lineages); nearest "
              f"sibling {row['nearest']:.3f}")
    figure(summary, args.out / "difficulty.png")
    print(f"{args.out / 'sweep.csv'}, {args.out / 'difficulty.png'}")
    return 0


def summarise(table: Any) -> Any:
    """Per level: the accuracy pooled over the seeds' test images (each seed's set has as
    many), their number, and the mean nearest-sibling distance of the two categories."""
    table = table.assign(nearest=(table["nearest_sibling_K"] + table["nearest_sibling_L"]) / 2)
    return table.groupby("level", sort=True).agg(accuracy=("accuracy", "mean"),
                                                 test_images=("test_images", "sum"),
                                                 nearest=("nearest", "mean"))


def figure(summary: Any, path: Path) -> None:
    """Accuracy against the dial (one binomial standard error over the pooled test
    images), and beside it how far each exemplar's nearest sibling is at that level."""
    from toolkit.inference.report import new_figure, save_figure

    fig = new_figure((8.4, 3.4))
    ax, near = fig.subplots(1, 2)
    se = np.sqrt(summary["accuracy"] * (1 - summary["accuracy"]) / summary["test_images"])
    ax.errorbar(summary.index, summary["accuracy"], yerr=se, fmt="o-", color="tab:blue",
                capsize=3)
    ax.axhline(0.5, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("founder mutation strength (G1 mutation)")
    ax.set_ylabel("ideal observer, novel exemplars")
    ax.set_ylim(0.4, 1.02)
    near.plot(summary.index, summary["nearest"], "o-", color="tab:orange")
    near.axhline(0.05, color="0.6", lw=0.8, ls=":")
    near.set_xlabel("founder mutation strength (G1 mutation)")
    near.set_ylabel("nearest sibling, Procrustes distance")
    near.set_ylim(0.0, None)
    save_figure(fig, path)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main())
