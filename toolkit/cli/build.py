"""``embryo build``: a whole stimulus set from its recipe, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from toolkit.cli.usage import examples
from toolkit.progress import say


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "build", help="build a stimulus set (meshes, images, masks, sheets, manifest)",
        description="Build the stimulus set RECIPE.toml describes into OUT: meshes/, images/, "
                    "masks/, sheets/<category>.png, lineage/, the set's page report/ (with "
                    "the fragment ideal observer's expected accuracy on the test images) and "
                    "manifest.json (every file with its sha256, every seed, the recipe). "
                    "Deterministic and resumable: run it again after an interruption and it "
                    "finishes the same set.")
    p.epilog = examples(
        "embryo build stimuli/recipes/pilot.toml --out stimuli/sets/pilot",
        "embryo build stimuli/recipes/demo.toml --out stimuli/sets/demo --workers 8",
        "embryo build stimuli/recipes/demo.toml --out stimuli/sets/demo --scheduler "
        "tcp://HOST:8786")
    p.add_argument("recipe", type=Path, metavar="RECIPE.toml")
    p.add_argument("--out", type=Path, required=True, help="the set's folder")
    p.add_argument("--seed", type=int, help="override the recipe's seed")
    p.add_argument("--no-observer", action="store_true",
                   help="leave the fragment ideal observer off the set's page (it selects "
                        "fragments from the training images: a minute for a hundred "
                        "512-pixel images)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local worker processes (default: CPUs)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the tasks on the Dask scheduler at ADDRESS (tcp://host:8786)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from toolkit.stimset.build import build
    from toolkit.stimset.executors import Dask, Local
    from toolkit.stimset.measures import measure_spread
    from toolkit.stimset.recipe import read_recipe

    source = read_recipe(args.recipe, seed=args.seed)
    executor = Dask(args.scheduler) if args.scheduler else Local(args.workers)
    with executor:
        stimset = build(source, args.out, executor, observer=not args.no_observer)
        ran_on = executor.describe()
    counts = ", ".join(f"{c}: {len(stimset.select(c))}" for c in stimset.categories)
    say(f"{args.out}: stimulus set '{stimset.name}' (seed {stimset.seed}), "
        f"{len(stimset.stimuli)} images ({counts}) on {ran_on}; manifest sha256 "
        f"{stimset.sha256[:12]}")
    targets = {c.name: c.photometric for c in source.recipe.categories}
    for category in stimset.categories:
        d = measure_spread(stimset.select(category))
        if d is not None:
            say(f"  {category}: image size (sqrt of mask area) mean {d['mean']:.1f} px, CV "
                f"{d['cv']:.3f}, bimodality coefficient {d['bimodality']:.2f}, two groups "
                f"{d['modes_ratio']:.2f}x apart")
        for name in targets.get(category, ()):
            say(f"  {category}: {photometric_summary(stimset, category, name)}")
    if not args.no_observer:
        say(observer_line(stimset))
    return 0


def observer_line(stimset: Any) -> str:
    """What the set's page says of the fragment ideal observer, as one line."""
    from toolkit.stimset.report import REPORT

    observer = stimset.root / REPORT / "ideal-observer.csv"
    if not observer.is_file():
        return "ideal observer: none (the set has no training or no test images)"
    import pandas as pd

    row = pd.read_csv(observer).iloc[0]
    return (f"ideal observer: {row['accuracy']:.3f} of the test images (exact p(F|C): "
            f"{row['accuracy (exact p(F|C))']:.3f}); {stimset.root / REPORT / 'index.html'}")


def photometric_summary(stimset: Any, category: str, name: str) -> str:
    """One line on how a category's images met its ``luminance`` or ``contrast`` target."""
    from toolkit.stimset.measures import measure_spread

    wanted = {e.id: e.targets[name] for e in stimset.exemplars if name in e.targets}
    shown = [s for s in stimset.select(category) if s.exemplar in wanted]
    misses = [abs(s.measures[f"object_{name}"] - wanted[s.exemplar]) for s in shown]
    d = measure_spread(shown, f"object_{name}")
    spread = "" if d is None else (f"mean {d['mean']:.3f}, CV {d['cv']:.3f}, bimodality "
                                   f"coefficient {d['bimodality']:.2f}, two groups "
                                   f"{d['modes_ratio']:.2f}x apart; ")
    close = sum(m <= 0.01 for m in misses)
    return (f"object {name} {spread}{close} of {len(shown)} images within 0.01 of their "
            f"exemplar's target (largest miss {max(misses, default=0.0):.3f})")
