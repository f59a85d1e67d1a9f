"""The multi-process bench as a user runs it (docs/closed-loop.md, "A bench"), for benchmarks
and tests: a python-can-remote server on 127.0.0.1, `firmware_sim` (optionally `--record`),
`stewart-host run`, CPU burners and a stray device, each its own process in its own process
group; SIGSTOP/SIGCONT of a process after a delay measured with time.monotonic; what each run
leaves: exit status, stderr's last line, the run directory.

    with Bench(tmp_path) as bench:                  # or Bench(tmp_path, url=remote_url)
        bench.start_bus()                        # stewart-relay --port PORT (127.0.0.1)
        bench.start_firmware(record=tmp_path / "rec.npz")
        bench.start_burners(1)
        host = bench.start_host("--pose", "0.05,0,0,0,0,0", "--hold", "2")
        freeze = bench.freeze(host, after=1.5, duration=0.05)
        run = bench.finish_host(host, timeout=60)   # Run(status, last_line, run_directory, ...)
    # leaving: every process started is stopped (SIGINT, then SIGKILL of its process group)

Nothing here asserts a timing: the benchmarks measure, the tests only check outcomes.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from harness.processes import REPO

GEOMETRY = REPO / "examples" / "paper-rig.yaml"
CAMERAS = REPO / "examples" / "paper-cameras.yaml"
BURNER = "while True: pass"
CLOCK_TICK = os.sysconf("SC_CLK_TCK")
#: SCHED_FIFO priority of the thread that sends SIGSTOP/SIGCONT, where allowed: above the
#: host's own (stewart_common.canbus.REALTIME_PRIORITY), so the freeze lasts what it should.
FREEZER_PRIORITY = 20


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def load_average() -> str:
    """'load 1.95 2.19 1.59' (1, 5, 15 min averages of this machine, every job on it)."""
    try:
        return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        return "load unknown"


@contextlib.contextmanager
def sigterm_exits():
    """Within: SIGTERM raises SystemExit in the main thread (as SIGINT raises
    KeyboardInterrupt), so a `with Bench(...)` stops its processes when the caller is
    terminated."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def last_line(text: str) -> str:
    """The last non-empty line of a process's output (a live status line ends with \\r)."""
    lines = [line.strip() for line in text.replace("\r", "\n").splitlines() if line.strip()]
    return lines[-1] if lines else ""


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of one process (s), from /proc/PID/stat; None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rfind(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICK


def policy(pid: int) -> str:
    """The scheduling class of a process: 'FIFO 10', 'OTHER', ... ('?' when it is gone)."""
    names = {
        getattr(os, name): name[6:]
        for name in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
        if hasattr(os, name)
    }
    try:
        kind = os.sched_getscheduler(pid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
        priority = os.sched_getparam(pid).sched_priority
    except OSError:
        return "?"
    return f"{names.get(kind, kind)}{f' {priority}' if priority else ''}"


def children(pid: int) -> dict[int, str]:
    """The child processes of `pid`: pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            if int(stat[stat.rfind(")") + 2 :].split()[1]) == pid:
                found[int(entry.name)] = (
                    (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                )
        except (OSError, ValueError, IndexError):
            continue
    return found


def vision_child(pid: int) -> int | None:
    """The host's vision process (multiprocessing 'spawn', not its resource tracker), or None."""
    for child, command in children(pid).items():
        if "spawn_main" in command and "resource_tracker" not in command:
            return child
    return None


@dataclass
class Process:
    """One process of the bench: its Popen, where its stdout and stderr go, when it started."""

    name: str
    popen: subprocess.Popen
    stdout: Path
    stderr: Path
    started: float  # time.monotonic()
    ended: float | None = None  # time.monotonic() when it was seen to exit
    log_dir: Path | None = None  # stewart-host run: its --log directory
    summary: Path | None = None  # the stray device: what it sent
    stop_sent: float | None = None  # time.monotonic() when stop() signalled it

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.poll() is None

    def poll(self) -> int | None:
        status = self.popen.poll()
        if status is not None and self.ended is None:
            self.ended = time.monotonic()
        return status

    def wait(self, timeout: float) -> int | None:
        """Wait for the exit (status), None on timeout; `ended` is the monotonic time seen."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            status = self.poll()
            if status is not None:
                return status
            time.sleep(0.002)
        return self.poll()

    def stderr_text(self) -> str:
        try:
            return self.stderr.read_text(errors="replace")
        except OSError:
            return ""

    def stdout_text(self) -> str:
        try:
            return self.stdout.read_text(errors="replace")
        except OSError:
            return ""

    def send(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, sig)

    def kill_group(self) -> None:
        """SIGKILL the whole process group (the process and any children, e.g. vision)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(5)
        self.poll()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int | None:
        """Ask it to end (`sig`, after a SIGCONT in case it is stopped), wait `timeout`, then
        SIGKILL its group; also SIGKILL what is left of its group afterwards."""
        if self.alive():
            self.stop_sent = time.monotonic()
            self.send(signal.SIGCONT)
            self.send(sig)
            if self.wait(timeout) is None:
                self.kill_group()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)  # children left behind (none when it ended well)
        return self.poll()


@dataclass
class Freeze:
    """A SIGSTOP / SIGCONT of one process: when they were sent (time.monotonic, which is the
    host's bus time on this machine), and whether the process was still there."""

    target: str
    after: float
    duration: float
    stopped_at: float | None = None
    continued_at: float | None = None
    done: threading.Event = field(default_factory=threading.Event)

    @property
    def frozen_for(self) -> float | None:
        if self.stopped_at is None or self.continued_at is None:
            return None
        return self.continued_at - self.stopped_at


@dataclass
class Run:
    """What a finished `stewart-host run` left: exit status (None: it had to be killed), the
    last line of its stderr, its run directory, its wall time, its whole stderr and stdout."""

    status: int | None
    last_line: str
    run_directory: Path | None
    wall: float
    stderr: str
    stdout: str
    ended: float | None


def _sleep_until(deadline: float) -> None:
    """Sleep to a monotonic deadline, the last 2 ms spinning."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        time.sleep(left - 0.002 if left > 0.003 else 0)


class Bench:
    """The processes of one bench, in `directory`; a context manager that stops them all.

    `url`: an existing python-can-remote server (e.g. the tests' `remote_url`), else
    `start_bus()` starts one as its own process."""

    def __init__(self, directory: Path, url: str | None = None, true_geometry: Path | None = None) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.url = url
        self.processes: list[Process] = []
        self.server: Process | None = None
        self.server_realtime = False
        self._count = 0
        self._true = true_geometry

    def __enter__(self) -> Bench:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- processes ----------------------------------------------------------------------------

    def _stem(self, name: str) -> Path:
        """Where the next process's files go: <directory>/<NN>-<name>.*"""
        self._count += 1
        return self.directory / f"{self._count:02d}-{name}"

    def start(self, name: str, *argv: str, stem: Path | None = None, env: dict | None = None) -> Process:
        """Start `argv` from the repository root in its own session (process group), stdout
        and stderr to files in the directory (`stem`.out, `stem`.err), `env` added to the
        environment."""
        stem = self._stem(name) if stem is None else stem
        stdout, stderr = stem.with_suffix(".out"), stem.with_suffix(".err")
        with open(stdout, "wb") as out, open(stderr, "wb") as err:
            popen = subprocess.Popen(
                list(argv),
                cwd=REPO,
                env=_env() | (env or {}),
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=err,
                start_new_session=True,
            )
        process = Process(name, popen, stdout, stderr, time.monotonic())
        self.processes.append(process)
        return process

    def start_bus(self, timeout: float = 30.0, plain: bool = False) -> str:
        """`stewart-relay --port PORT` (docs/firmware.md's command: python-can-remote's server on
        127.0.0.1 at SCHED_FIFO stewart_common.canbus.RELAY_PRIORITY where allowed; `server_realtime`
        says whether it got it); or, `plain`, python-can-remote's own `python -m can_remote -i
        virtual -c 0 -H 127.0.0.1 -p PORT` at a normal priority, to measure what the priority
        is worth. Waits until it accepts connections; returns its ws:// URL."""
        port = free_port()
        if plain:
            argv = ("-m", "can_remote", "-i", "virtual", "-c", "0", "-H", "127.0.0.1", "-p", str(port))
        else:
            argv = ("-m", "stewart_common.relay", "--port", str(port))
        server = self.start("server", sys.executable, *argv)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not server.alive():
                raise RuntimeError(f"bus relay ended: {last_line(server.stderr_text())}")
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.5):
                break
            time.sleep(0.05)
        else:
            raise RuntimeError(f"bus relay not listening on 127.0.0.1:{port} within {timeout:.0f} s")
        with contextlib.suppress(AttributeError, OSError):
            self.server_realtime = os.sched_getscheduler(server.pid) == os.SCHED_FIFO
        self.server = server
        self.url = f"ws://127.0.0.1:{port}/"
        return self.url

    def start_firmware(
        self, *args: str, record: Path | None = None, lockstep: bool = False, timeout: float = 30.0
    ) -> Process:
        """`firmware_sim --interface remote --can URL` (+ --lockstep, --record FILE, args);
        waits until its nodes listen on the bus (its log line)."""
        argv = [sys.executable, "-m", "firmware_sim", "--interface", "remote", "--can", self._url(), *args]
        if lockstep:
            argv.append("--lockstep")
        if record is not None:
            argv += ["--record", str(record)]
        firmware = self.start("firmware", *argv)
        if self.wait_for_text(firmware, "firmware_sim: nodes", timeout) is None:
            raise RuntimeError(
                f"firmware_sim did not come up within {timeout:.0f} s: "
                f"{last_line(firmware.stderr_text()) or 'no output'}"
            )
        return firmware

    def true_geometry(self) -> Path:
        """The bench's true.yaml: the paper's rig with seeded errors (perturbed_geometry, seed 1), the
        rig of examples/paper-rig-as-built.yaml."""
        if self._true is None:
            from host.geometry import load_geometry, save_geometry
            from host.packaged import paper_rig
            from host.sim.rig import perturbed_geometry

            self._true = self.directory / "true.yaml"
            save_geometry(perturbed_geometry(load_geometry(paper_rig()), 1), self._true)
        return self._true

    def start_host(
        self, *args: str, lockstep: bool = False, log: bool = True, camera: str | None = None
    ) -> Process:
        """`stewart-host run --interface remote --can URL --geometry examples/paper-rig.yaml
        --cameras examples/paper-cameras.yaml --camera sim:true.yaml` + args (docs/closed-loop.md's
        recipe), `--log` to a directory of its own, `--lockstep` on request."""
        stem = self._stem("host")
        argv = [
            sys.executable,
            "-m",
            "host",
            "run",
            "--interface",
            "remote",
            "--can",
            self._url(),
            "--geometry",
            str(GEOMETRY),
            "--cameras",
            str(CAMERAS),
            "--camera",
            camera or f"sim:{self.true_geometry()}",
            *args,
        ]
        if lockstep:
            argv.append("--lockstep")
        log_dir = stem.with_suffix(".log.d") if log else None
        if log_dir is not None:
            argv += ["--log", str(log_dir)]
        host = self.start("host", *argv, stem=stem)
        host.log_dir = log_dir
        return host

    def start_burners(self, count: int) -> list[Process]:
        """`python3 -c 'while True: pass'`, `count` times."""
        return [self.start("burner", sys.executable, "-c", BURNER) for _ in range(count)]

    def start_stray(self, rate: float, seed: int = 0, refusable: bool = False) -> Process:
        """A stray device on its own connection to the bus (harness.stray), `rate` frames/s
        (`refusable`: only frames the codec refuses); it writes what it sent to <its
        files>.json when stopped (SIGINT)."""
        stem = self._stem("stray")
        summary = stem.with_suffix(".json")
        stray = self.start(
            "stray",
            sys.executable,
            "-m",
            "harness.stray",
            "--can",
            self._url(),
            "--rate",
            str(rate),
            "--seed",
            str(seed),
            "--summary",
            str(summary),
            *(["--refusable"] if refusable else []),
            stem=stem,
        )
        stray.summary = summary
        if self.wait_for_text(stray, "sending", 30.0) is None:
            raise RuntimeError(f"stray device did not start: {last_line(stray.stderr_text()) or 'no output'}")
        return stray

    def _url(self) -> str:
        if self.url is None:
            raise RuntimeError("no bus: start_bus() first, or give Bench(url=...)")
        return self.url

    # -- watching and disturbing --------------------------------------------------------------

    @staticmethod
    def wait_for_text(process: Process, text: str, timeout: float) -> float | None:
        """Wait until `text` appears on the process's stderr: the monotonic time it was seen,
        None on timeout or when the process ended without it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in process.stderr_text():
                return time.monotonic()
            if not process.alive():
                return None
            time.sleep(0.005)
        return None

    @staticmethod
    def freeze(process: Process, after: float, duration: float, start: float | None = None) -> Freeze:
        """SIGSTOP `process` `after` s from `start` (monotonic, default now), SIGCONT it
        `duration` s later, from a thread; the Freeze records when each signal went."""
        start = time.monotonic() if start is None else start
        freeze = Freeze(process.name, after, duration)

        def work() -> None:
            with contextlib.suppress(
                AttributeError, PermissionError, OSError
            ):  # where allowed (root): on time
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FREEZER_PRIORITY))
            try:
                _sleep_until(start + after)
                if not process.alive():
                    return
                freeze.stopped_at = time.monotonic()
                process.send(signal.SIGSTOP)
                _sleep_until(freeze.stopped_at + duration)
                process.send(signal.SIGCONT)
                freeze.continued_at = time.monotonic()
            finally:
                freeze.done.set()

        threading.Thread(target=work, name=f"freeze-{process.name}", daemon=True).start()
        return freeze

    def finish_host(self, host: Process, timeout: float) -> Run:
        """Wait for a host run to end (at most `timeout` s, then SIGINT, then SIGKILL)."""
        status = host.wait(timeout)
        if status is None:
            host.stop(signal.SIGINT, 20.0)
            status = None
        log_dir = host.log_dir
        runs = sorted(log_dir.iterdir()) if log_dir is not None and log_dir.is_dir() else []
        stderr = host.stderr_text()
        return Run(
            status,
            last_line(stderr),
            runs[-1] if runs else None,
            (host.ended or time.monotonic()) - host.started,
            stderr,
            host.stdout_text(),
            host.ended,
        )

    def close(self) -> None:
        """Stop everything still running: hosts and strays first (SIGINT: their logs are
        flushed), then firmware (SIGINT: its record is written), the server, burners."""
        order = {"host": 0, "stray": 1, "firmware": 2, "server": 3, "burner": 4}
        for process in sorted(self.processes, key=lambda p: order.get(p.name, 5)):
            if process.name == "burner":
                process.kill_group()
            else:
                process.stop(signal.SIGINT, 60.0 if process.name == "firmware" else 20.0)
