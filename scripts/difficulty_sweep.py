"""The difficulty dial: how far apart the founders grow sets how learnable the categories are.

Usage: ``.venv/bin/python scripts/difficulty_sweep.py [--dial founders|sources|descendants]
[--levels ...] [--apart 0.6] [--seeds 1,2,3] [--distinct D] [--recipe SET.toml] [--out DIR]
[--replot CSV]``

Issue 15 asks for one recipe setting that acts as a difficulty dial. The dial is G1's
``mutation`` in ``stimuli/recipes/difficulty-lineage.toml`` (the lineage of the set recipe
``stimuli/recipes/difficulty.toml``): how much the genotypes of the K and L founders differ
before each grows on alone, the descendants mutating at that recipe's 0.15. The script
measures it, and two other settings for comparison, on copies of those recipes:

- ``--dial founders`` sets G1's mutation factor (the founders are ``factor x 0.15`` apart);
- ``--dial sources`` does the same with only the founders' sources mutating (a
  :class:`~toolkit.phylogenesis.lineage.Generation`'s ``genes``), their growth genes equal;
- ``--dial descendants`` sets the descendants' mutation strength (the lineage's ``[mutation]
  strength``, source directions turning 1.5 radians per unit), G1's factor holding the
  founders ``--apart`` at every level;
- ``--descendants`` holds the descendants' strength at another value under the first two.

For each level and seed the script evolves the lineage and builds the set (24 exemplars per
category: 16 for training, 8 novel ones for test, 256-pixel images from views within a
quarter turn), selects the 8 most informative fragments from the training images and
measures the fragment ideal observer on the test images
(:func:`toolkit.inference.study.expected_accuracy`): p(F|C) counted over every training image
with one pseudo-count (add-one smoothing, so that a fragment never seen in a category does not
rule it out; the seed's exact fractions are reported beside), flat priors, the maximum a
posteriori category (ties split evenly). Each level's accuracy is pooled over the seeds'
lineages: a single pair of founders is one draw of how far apart a mutation strength takes
them. It also reports each category's mean nearest-sibling Procrustes distance (the
within-category variation at that level) and the least of any exemplar. The set recipe's
categories take ``distinct`` members (no two closer than 0.05); a lineage whose category
holds too few such members, even after growing more, is reported as falling short and left
out of its level's pool; ``--distinct 0`` takes the lineage's first members instead, as the
sweeps before ``distinct`` did. It writes ``sweep.csv`` and ``difficulty.png``
(accuracy, and nearest sibling, against the level) into ``--out`` (default
``difficulty-sweep/``) and prints one line per level and seed, then one per level;
``--replot`` draws the figure again from a ``sweep.csv`` (or several, joined).

A sweep takes about a minute and a half per level and seed on two cores; it is a script, not
a test.
Measured on 2026-12-21 (192 novel test images per level over seeds 1 to 6, 96 over 1 to 3):

- founders 0, 1, 2, 3, 4, 5 (the dial; descendants 0.15), seeds 1 to 6, ``--distinct 0``:
  0.510, 0.844, 0.922, 0.927, 0.938, 0.943 (``docs/data/difficulty-sweep.csv``); level 6,
  seeds 1 to 3: 0.917 (level 5 on those three: 0.948).
- founders 0 to 5 as the recipe is (``distinct`` 0.05), seeds 1 to 6: 0.573, 0.786, 0.859,
  0.906, 0.938, 0.938, every lineage reaching 24 distinct members per category, nearest
  sibling 0.083 to 0.107 on average, least 0.050 (``docs/data/difficulty-sweep-distinct.csv``).
- descendants 0.05, 0.1, 0.2, 0.3, 0.6, 1.2 (founders 0.6 apart, distinct 0.05), seeds 1 to 3:
  1.000, 0.958, 0.938, 0.844, 0.719, 0.688, nearest sibling 0.078 to 0.203 on average
  (``docs/data/difficulty-sweep-descendants.csv``); at 0.05 seed 3's L holds only 18
  distinct members and is left out.
- sources 0, 0.25, 0.5, 1, 2, 6 with descendants at 0.3 (distinct 0.05), seeds 1 to 3:
  0.594, 0.802, 0.677, 0.750, 0.812, 0.896, nearest sibling 0.099 to 0.137 on average
  (``docs/data/difficulty-sweep-sources.csv``). Founders whose sources alone differ still
  give categories that widen as they part (stronger sources grow more, and so vary more);
  the dial dips at 0.5, as it did on 2026-12-20 with first members (0.792, then 0.750).
- founders 0, 0.5, 1, 2, 4, 6 with descendants at 0.3 (figure3.toml's; distinct 0.05),
  seeds 1 to 3: 0.594, 0.802, 0.812, 0.844, 0.906, 0.844, nearest sibling 0.089 to 0.151
  (``docs/data/difficulty-sweep-founders-descendants-0.3.csv``); mutating the founders
  further also puts their genotypes where the descendants' mutations change more (faster
  growth), and the dial turns back at 6, as it did on 2026-12-20 (0.917, then 0.844).

Every lineage of the last two sweeps reached its distinct members.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "stimuli" / "recipes" / "difficulty.toml"

DIALS = {"founders": ("0,1,2,3,4,5", "founders' mutation (G1 mutation, times 0.15)"),
         "sources": ("0,1,2,3,4,5", "founders' source mutation (G1 mutation, times 0.15)"),
         "descendants": ("1.2,0.6,0.3,0.2,0.1,0.05", "descendants' mutation strength")}
"""Each dial's default levels and what its levels are."""

