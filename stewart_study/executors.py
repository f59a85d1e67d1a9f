"""Where a study's samples run, behind one small interface: `results(function, setup,
samples)` yields function(setup, k) for each k as the samples finish, in any order; leaving
the `with` block early (Ctrl-C, an error) or closing the generator cancels what has not
finished.

- LocalWorkers: concurrent.futures.ProcessPoolExecutor, worker processes started with
  "spawn" and one thread for the numeric libraries (OMP_NUM_THREADS and its kin set before
  numpy loads in the worker), SIGINT ignored in them: the program that owns them stops them.
- DaskCluster: a dask.distributed Client on an existing scheduler (tcp://HOST:PORT). Its
  workers' nannies set the same one-thread variables before the worker starts (distributed's
  `distributed.nanny.pre-spawn-environ`); start them with `--nthreads 1` (docs/study.md). A
  worker lost mid-study has its samples run again on another by the scheduler. Each sample
  first undoes the slowdown the nannies' MALLOC_TRIM_THRESHOLD_ brings (heap_for_large_arrays).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
from collections.abc import Callable, Generator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import TYPE_CHECKING

from stewart_common.errors import InputError

if TYPE_CHECKING:  # an optional extra: imported when a cluster is used
    from distributed import Client

#: One thread per worker for OpenMP, OpenBLAS, MKL, numexpr and Apple's Accelerate.
ONE_THREAD = dict.fromkeys(
    (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "NUMEXPR_NUM_THREADS",
        "VECLIB_MAXIMUM_THREADS",
    ),
    "1",
)


#: glibc's mallopt() parameter for the size from which a block is mmapped, and the largest
#: value its dynamic threshold reaches on a 64-bit machine (bytes).
M_MMAP_THRESHOLD = -3
DYNAMIC_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024


def heap_for_large_arrays() -> None:
    """Keep blocks up to 32 MiB on the heap in a process started with MALLOC_TRIM_THRESHOLD_
    (a Dask nanny sets 65536 by default), as glibc would without it.

    Setting any glibc malloc tunable turns off its dynamic mmap threshold, so every block over
    128 KiB (a rendered image, an array of the fit) is mmapped and unmapped anew: a lab sample
    took 34 s of CPU instead of 14 s. The trimming the nanny asked for stays. Nothing to do
    elsewhere (not glibc, or the threshold set explicitly)."""
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ or "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return
    mallopt(M_MMAP_THRESHOLD, DYNAMIC_MMAP_THRESHOLD_MAX)


def _in_dask_worker(function: Callable, setup, k: int) -> dict:
    """function(setup, k) in a Dask worker, its allocator first set as a plain process's."""
    heap_for_large_arrays()
    return function(setup, k)


@contextmanager
def environment(variables: dict[str, str]):
    """os.environ with `variables` set inside the block (what a spawned child inherits)."""
    before = {name: os.environ.get(name) for name in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _ignore_sigint() -> None:
    """A local worker's start: Ctrl-C reaches the whole process group; the parent decides."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalWorkers:
    """`workers` local processes (default: the machine's cores)."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.name = f"{self.workers} local worker{'s' if self.workers > 1 else ''}"

    def __enter__(self) -> LocalWorkers:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def results(self, function: Callable, setup, samples: list[int]) -> Generator[dict, None, None]:
        pool = ProcessPoolExecutor(
            self.workers, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint
        )
        finished = False
        try:
            with environment(ONE_THREAD):  # workers start as samples are submitted
                pending = {pool.submit(function, setup, k) for k in samples}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
            finished = True
        finally:
            # Samples in flight when the study stops are abandoned: ProcessPoolExecutor has no
            # public way to end them before Python 3.14's terminate_workers, so its worker
            # processes are killed one by one (SIGKILL: a sample stopped by SIGTERM would end
            # cleanly, and its worker would then take the next call already queued to it).
            processes = [] if finished else list((pool._processes or {}).values())
            pool.shutdown(wait=finished, cancel_futures=True)
            for process in processes:
                process.kill()


class DaskCluster:
    """The Dask cluster whose scheduler is at `address` (tcp://HOST:PORT)."""

    #: How long to try to reach the scheduler before giving up (s).
    connect_timeout = 10.0

    def __init__(self, address: str) -> None:
        self.address = address
        self.name = f"the Dask cluster at {address}"
        self.client: Client | None = None

    def __enter__(self) -> DaskCluster:
        try:
            from distributed import Client
        except ImportError:
            raise InputError(
                "--scheduler: needs the Dask extra: pip install 'stewart-vision-can[study]'"
            ) from None
        try:
            self.client = Client(self.address, timeout=self.connect_timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {self.address}: cannot reach the scheduler: {exc}") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()

    def results(self, function: Callable, setup, samples: list[int]) -> Generator[dict, None, None]:
        from distributed import as_completed

        client = self.client
        if client is None:
            raise RuntimeError("DaskCluster.results outside its with block")
        futures = [client.submit(_in_dask_worker, function, setup, k, pure=False) for k in samples]
        try:
            for future in as_completed(futures, loop=client.loop):
                yield future.result()
        finally:
            client.cancel(futures)
