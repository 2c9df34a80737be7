"""Building a stimulus set: 1 local worker, 2 local workers, and a 2-worker Dask cluster.

Builds the same recipe (default: the demo, ``stimuli/recipes/demo.toml``: a 75-specimen
lineage and 120 images of 512 x 512) from scratch into fresh folders, each configuration in
a fresh process, one after the other in one run. The Dask cluster is started as a lab runs
one: a ``dask scheduler`` process and a ``dask worker --nworkers 2 --nthreads 1`` process
(tests/stimset uses an in-process ``LocalCluster``, whose scheduler shares the building
process's interpreter), once as it comes and once with the toolkit's preload in the
scheduler, the nannies and the workers (``--preload toolkit.stimset.daskworker``, and
``--preload-nanny`` for the nannies: event loops woken every second instead of every 20 ms,
no stack-sampling profiler, glibc's usual malloc thresholds instead of the nanny's
``MALLOC_TRIM_THRESHOLD_=65536``). It prints the set's size
on disk; each build's seconds, whole and per stage (evolving the lineage and writing its
meshes, rendering, and the rest: contact sheets, report page, manifest); images per second;
the speed-up from 1 to 2 workers (goal: at least 1.8); the Dask paths against the local one
(goal: within 10 %); and whether all the sets are byte-identical.

On a CPU-only machine a single worker is not single-threaded: llvmpipe (software OpenGL)
rasterizes on every core. So "1 worker" is shown twice: as a user gets it, and held to one
core (``LP_NUM_THREADS=1``, the share each of 2 workers gets on 2 cores), which is the
baseline of per-worker scaling.

Run: ``.venv/bin/python benchmarks/bench_build.py [--recipe PATH] [--only CONFIG ...]
[--repeat N]``
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CONFIGS = {
    "1 worker": ("local", 1, {}),
    "1 worker, 1 core": ("local", 1, {"LP_NUM_THREADS": "1"}),
    "2 workers": ("local", 2, {}),
    "Dask, 2 workers": ("dask", 2, {}),
    "Dask + preload": ("dask-preload", 2, {}),
}
"""Each configuration: executor, workers, environment. ``dask-preload`` starts the scheduler,
nannies and workers with ``toolkit.stimset.daskworker``, as the README's deployment note
says."""

STAGES = ("_exemplars", "_render")
"""The build's stages timed apart (the rest: contact sheets, report page, manifest)."""


def digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


