"""Building a stimulus set: 1 local worker, 2 local workers, and a 2-worker Dask cluster.

Builds the same recipe (default: the demo, ``stimuli/recipes/demo.toml``: a 75-specimen
lineage and 100 images of 512 x 512) from scratch into fresh folders, side by side in one
run, and prints images per second of the whole build and of its rendering stage, the
speed-up from 1 to 2 workers (goal: at least 1.8) and the Dask path against the local one
(goal: within 10 %). It also checks that the three sets are byte-identical.

Run: ``.venv/bin/python benchmarks/bench_build.py [--recipe PATH]``
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
import time
from pathlib import Path

from toolkit.stimset import build as build_module
from toolkit.stimset.build import build
from toolkit.stimset.executors import Dask, Local
from toolkit.stimset.recipe import read_recipe


def digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def timed_build(recipe: Path, out: Path, executor: Local | Dask) -> tuple[float, float, int]:
    """(whole build s, rendering stage s, images)."""
    spent = {"render": 0.0}
    render = build_module._render

    def timed_render(*args, **kwargs):  # type: ignore[no-untyped-def]
        start = time.perf_counter()
        render(*args, **kwargs)
        spent["render"] = time.perf_counter() - start

    build_module._render = timed_render
    try:
        start = time.perf_counter()
        stimset = build(read_recipe(recipe), out, executor)
        total = time.perf_counter() - start
    finally:
        build_module._render = render
    return total, spent["render"], len(stimset.stimuli)


def main() -> None:
    here = Path(__file__).resolve().parents[1]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, default=here / "stimuli/recipes/demo.toml")
    args = parser.parse_args()
    from distributed import Client, LocalCluster

    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        with Local(1) as one:
            results["1 worker"] = timed_build(args.recipe, Path(tmp) / "one", one)
        with Local(2) as two:
            two.map(abs, [0, 1])  # start the workers first, as a cluster would be
            results["2 workers"] = timed_build(args.recipe, Path(tmp) / "two", two)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client, \
                Dask(client) as dask:
            results["Dask, 2 workers"] = timed_build(args.recipe, Path(tmp) / "dask", dask)
        same = len({digest(Path(tmp) / name) for name in ("one", "two", "dask")}) == 1
    print(f"recipe {args.recipe.name}: {results['1 worker'][2]} images")
    print(f"{'executor':<16} {'build s':>8} {'images/s':>9} {'render s':>9} {'render img/s':>13}")
    for name, (total, render, n) in results.items():
        print(f"{name:<16} {total:8.2f} {n / total:9.1f} {render:9.2f} {n / render:13.1f}")
    one, two, dask = results.values()
    print(f"speed-up 1 -> 2 workers: whole build {one[0] / two[0]:.2f}x, rendering "
          f"{one[1] / two[1]:.2f}x (goal >= 1.8)")
    print(f"Dask / local (2 workers): whole build {dask[0] / two[0]:.2f}, rendering "
          f"{dask[1] / two[1]:.2f} (goal <= 1.10)")
    print(f"identical sets: {same}")


if __name__ == "__main__":
    main()