SOURCES = ("sources.strength", "sources.direction")


def lineage_recipe(base: Any, dial: str, level: float, seed: int, apart: float = 0.6,
                   descendants: float | None = None) -> Any:
    """The lineage recipe ``base`` at one level of ``dial`` and seed ``seed``."""
    first, *rest = base.generations
    mutation = base.mutation
    if descendants is not None and dial != "descendants":
        mutation = replace(mutation, strength=descendants, turn=round(1.5 * descendants, 4))
    if dial == "descendants":
        mutation = replace(mutation, strength=level, turn=round(1.5 * level, 4))
        first = replace(first, mutation=round(apart / level, 4))
    else:
        first = replace(first, mutation=level, genes=SOURCES if dial == "sources" else ())
    return replace(base, seed=seed, generations=(first, *rest), mutation=mutation)


def with_distinct(source: Any, distinct: float) -> Any:
    """The set recipe ``source`` with every category's ``distinct`` set to ``distinct``."""
    categories = tuple(replace(c, distinct=distinct) for c in source.recipe.categories)
    table = source.record["set"]
    record = {**source.record, "set": {**table, "categories": [
        {**c, "distinct": distinct} for c in table["categories"]]}}
    return replace(source, recipe=replace(source.recipe, categories=categories),
                   record=record)


