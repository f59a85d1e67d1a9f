"""A real Dask cluster on 127.0.0.1 for tests and benchmarks: a scheduler and workers started
as separate processes (`dask scheduler`, `dask worker`, as a user starts them on a cluster's
machines, docs/study.md), every one bound to 127.0.0.1 with no dashboard, each worker one
thread in its own process group so that a test can kill one, nanny and all; every process
stopped on leaving."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from harness.processes import REPO, _env

STARTUP_TIMEOUT = 60.0  # s for the scheduler to write its file and the workers to join


@dataclass
class Cluster:
    """The scheduler's address (tcp://127.0.0.1:PORT) and the worker processes (nannies)."""

    address: str
    workers: list[subprocess.Popen] = field(default_factory=list)

    def kill_worker(self, index: int) -> None:
        """SIGKILL worker `index`'s whole process group (its nanny and the worker)."""
        os.killpg(self.workers[index].pid, signal.SIGKILL)
        self.workers[index].wait(timeout=10)


def _start(module: str, *args: str, log: Path) -> subprocess.Popen:
    with log.open("w") as out:
        return subprocess.Popen(
            [sys.executable, "-m", module, *args],
            cwd=REPO,
            env=_env(),
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)


@contextlib.contextmanager
def dask_cluster(workers: int = 2):
    """A scheduler on 127.0.0.1 (a free port) and `workers` one-thread workers joined to it;
    yields the Cluster, then stops every process."""
    from distributed import Client

    with tempfile.TemporaryDirectory(prefix="stewart-dask-") as name:
        folder = Path(name)
        scheduler_file = folder / "scheduler.json"
        common = ("--no-dashboard", "--host", "127.0.0.1")
        processes = [
            _start(
                "distributed.cli.dask_scheduler",
                *common,
                "--port",
                "0",
                "--scheduler-file",
                str(scheduler_file),
                log=folder / "scheduler.log",
            )
        ]
        try:
            deadline = time.monotonic() + STARTUP_TIMEOUT
            while not scheduler_file.exists() or not scheduler_file.read_text().strip():
                if time.monotonic() > deadline or processes[0].poll() is not None:
                    raise RuntimeError(
                        f"the Dask scheduler did not start: {(folder / 'scheduler.log').read_text()}"
                    )
                time.sleep(0.1)
            address = json.loads(scheduler_file.read_text())["address"]
            cluster = Cluster(address)
            for index in range(workers):
                cluster.workers.append(
                    _start(
                        "distributed.cli.dask_worker",
                        *common,
                        "--nthreads",
                        "1",
                        "--scheduler-file",
                        str(scheduler_file),
                        "--death-timeout",
                        "30",
                        log=folder / f"worker-{index}.log",
                    )
                )
            processes += cluster.workers
            with Client(address, timeout=STARTUP_TIMEOUT) as client:
                client.wait_for_workers(workers, timeout=STARTUP_TIMEOUT)
            yield cluster
        finally:
            for process in reversed(processes):
                _stop(process)
