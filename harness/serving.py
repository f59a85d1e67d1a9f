"""`stewart-host serve --sim` as users run it, for tests and benchmarks: a subprocess with a
server file of its own (so it never meets another server on this machine), the Hexapod
client connected to it, stopped on leaving; and serve on the real-time bench."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from harness.bench import CAMERAS, GEOMETRY, Bench
from harness.processes import REPO

#: Seconds serve --sim may take to come up on a loaded machine.
START_TIMEOUT = 60.0


class Served:
    """A running server: `process`, `server_file`, `env` (for client commands), `client`."""

    def __init__(self, process: subprocess.Popen, server_file: Path, env: dict) -> None:
        self.process, self.server_file, self.env = process, server_file, env
        self.client = None

    def command(self, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        """`stewart-host ARGS` against this server."""
        return subprocess.run(
            [sys.executable, "-m", "host", *args],
            cwd=REPO,
            env=self.env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )


def serving_env(server_file: Path) -> dict:
    """The environment of a serve (and its clients) with the server file `server_file`."""
    return dict(
        os.environ,
        STEWART_HOST_SERVER_FILE=str(server_file),
        PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )


@contextlib.contextmanager
def served_on_bench(bench: Bench, *args: str, record: Path | None = None):
    """`stewart-host serve ARGS` on the real-time bench: the python-can-remote relay,
    firmware_sim (with `record`: the steps its nodes apply) and serve on the bus with the paper
    rig, its cameras and the simulated camera of the bench's true geometry, its vision and web
    processes, its server file in the bench's directory. Yields (serve, firmware_sim, a Hexapod
    connected to it, the server file); the bench stops them on leaving."""
    from host.client import Hexapod

    server_file = bench.directory / "server.json"
    url = bench.start_bus()
    firmware = bench.start_firmware(record=record)
    host = bench.start(
        "serve",
        sys.executable,
        "-m",
        "host",
        "serve",
        "--interface",
        "remote",
        "--can",
        url,
        "--geometry",
        str(GEOMETRY),
        "--cameras",
        str(CAMERAS),
        "--camera",
        f"sim:{bench.true_geometry()}",
        *args,
        env={"STEWART_HOST_SERVER_FILE": str(server_file)},
    )
    yield host, firmware, Hexapod(server_file=server_file, wait_for_server=90), server_file


@contextlib.contextmanager
def served(directory: Path, *args: str):
    """Start `stewart-host serve --sim ARGS` with its server file in `directory`; yields a
    Served once a client can talk to it; ends it (stop, else SIGINT, else kill) on leaving."""
    from host.client import Hexapod

    server_file = Path(directory) / "server.json"
    env = serving_env(server_file)
    stderr = open(Path(directory) / "serve.stderr", "w")
    process = subprocess.Popen(
        [sys.executable, "-m", "host", "serve", "--sim", *args],
        cwd=directory,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=stderr,
        text=True,
    )
    result = Served(process, server_file, env)
    try:
        deadline = time.monotonic() + START_TIMEOUT
        while not server_file.exists():
            if process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    f"serve did not start: {(Path(directory) / 'serve.stderr').read_text()[-2000:]}"
                )
            time.sleep(0.2)
        result.client = Hexapod(server_file=server_file)
        yield result
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        stderr.close()
