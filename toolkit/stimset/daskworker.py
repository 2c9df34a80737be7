"""A Dask preload for building stimulus sets, for the scheduler, the nannies and the workers:
``dask scheduler --preload toolkit.stimset.daskworker`` and ``dask worker ADDRESS --preload
toolkit.stimset.daskworker --preload-nanny toolkit.stimset.daskworker``.

A Dask worker runs each task in a thread beside its event loop, and some habits of Dask's
servers cost a build's CPU-bound tasks (growth above all) time they would not lose on a plain
local worker:

- every server (scheduler, nanny, worker) wakes its event loop every 20 ms to measure how
  late the loop runs, the nannies and workers every 100 ms to read the worker's memory, and
  every 500 ms for the dashboard's system monitor. Idle, a 2-worker cluster so spends an
  eighth of a core (2.5 CPU seconds in 20 s, measured on 2 cores), and each wake-up in a
  worker takes the interpreter lock from the running task;
- the worker's loop samples the running task's stack every 10 ms for the dashboard's
  profile, holding the interpreter lock while it walks the frames;
- the nanny starts the worker with ``MALLOC_TRIM_THRESHOLD_=65536``. Setting any malloc
  threshold turns off glibc's dynamic mmap threshold, so every array above 128 KiB is mapped
  fresh from the system and unmapped when freed, and its pages are faulted in and zeroed
  again at each growth step; a plain process soon serves such arrays from its heap.

This preload, in each server it is given to, slows those wake-ups to :data:`SLOWER` (idle,
the cluster then spends 0.35 CPU seconds in 20 s), stops the profiler (the dashboard's profile
tab stays empty) and sets the malloc thresholds to those glibc's dynamic rule settles at on
64-bit systems (mmap 32 MiB, trim twice that). The set built is the same, byte for byte;
``benchmarks/bench_build.py`` measures both ways.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any

SLOWER = {"tick": 1000.0, "memory_monitor": 1000.0, "monitor": 2000.0}
"""Milliseconds between a server's periodic wake-ups, where Dask's defaults are 20, 100 and
500: the event loop's latency tick (it warns only of a loop late by 3 s or more), the memory
monitor (a worker spills or pauses, a nanny restarts its worker, up to a second later) and
the dashboard's system monitor."""

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
"""glibc's ``mallopt`` parameters (malloc.h)."""

MMAP_THRESHOLD = 32 * 1024 * 1024
"""The largest mmap threshold glibc's own dynamic rule reaches on 64-bit systems."""


def dask_setup(server: Any) -> None:
    """Called by Dask in each server process as it starts (``--preload``,
    ``--preload-nanny``): a scheduler, a nanny or a worker."""
    for name in ("profile", "profile-cycle"):
        callback = server.periodic_callbacks.pop(name, None)
        if callback is not None:
            callback.stop()
    for name, milliseconds in SLOWER.items():
        callback = server.periodic_callbacks.get(name)
        if callback is not None:  # tornado reads the interval when it schedules the next
            callback.callback_time = max(callback.callback_time, milliseconds)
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
