"""Run a function over many items in worker processes, results in input order.

Workers are started with ``spawn``: forked children of a process that has made an OpenGL
context hang, and spawn behaves the same on every platform. Results do not depend on the
number of workers, so outputs stay byte-identical.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from toolkit.progress import Progress

T = TypeVar("T")
R = TypeVar("R")

Mapper = Callable[[Callable[[Any], Any], Sequence[Any], str], list[Any]]
"""``mapper(fn, items, label) -> [fn(x) for x in items]``, however it runs them."""


def worker_setup(jobs: int) -> None:
    """Run first in each of ``jobs`` worker processes.

    llvmpipe (software OpenGL) starts one rasterizer thread per CPU in every process; with a
    process per core those threads only contend. So each worker gets its share of the CPUs
    (measured on 2 cores, 2 workers: 22 -> 28 images/s). A user's own setting wins; a GPU
    driver ignores it.
    """
    os.environ.setdefault("LP_NUM_THREADS", str(max(1, default_jobs() // max(jobs, 1))))


def default_jobs() -> int:
    """Worker processes to use by default: the CPUs this process may run on."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


def map_processes(fn: Callable[[T], R], items: Iterable[T], jobs: int | None = None,
                  label: str = "working") -> list[R]:
    """``[fn(x) for x in items]`` over ``jobs`` spawned processes, with a progress bar.

    ``fn`` must be importable (a module-level function). With ``jobs=1`` everything runs in
    this process.
    """
    todo: Sequence[T] = list(items)
    jobs = min(jobs or default_jobs(), max(len(todo), 1))
    results: list[R] = []
    with Progress(len(todo), label) as bar:
        if jobs == 1:
            for x in todo:
                results.append(fn(x))
                bar.advance()
            return results
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(jobs, mp_context=context, initializer=worker_setup,
                                 initargs=(jobs,)) as pool:
            for result in pool.map(fn, todo):
                results.append(result)
                bar.advance()
    return results


def mapper_for(jobs: int | None) -> Mapper:
    """A :data:`Mapper` over ``jobs`` local processes."""
    def run(fn: Callable[[Any], Any], items: Sequence[Any], label: str) -> list[Any]:
        return map_processes(fn, items, jobs, label)
    return run
