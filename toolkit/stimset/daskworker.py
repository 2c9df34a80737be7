"""A Dask worker preload for building stimulus sets: ``dask worker ADDRESS --preload
toolkit.stimset.daskworker``.

A Dask worker runs each task in a thread beside its event loop, and two of its habits cost a
build's CPU-bound tasks (growth above all) time they would not lose on a plain local worker:

- the loop samples the running task's stack every 10 ms for the dashboard's profile, holding
  the interpreter lock while it walks the frames;
- the nanny starts the worker with ``MALLOC_TRIM_THRESHOLD_=65536``. Setting any malloc
  threshold turns off glibc's dynamic mmap threshold, so every array above 128 KiB is mapped
  fresh from the system and unmapped when freed, and its pages are faulted in and zeroed
  again at each growth step; a plain process soon serves such arrays from its heap.

This preload stops the profiler (the dashboard's profile tab stays empty) and sets the mmap
threshold to the 32 MiB that glibc's dynamic rule reaches on 64-bit systems, the trim
threshold to twice that as the rule does, in the worker alone. The set built is the same,
byte for byte; ``benchmarks/bench_build.py`` measures both ways.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
"""glibc's ``mallopt`` parameters (malloc.h)."""

MMAP_THRESHOLD = 32 * 1024 * 1024
"""The largest mmap threshold glibc's own dynamic rule reaches on 64-bit systems."""


def dask_setup(worker: Any) -> None:
    """Called by Dask in each worker process as it starts (``--preload``)."""
    for name in ("profile", "profile-cycle"):
        callback = worker.periodic_callbacks.pop(name, None)
        if callback is not None:
            callback.stop()
    glibc_thresholds()


def glibc_thresholds() -> bool:
    """Set this process's malloc thresholds to those glibc's dynamic rule settles at; False
    where there is no glibc (musl, macOS), which leaves the allocator as it is."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and \
        bool(mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD))