@contextmanager
def cluster(workers: int, preload: bool = False) -> Iterator[str]:
    """A Dask cluster as a lab runs one: ``dask scheduler`` and ``dask worker`` processes
    (with the toolkit's worker preload, or without)."""
    dask = str(Path(sys.executable).with_name("dask"))
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / "scheduler.json"
        preloads = ["--preload", "toolkit.stimset.daskworker"] if preload else []
        scheduler = subprocess.Popen([dask, "scheduler", "--scheduler-file", str(file),
                                      "--port", "0", "--dashboard-address", ":0", *preloads],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        worker = None
        try:
            while not file.exists():
                time.sleep(0.1)
            worker = subprocess.Popen([dask, "worker", "--scheduler-file", str(file),
                                       "--nworkers", str(workers), "--nthreads", "1",
                                       "--no-dashboard",
                                       *preloads,
                                       *(["--preload-nanny", "toolkit.stimset.daskworker"]
                                         if preload else [])],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            from distributed import Client

            address = json.loads(file.read_text())["address"]
            with Client(address) as client:
                client.wait_for_workers(workers, timeout=60)
            yield address
        finally:
            for process in (worker, scheduler):
                if process is not None:
                    process.terminate()
                    process.wait()


def measure(recipe: Path, out: Path, kind: str, workers: int) -> dict[str, float]:
    """Build once in this process; the whole build's seconds and each stage's."""
    from toolkit.stimset import build as build_module
    from toolkit.stimset.executors import Dask, Local
    from toolkit.stimset.recipe import read_recipe

    spent = dict.fromkeys(STAGES, 0.0)

    def timed(name: str) -> Callable[..., Any]:
        stage = getattr(build_module, name)

        def run(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            result = stage(*args, **kwargs)
            spent[name] = time.perf_counter() - start
            return result
        return run

    for name in STAGES:
        setattr(build_module, name, timed(name))
    executor: Local | Dask
    if kind == "local":
        with Local(workers) as executor:
            executor.map(abs, [0, 1])  # workers started first, as a cluster's would be
            start = time.perf_counter()
            stimset = build_module.build(read_recipe(recipe), out, executor)
            total = time.perf_counter() - start
    else:
        with cluster(workers, preload=kind == "dask-preload") as address, \
                Dask(address) as executor:
            start = time.perf_counter()
            stimset = build_module.build(read_recipe(recipe), out, executor)
            total = time.perf_counter() - start
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"total": total, "exemplars": spent["_exemplars"], "render": spent["_render"],
            "rest": total - spent["_exemplars"] - spent["_render"],
            "images": len(stimset.stimuli), "megabytes": size / 1e6}


def main() -> None:
    here = Path(__file__).resolve().parents[1]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", type=Path, default=here / "stimuli/recipes/demo.toml")
    parser.add_argument("--only", nargs="+", choices=tuple(CONFIGS), metavar="CONFIG",
                        help="measure only these configurations (of: "
                             f"{', '.join(CONFIGS)}); the ratios need '2 workers'")
    parser.add_argument("--repeat", type=int, default=1, metavar="N",
                        help="build each configuration N times, in interleaved rounds so "
                             "that a machine's drift hits all alike, and show the medians")
    parser.add_argument("--one", nargs=3, metavar=("KIND", "WORKERS", "OUT"),
                        help=argparse.SUPPRESS)  # one configuration, in a child process
    args = parser.parse_args()
    if args.one:
        kind, workers, out = args.one
        print(json.dumps(measure(args.recipe, Path(out), kind, int(workers))))
        return
    chosen = [name for name in CONFIGS if not args.only or name in args.only]
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in chosen}
    digests = set()
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.repeat):
            for name in chosen:
                kind, workers, env = CONFIGS[name]
                out = Path(tmp) / f"{list(CONFIGS).index(name)}-{round_}"
                child = subprocess.run(
                    [sys.executable, __file__, "--recipe", str(args.recipe), "--one", kind,
                     str(workers), str(out)], env={**os.environ, **env}, capture_output=True,
                    text=True, check=True)
                runs[name].append(json.loads(child.stdout.strip().splitlines()[-1]))
                digests.add(digest(out))
                shutil.rmtree(out)
    results = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
               for name, rs in runs.items()}
    if args.repeat > 1:
        print(f"medians of {args.repeat} builds per configuration, in interleaved rounds")
        for name, rs in runs.items():
            print(f"  {name}: " + ", ".join(f"{r['total']:.1f}" for r in rs) + " s")
    n = next(iter(results.values()))["images"]
    print(f"recipe {args.recipe.name}: {n} images, {os.cpu_count()} CPUs")
    print(f"set: {next(iter(results.values()))['megabytes']:.1f} MB")
    print(f"{'executor':<18} {'build s':>8} {'images/s':>9} {'lineage s':>10} {'render s':>9} "
          f"{'render img/s':>13} {'the rest s':>11}")
    for name, r in results.items():
        print(f"{name:<18} {r['total']:8.2f} {n / r['total']:9.1f} {r['exemplars']:10.2f} "
              f"{r['render']:9.2f} {n / r['render']:13.1f} {r['rest']:11.2f}")
    def ratio(text: str, num: str, den: str, stages: dict[str, str], goal: str) -> None:
        if num in results and den in results:  # both measured (see --only)
            a, b = results[num], results[den]
            print(f"{text}: " + ", ".join(f"{stage} {a[k] / b[k]:.2f}"
                                          for stage, k in stages.items()) + f" ({goal})")

    for label in ("1 worker", "1 worker, 1 core"):
        ratio(f"speed-up {label} -> 2 workers", label, "2 workers",
              {"whole build": "total", "rendering": "render"}, "goal >= 1.8")
    for label in ("Dask, 2 workers", "Dask + preload"):
        ratio(f"{label} / local (2 workers)", label, "2 workers",
              {"whole build": "total", "lineage": "exemplars", "rendering": "render"},
              "goal <= 1.10")
    print(f"identical sets: {len(digests) == 1}")


if __name__ == "__main__":
    main()