def level_result(source: Any, lineage: Any, seed: int, folder: Path, workers: int
                 ) -> dict[str, float]:
    """Build the set ``source`` with lineage recipe ``lineage`` and seed ``seed`` in
    ``folder`` and measure its fragment ideal observer."""
    from toolkit.inference.study import FragmentSettings, expected_accuracy
    from toolkit.io import read_mesh
    from toolkit.params import toml_text, tomllib
    from toolkit.phylogenesis.similarity import distance_matrix
    from toolkit.stimset.build import build
    from toolkit.stimset.executors import Local
    from toolkit.stimset.recipe import RecipeFile

    text = toml_text(lineage.to_dict())
    (folder / "lineage.toml").write_text(text)
    recipe = replace(source.recipe, seed=seed, lineage=str(folder / "lineage.toml"))
    record = {**source.record, "set": {**source.record["set"], "seed": seed},
              "lineage": tomllib.loads(text)}
    with Local(workers) as executor:
        stimset = build(RecipeFile(recipe, source.base, record), folder / "set", executor)
    observer = expected_accuracy(stimset, FragmentSettings(
        k=8, sizes=(24, 32, 48), candidates=400, controls=False, seed=seed))
    nearest = {}
    for category in stimset.categories:
        members = [e for e in stimset.exemplars if e.category == category]
        d = distance_matrix([read_mesh(stimset.path(e.mesh)) for e in members])
        np.fill_diagonal(d, np.inf)
        nearest[category] = d.min(axis=1)
    return {"seed": seed, "accuracy": observer["accuracy"],
            "accuracy_exact": observer["accuracy_exact"],
            "test_images": observer["test_images"], "mi_bits": observer["mi_bits"],
            **{f"nearest_sibling_{c}": float(d.mean()) for c, d in nearest.items()},
            **{f"nearest_least_{c}": float(d.min()) for c, d in nearest.items()}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dial", choices=tuple(DIALS), default="founders",
                        help="what the levels set: the founders' mutation (G1's factor; "
                             "sources: of their sources alone) or the descendants' mutation "
                             "strength (default: founders, the recipe's dial)")
    parser.add_argument("--levels",
                        help="the dial's levels, comma-separated (founders and sources: "
                             f"{DIALS['founders'][0]}; descendants: {DIALS['descendants'][0]})")
    parser.add_argument("--apart", type=float, default=0.6,
                        help="descendants dial: the founders' own mutation strength, held at "
                             "every level (default 0.6)")
    parser.add_argument("--descendants", type=float,
                        help="founders and sources dials: the descendants' mutation strength, "
                             "held at every level (default: the lineage recipe's, 0.15)")
    parser.add_argument("--seeds", default="1,2,3",
                        help="lineage and set seeds, comma-separated: each level is measured "
                             "on a lineage of each, and the accuracies pooled")
    parser.add_argument("--recipe", type=Path, default=RECIPE,
                        help="the set recipe whose lineage the dial turns (default: "
                             "stimuli/recipes/difficulty.toml)")
    parser.add_argument("--distinct", type=float,
                        help="every category's least Procrustes distance between exemplars "
                             "(default: the set recipe's, 0.05; 0 takes the lineage's first "
                             "members, as the sweeps before it did)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("difficulty-sweep"))
    parser.add_argument("--replot", type=Path, nargs="+", metavar="CSV",
                        help="draw the figure and summary from earlier runs' sweep.csv files "
                             "(joined) instead of sweeping")
    args = parser.parse_args(argv)
    import pandas as pd

    from toolkit.errors import ShortfallError
    from toolkit.io import write_text
    from toolkit.phylogenesis.lineage import Recipe
    from toolkit.stimset.recipe import read_recipe

    if args.replot:
        table = pd.concat([pd.read_csv(p) for p in args.replot], ignore_index=True)
        dial = str(table["dial"].iloc[0])
    else:
        dial = args.dial
        levels = [float(v) for v in (args.levels or DIALS[dial][0]).split(",")]
        if dial == "descendants" and min(levels) <= 0:
            parser.error("--levels: the descendants' mutation strengths must be above 0")
        seeds = [int(v) for v in args.seeds.split(",")]
        source = read_recipe(args.recipe)
        if args.distinct is not None:
            source = with_distinct(source, args.distinct)
        base = Recipe.from_toml(source.resolve(source.recipe.lineage))
        rows = []
        with tempfile.TemporaryDirectory() as scratch:
            for level in levels:
                for seed in seeds:
                    folder = Path(scratch) / f"level-{level:g}-seed-{seed}"
                    folder.mkdir()
                    lineage = lineage_recipe(base, dial, level, seed, args.apart,
                                             args.descendants)
                    try:
                        row = {"dial": dial, "level": level,
                               **level_result(source, lineage, seed, folder, args.workers)}
                    except ShortfallError as error:
                        # One lineage whose members are too alike is a result, not a crash.
                        rows.append({"dial": dial, "level": level, "seed": seed,
                                     "shortfall": str(error)})
                        print(f"{dial} {level:g}, seed {seed}: {error}", flush=True)
                        continue
                    rows.append(row)
                    print(f"{dial} {level:g}, seed {seed}: ideal-observer accuracy on novel "
                          f"exemplars {row['accuracy']:.3f} (exact fractions: "
                          f"{row['accuracy_exact']:.3f}), fragments' MI {row['mi_bits']:.2f} "
                          f"bits, nearest sibling (Procrustes) K "
                          f"{row['nearest_sibling_K']:.4f}, L {row['nearest_sibling_L']:.4f} "
                          f"(least {row['nearest_least_K']:.4f}, {row['nearest_least_L']:.4f})",
                          flush=True)
        table = pd.DataFrame(rows)
        args.out.mkdir(parents=True, exist_ok=True)
        write_text(args.out / "sweep.csv", table.to_csv(index=False, lineterminator="\n"))
    args.out.mkdir(parents=True, exist_ok=True)
    summary = summarise(table)
    for level, row in summary.iterrows():
        short = int(row["short"])
        print(f"{dial} {level:g}: accuracy {row['accuracy']:.3f} over "
              f"{int(row['test_images'])} novel test images ({int(row['lineages'])} lineages"
              f"{f'; {short} fell short' if short else ''}); nearest "
              f"sibling {row['nearest']:.3f} (least {row['least']:.3f})")
    figure(summary, DIALS[dial][1], args.out / "difficulty.png")
    print(args.out / "difficulty.png" if args.replot else
          f"{args.out / 'sweep.csv'}, {args.out / 'difficulty.png'}")
    return 0


def summarise(table: Any) -> Any:
    """Per level: the accuracy pooled over the seeds' test images (each seed's set has as
    many), their number, the lineages pooled, the mean nearest-sibling distance of the two
    categories and the least of any exemplar; runs that fell short of the recipe's
    ``distinct`` are left out of all of these and counted apart (``short``)."""
    fell_short = table["accuracy"].isna()  # a shortfall's row holds no measures
    short = fell_short.groupby(table["level"]).sum()
    table = table[~fell_short]
    table = table.assign(nearest=(table["nearest_sibling_K"] + table["nearest_sibling_L"]) / 2)
    if "nearest_least_K" in table:  # sweeps before 'distinct' did not record it
        table = table.assign(least=np.minimum(table["nearest_least_K"],
                                              table["nearest_least_L"]))
    else:
        table = table.assign(least=np.nan)
    summary = table.groupby("level", sort=True).agg(accuracy=("accuracy", "mean"),
                                                    test_images=("test_images", "sum"),
                                                    lineages=("seed", "nunique"),
                                                    nearest=("nearest", "mean"),
                                                    least=("least", "min"))
    return summary.assign(short=short.reindex(summary.index, fill_value=0))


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
    near.plot(summary.index, summary["nearest"], "o-", color="tab:orange", label="mean")
    if summary["least"].notna().any():
        near.plot(summary.index, summary["least"], "v--", color="tab:red",
                  label="least exemplar")
        near.legend(frameon=False, fontsize=8)
    near.axhline(0.05, color="0.6", lw=0.8, ls=":")
    near.set_xlabel(label)
    near.set_ylabel("nearest sibling, Procrustes distance")
    near.set_ylim(0.0, None)
    save_figure(fig, path)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main())
