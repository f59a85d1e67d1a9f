"""The command-line tools as users run them, from tests and benchmarks: `python -m MODULE`
in a subprocess (exit status, stdout and stderr as a user sees them), a python-can-remote
server on 127.0.0.1 for the multi-process bench bus (no vcan needed), and the C firmware
built with `make -C firmware`."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
from pathlib import Path

#: The repository this harness belongs to (tests and benchmarks run from a checkout).
REPO = Path(__file__).resolve().parents[1]
PAPER_RIG = REPO / "examples" / "paper-rig.yaml"


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def run_module(
    module: str, *args: str, timeout: float = 120.0, cwd: Path = REPO
) -> subprocess.CompletedProcess:
    """`python -m <module> args...` to completion, from the repository root (or `cwd`)."""
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def start_module(module: str, *args: str, cwd: Path = REPO) -> subprocess.Popen:
    """`python -m <module> args...` in the background, stdout and stderr piped."""
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def make_firmware(build: Path, *targets: str) -> subprocess.CompletedProcess:
    """`make -C firmware BUILD=build targets...` (its host libraries by default); RuntimeError
    with make's last lines if it fails or make is missing (the C tests fail, not skip, where
    the firmware cannot be built)."""
    try:
        done = subprocess.run(
            ["make", "-C", str(REPO / "firmware"), f"BUILD={build}", f"PYTHON={sys.executable}", *targets],
            capture_output=True,
            text=True,
            check=False,
        )
    except FileNotFoundError:
        raise RuntimeError(
            "make -C firmware: no `make` on PATH (the C firmware needs make and a C compiler)"
        ) from None
    if done.returncode != 0:
        tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-15:])
        raise RuntimeError(f"make -C firmware {' '.join(targets)} failed ({done.returncode}):\n{tail}")
    return done


@contextlib.contextmanager
def remote_server(channel: str | None = None):
    """A python-can-remote server on 127.0.0.1 (a free port) over a python-can virtual
    channel, in a thread of this process; yields its ws:// URL and stops it on leaving.
    python-can-remote's own server, not stewart_common.relay's: the benchmarks also measure older
    commits (benchmarks/baseline.py), whose trees have no stewart_common.relay."""
    from can_remote.server import RemoteServer

    server = RemoteServer(
        "127.0.0.1",
        0,
        interface="virtual",
        channel=channel or f"remote-{os.getpid()}-{threading.get_ident()}-{id(object())}",
    )
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"ws://127.0.0.1:{server.server_port}/"
    finally:
        server.shutdown()
        server.server_close()
