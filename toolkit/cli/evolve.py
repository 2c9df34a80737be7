"""``embryo evolve``: grow a lineage from a recipe, with its categories and family tree."""

from __future__ import annotations

import argparse
from pathlib import Path

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evolve", help="grow object categories by virtual phylogenesis",
        description="Grow the lineage RECIPE.toml describes into OUT: lineage.json (tree, "
                    "genotypes, categories, mesh hashes), meshes/<id>.obj and "
                    "family-tree.png.")
    p.epilog = examples(
        "embryo evolve stimuli/recipes/figure3.toml --out lineage/",
        "embryo evolve stimuli/recipes/rock.toml --out rock/ --jobs 2 --no-figure")
    p.add_argument("recipe", type=Path, metavar="RECIPE.toml")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--seed", type=int, help="override the recipe's seed")
    p.add_argument("--jobs", type=int, default=None, help="worker processes")
    p.add_argument("--no-figure", action="store_true", help="skip family-tree.png")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from toolkit.errors import InputError
    from toolkit.io import folder_out, staged
    from toolkit.phylogenesis.lineage import Recipe, evolve, save

    recipe = Recipe.from_toml(args.recipe)
    if args.seed is not None:
        if not 0 <= args.seed < 2**32:
            raise InputError(f"--seed {args.seed}; expected 0..{2**32 - 1}")
        recipe = replace(recipe, seed=args.seed)
    folder_out(args.out)
    lineage = evolve(recipe, jobs=args.jobs)
    with staged(args.out, inputs=[args.recipe]) as stage:
        save(lineage, stage)
        if not args.no_figure:
            from toolkit.phylogenesis.familytree import family_tree

            family_tree(lineage, stage / "family-tree.png",
                        title=f"{args.recipe.name}, seed {recipe.seed}")
    sizes = ", ".join(f"{k}: {len(v)}" for k, v in lineage.categories.items())
    say(f"{args.out / 'lineage.json'}: {len(lineage.specimens)} specimens; categories {sizes}")
    return 0
