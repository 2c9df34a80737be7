"""Where a build's tasks run: local worker processes, or a Dask distributed cluster.

Both executors take the same module-level task functions and the same task values, and
yield results in task order, so a build is byte-identical whichever runs it. Results come
back to the calling process, which alone writes files: a cluster's workers need the toolkit
installed but no access to the output folder.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from toolkit.errors import InputError
from toolkit.parallel import default_jobs, worker_setup
from toolkit.progress import Progress

T = TypeVar("T")
R = TypeVar("R")

PROBE_TIMEOUT = 2.0
"""Seconds to wait for a scheduler's address to accept a connection (:func:`probe`)."""

CHUNKS_PER_WORKER = 16
"""Dask tasks per worker for one map: enough to balance the load, few enough to be cheap.
A task's data lives on the worker it was scattered to, so the share of each is fixed before
any runs: at 4 per worker, the demo's renders took 1.22 times as long as on local workers."""


class Local:
    """``workers`` spawned processes on this machine (1: run in this process)."""

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 1:
            raise InputError(f"--workers {workers}; expected 1 or more")
        self.workers = workers or default_jobs()
        self._pool: ProcessPoolExecutor | None = None

    def describe(self) -> str:
        return f"{self.workers} local worker{'s' if self.workers > 1 else ''}"

    def imap(self, fn: Callable[[T], R], items: Sequence[T], label: str) -> Iterator[R]:
        """``fn`` over ``items``, yielding each result (in order) as soon as it is ready."""
        with Progress(len(items), label) as bar:
            if self.workers == 1 or len(items) <= 1:
                for x in items:
                    yield fn(x)
                    bar.advance()
                return
            for result in self._executor().map(fn, items):
                yield result
                bar.advance()

    def map(self, fn: Callable[[T], R], items: Sequence[T], label: str = "working"
            ) -> list[R]:
        return list(self.imap(fn, list(items), label))

    def _executor(self) -> ProcessPoolExecutor:
        # One pool for the whole build: spawning and importing costs about a second a worker.
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=multiprocessing.get_context("spawn"),
                initializer=worker_setup, initargs=(self.workers,))
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def __enter__(self) -> Local:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Dask:
    """The workers of the Dask distributed scheduler at ``address`` (e.g. ``tcp://host:8786``)
    or of a ``distributed.Client`` given directly."""

    def __init__(self, address: Any, timeout: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--scheduler needs Dask: pip install 'embryo-toolkit[cluster]'"
                             ) from None
        if isinstance(address, Client):
            self.client, self._own = address, False
        else:
            probe(str(address))
            try:
                self.client = Client(address, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"cannot reach the Dask scheduler at {address!r} ({exc}); "
                                 "expected a running scheduler, e.g. tcp://host:8786"
                                 ) from None
            except Exception as exc:  # something answers there, but it does not speak Dask
                raise InputError(f"no Dask scheduler answers at {address!r} "
                                 f"({type(exc).__name__}); expected a running scheduler, "
                                 "e.g. tcp://host:8786") from None
            self._own = True
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def describe(self) -> str:
        address = self.client.scheduler_info().get("address", "?")
        return f"Dask cluster at {address} ({self.workers} workers)"

    def imap(self, fn: Callable[[T], R], items: Sequence[T], label: str) -> Iterator[R]:
        """``fn`` over ``items`` on the cluster, yielding each result (in order) when ready.

        Items travel in chunks, up to :data:`CHUNKS_PER_WORKER` per worker, so that Dask's
        cost per task (scheduling, transfers: about 10 ms) is paid that many times per worker
        rather than once per item.
        """
        threads = max(1, default_jobs() // self.workers)
        size = max(1, -(-len(items) // (CHUNKS_PER_WORKER * self.workers)))
        chunks = [list(items[i:i + size]) for i in range(0, len(items), size)]
        # Tasks carry meshes: send them to the workers directly, not inside the task graph.
        data = self.client.scatter(chunks)
        futures = self.client.map(_on_worker, [fn] * len(chunks), data,
                                  [threads] * len(chunks), pure=False)
        try:
            with Progress(len(items), label) as bar:
                for future in futures:
                    for result in future.result():
                        yield result
                        bar.advance()
        finally:
            self.client.cancel(futures + data)

    def map(self, fn: Callable[[T], R], items: Sequence[T], label: str = "working"
            ) -> list[R]:
        return list(self.imap(fn, list(items), label))

    def close(self) -> None:
        if self._own:
            self.client.close()

    def __enter__(self) -> Dask:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def probe(address: str, timeout: float = PROBE_TIMEOUT) -> None:
    """Refuse at once a scheduler address that nothing answers at.

    A Dask client waits its whole timeout (10 s and more) for a scheduler that is not there;
    a plain TCP connection to a ``tcp://`` or ``tls://`` address (``HOST:PORT`` alone means
    ``tcp://``; no port means Dask's 8786) says so within ``timeout``. Other protocols are
    left to the client.

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``tcp://host:8786``.
    timeout : float
        Seconds to wait for the connection.

    Raises
    ------
    InputError
        The address is malformed, its host unknown, or nothing accepts a connection at it.
    """
    import socket
    from urllib.parse import urlsplit

    expected = "expected a running scheduler, e.g. tcp://host:8786"
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        return
    try:
        host, port = parts.hostname, parts.port or 8786
    except ValueError:
        host, port = None, 0
    if not host:
        raise InputError(f"--scheduler {address!r} is not a scheduler address; {expected}")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except socket.gaierror:
        raise InputError(f"cannot reach the Dask scheduler at {address!r} (unknown host "
                         f"{host!r}); {expected}") from None
    except TimeoutError:
        raise InputError(f"cannot reach the Dask scheduler at {address!r} (no answer in "
                         f"{timeout:g} s); {expected}") from None
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address!r} "
                         f"({exc.strerror or exc}); {expected}") from None


def _on_worker(fn: Callable[[T], R], chunk: list[T], threads: int) -> list[R]:
    # Before this worker's first GL context: llvmpipe's threads would only contend.
    os.environ.setdefault("LP_NUM_THREADS", str(threads))
    return [fn(item) for item in chunk]


Executor = Local | Dask
