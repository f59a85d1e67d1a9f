"""`stewart-host serve` on the real-time bench (python-can-remote on 127.0.0.1, firmware_sim
--record in its own process, serve with its vision and web processes): the command-to-motion
latency, from the client's call to the first changed setpoint a node applies (the nodes'
record: their bus time is the host's monotonic clock), p50/p99 over moves; the 200 Hz loop's
cycle period (p50/p99/max, the server's own statistics over the last 10 s) and the server's
CPU with no client, while a client moves it, and with the dashboard open in headless
chromium; the dashboard's update rate. Then `serve --sim` (cameras in the control process):
the dashboard's status updates and camera pictures per second, and the server's CPU with the
browser closed and open.

Goal: latency p99 <= the setpoint lead + 50 ms, planning and the motion check included (a move
starts at the first point not yet planned, a lead ahead of the legs). The bench runs with
`--lead 0.25`, as docs/closed-loop.md's bench recipe does on a shared 2-core machine, with stewart-relay
as the bus (a 0.1 s lead faults there when the machine stalls the host); the overhead beyond the lead is the figure
to hold against the 50 ms. Open loop (the cameras still measure, in their process), so a
hold's setpoints are constant and the first changed one is the move's."""

from __future__ import annotations

import contextlib
import json
import shutil
import time
from pathlib import Path

import numpy as np

from benchmarks.timing import per_call_seconds, print_table
from harness.bench import (
    CAMERAS,
    GEOMETRY,
    Bench,
    children,
    cpu_seconds,
    load_average,
)
from harness.serving import served, served_on_bench
from host.client import Hexapod
from host.loop.link import CONTROL_PERIOD
from protocol.enums import NodeState
from stewart_common.errors import JobError

#: The setpoint lead of the bench (s): docs/closed-loop.md's bench recipe on a loaded laptop.
LEAD = 0.25
#: serve's options on the bench: open loop (a hold's setpoints are constant, so the first changed
#: one is the motion's), lead LEAD.
OPEN_LOOP = ("--open-loop", "--lead", str(LEAD))
#: Bus time as frames carry it wraps every 4.096 s (protocol.frames.wire_time).
WIRE_WRAP = 4.096
#: A move whose onset is not found this soon after a lead from its call (s) is left out, counted as unmatched.
MATCH_WITHIN = 1.0
#: Seconds each phase is watched (the server's timing window is 10 s).
PHASE = 10.0
#: The dashboard's browser (Debian's chromium), its flags as the tests use them.
CHROMIUM = "/usr/bin/chromium"
BROWSER_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def server_cpu(pid: int) -> tuple[float, float]:
    """CPU seconds so far of the control process and of its children (web, vision)."""
    own = cpu_seconds(pid) or 0.0
    return own, sum(cpu_seconds(child) or 0.0 for child in children(pid))


def watch(client: Hexapod, pid: int, seconds: float, during=None, browser_pids=()) -> dict:
    """Over `seconds` (calling `during()` meanwhile, if given): CPU shares of the control
    process, its children and the browser's processes, the cycles run a second of wall time
    and the control process's CPU a cycle (s: what a loaded machine does not change), and the
    server's cycle timing at the end."""
    cycles = client.status()["timing"]["cycles"]
    start, began = server_cpu(pid), time.monotonic()
    browser_start = sum(cpu_seconds(browser_pid) or 0.0 for browser_pid in browser_pids)
    if during is not None:
        during()
    time.sleep(max(0.0, seconds - (time.monotonic() - began)))
    end, wall = server_cpu(pid), time.monotonic() - began
    browser_end = sum(cpu_seconds(browser_pid) or 0.0 for browser_pid in browser_pids)
    status = client.status()
    cycles = status["timing"]["cycles"] - cycles
    return {
        "control_cpu": (end[0] - start[0]) / wall,
        "children_cpu": (end[1] - start[1]) / wall,
        "browser_cpu": (browser_end - browser_start) / wall,
        "cycles_hz": cycles / wall,
        "control_cpu_per_cycle": (end[0] - start[0]) / max(cycles, 1),
        **status["timing"],
        "loop_hz": status["rates"]["loop"],
        "state": status["state"],
        "reason": status["reason"],
    }


def latencies(record: Path, calls: list[float]) -> list[float]:
    """For each call (monotonic s): from the call to the first step after it, on any node,
    where an ENABLED node's setpoint starts to change (s). The nodes' bus time is the host's
    clock modulo the frames' 4.096 s, unwrapped from their first SYNC, so the delay is taken
    modulo 4.096 s: the nearest onset at least a lead (less two cycles) after the call, if
    within MATCH_WITHIN beyond it (no point is planned sooner than a lead ahead, and moves a
    few seconds apart would otherwise alias into each other's wrap)."""
    data = np.load(record)
    bus, setpoint = (
        np.fmax.reduce(data["bus_time"], axis=1),
        data["setpoint"],
    )  # NaN before a node's first SYNC
    enabled = np.all(data["state"] == int(NodeState.ENABLED), axis=1)
    moving = np.concatenate(([False], np.any(np.abs(np.diff(setpoint, axis=0)) > 1e-9, axis=1)))
    onsets = bus[moving & ~np.concatenate(([False], moving[:-1])) & enabled]
    found = []
    for t0 in calls:
        delays = np.mod(onsets - t0, WIRE_WRAP)
        delays = delays[(delays >= LEAD - 2 * CONTROL_PERIOD) & (delays < LEAD + MATCH_WITHIN)]
        if delays.size:
            found.append(float(delays.min()))
    return found


def moves(client: Hexapod, count: int, faults: list[str], accepted: list[float]) -> list[float]:
    """`count` small moves, each from rest, alternating +-5 mm in x; the monotonic time of
    each call that ran to its end, and in `accepted` how long each call took to be planned,
    checked and queued (s). A fault (a machine too loaded for the lead) is noted in
    `faults`, the server enabled again and the next move tried."""
    calls = []
    for k in range(count):
        started = time.monotonic()
        try:
            client.move({"x": 0.005 if k % 2 == 0 else 0.0})
            accepted.append(time.monotonic() - started)
            client.wait(timeout=30)
            calls.append(started)
        except JobError as exc:
            faults.append(str(exc))
            recover(client)
        time.sleep(0.2)
    return calls


def recover(client: Hexapod) -> None:
    """Enable the server again after a fault (a few tries: a lost node may take a moment)."""
    for _ in range(5):
        try:
            client.enable()
            client.wait(timeout=30)
            return
        except JobError:
            time.sleep(1.0)


def processes_using(directory: Path) -> list[int]:
    """The processes whose command line names `directory` (a browser's profile: chromium's)."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and str(directory).encode() in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


@contextlib.contextmanager
def browser(url: str, directory: Path):
    """The dashboard open in headless chromium; yields the page (None without chromium)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        yield None
        return
    if not shutil.which("chromium"):
        yield None
        return
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(directory / "profile"), executable_path=CHROMIUM, headless=True, args=BROWSER_ARGS
        )
        page = context.new_page()
        page.goto(url)
        page.wait_for_function("window.dashboard.updates > 0", timeout=60_000)
        try:
            yield page
        finally:
            context.close()


def simulated_dashboard(directory: Path) -> dict | None:
    """`serve --sim` (lockstep, paced to wall time, in-process cameras): the dashboard's
    status updates and camera pictures per second in the browser, and the server's CPU
    without and with it open; None without chromium or playwright."""
    with served(directory) as server:
        server.client.wait(timeout=60)
        pid = server.process.pid
        idle = watch(server.client, pid, PHASE)
        info = json.loads(server.server_file.read_text())
        with browser(f"{info['url']}#token={info['token']}", directory) as page:
            if page is None:
                return None
            seen = page.evaluate("[window.dashboard.updates, window.dashboard.pictures]")
            shown = watch(server.client, pid, PHASE, browser_pids=processes_using(directory / "profile"))
            now = page.evaluate("[window.dashboard.updates, window.dashboard.pictures]")
    return {
        "idle": idle,
        "shown": shown,
        "updates": (now[0] - seen[0]) / PHASE,
        "pictures": (now[1] - seen[1]) / PHASE,
    }


def planning_seconds() -> tuple[float, float]:
    """(duration s, best mean s per call) of planning and checking a 50 mm move in the web
    process's Planner (reach with the cameras' views, check_motion at 200 Hz)."""
    from host.geometry import load_geometry
    from host.serve.planner import Planner
    from host.vision.cameras import load_cameras

    planner = Planner(load_geometry(GEOMETRY), load_cameras(CAMERAS))
    goal = np.array([0.05, 0, 0, 0, 0, 0])
    return planner.plan(np.zeros(6), goal).duration, per_call_seconds(
        lambda: planner.plan(np.zeros(6), goal), 20
    )


def recheck_steps() -> tuple[np.ndarray, int]:
    """The control process's re-check of the same move (host.serve.controller): the time of
    each step of RECHECK_CHUNK setpoints (s, over 20 re-checks) and the cycles one re-check
    takes at RECHECK_BUDGET s a cycle (the longest of the 20)."""
    from host.geometry import load_geometry
    from host.reach import Reachability
    from host.serve.controller import RECHECK_BUDGET, RECHECK_CHUNK
    from host.trajectory import motion_checks, point_to_point
    from host.vision.cameras import load_cameras

    model = Reachability(load_geometry(GEOMETRY), cameras=load_cameras(CAMERAS))
    move = point_to_point(np.zeros(6), [0.05, 0, 0, 0, 0, 0])
    steps, cycles = [], 0
    for _ in range(20):
        spent, used = 0.0, 1
        for _ in _timed(motion_checks(model, move, chunk=RECHECK_CHUNK), steps):
            spent += steps[-1]
            if spent >= RECHECK_BUDGET:  # the controller's budget is spent: the next cycle goes on
                spent, used = 0.0, used + 1
        cycles = max(cycles, used)
    return np.array(steps), cycles


def _timed(steps, times: list):
    """Advance a generator, appending the time each step took (s) to `times`."""
    while True:
        started = time.perf_counter()
        try:
            next(steps)
        except StopIteration:
            return
        times.append(time.perf_counter() - started)
        yield


def run(quick: bool = False) -> None:
    import tempfile

    duration, planning = planning_seconds()
    print(
        f"planning and checking a {duration:.2f} s move (reach, views, check_motion): {planning * 1e3:.2f} ms"
    )
    steps, cycles = recheck_steps()
    print(
        f"its re-check in the control process: a step p50 {np.percentile(steps, 50) * 1e3:.2f} ms, "
        f"p99 {np.percentile(steps, 99) * 1e3:.2f} ms, max {steps.max() * 1e3:.2f} ms; {cycles} cycles at most"
    )
    count = 6 if quick else 20
    with tempfile.TemporaryDirectory(prefix="bench-serve-") as scratch, Bench(Path(scratch)) as bench:
        directory = Path(scratch)
        record = directory / "steps.npz"
        with served_on_bench(bench, *OPEN_LOOP, record=record) as (host, firmware, client, server_file):
            faults: list[str] = []
            recover(client)
            rows = [("no client", watch(client, host.pid, PHASE))]
            calls, accepted = [], []
            rows.append(
                (
                    "a client moving it",
                    watch(
                        client, host.pid, PHASE, lambda: calls.extend(moves(client, count, faults, accepted))
                    ),
                )
            )
            info = json.loads(server_file.read_text())
            with browser(f"{info['url']}#token={info['token']}", directory) as page:
                if page is not None:
                    seen = page.evaluate("window.dashboard.updates")
                    rows.append(("dashboard open", watch(client, host.pid, PHASE)))
                    dashboard_hz = (page.evaluate("window.dashboard.updates") - seen) / PHASE
            client.stop(shutdown=True)
            host.wait(30)
            firmware.stop()
        delays = np.array(latencies(record, calls)) * 1e3
    print(f"serve on the real-time bench, open loop ({load_average()} at the end)")
    if delays.size:
        over = delays - LEAD * 1e3
        print_table(
            f"command-to-motion latency (client call -> first changed setpoint a node applies; lead {LEAD * 1e3:.0f} ms)",
            (
                "moves matched",
                "p50 ms",
                "p99 ms",
                "max ms",
                "beyond the lead p50 ms",
                "p99 ms",
                "goal p99 ms",
            ),
            [
                (
                    f"{delays.size} of {len(calls)}",
                    f"{np.percentile(delays, 50):.1f}",
                    f"{np.percentile(delays, 99):.1f}",
                    f"{delays.max():.1f}",
                    f"{np.percentile(over, 50):.1f}",
                    f"{np.percentile(over, 99):.1f}",
                    "50",
                )
            ],
        )
    else:
        print("command-to-motion latency: no move found in the nodes' record")
    if accepted:
        took = np.array(accepted) * 1e3
        print(
            f"move call (plan, reach and motion checks, queued in the control process): p50 "
            f"{np.percentile(took, 50):.1f} ms, p99 {np.percentile(took, 99):.1f} ms over {took.size}"
        )
    print_table(
        "200 Hz loop and server CPU (share of one core)",
        ("phase", "state", "loop Hz", "period p50 ms", "p99 ms", "max ms", "control CPU", "web+vision CPU"),
        [
            (
                name,
                r["state"],
                f"{r['loop_hz']:.1f}",
                f"{r['period_ms_p50']:.2f}",
                f"{r['period_ms_p99']:.2f}",
                f"{r['period_ms_max']:.1f}",
                f"{r['control_cpu']:.0%}",
                f"{r['children_cpu']:.0%}",
            )
            for name, r in rows
        ],
    )
    for name, r in rows:
        if r["reason"]:
            print(f"{name}: {r['reason']}")
    for fault in faults:
        print(f"a move ended in a fault (the server was enabled again): {fault}")
    if len(rows) == 3:
        print(f"dashboard: {dashboard_hz:.1f} status updates/s in the browser")
    else:
        print("dashboard: not measured (no chromium or playwright)")
    report_simulated_dashboard()


def report_simulated_dashboard() -> None:
    """Print simulated_dashboard's table (or why there is none): `python -c "from
    benchmarks.bench_serve import report_simulated_dashboard as r; r()"` runs it alone."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="bench-serve-sim-") as scratch:
        sim = simulated_dashboard(Path(scratch))
    if sim is None:
        print("dashboard on serve --sim: not measured (no chromium or playwright)")
        return
    print_table(
        f"serve --sim with the dashboard (lockstep paced to wall time; CPU: share of one core; {load_average()})",
        (
            "browser",
            "cycles/s",
            "control CPU",
            "control ms/cycle",
            "web CPU",
            "browser CPU",
            "status updates/s",
            "pictures/s",
        ),
        [
            (
                name,
                f"{phase['cycles_hz']:.1f}",
                f"{phase['control_cpu']:.0%}",
                f"{phase['control_cpu_per_cycle'] * 1e3:.2f}",
                f"{phase['children_cpu']:.0%}",
                f"{phase['browser_cpu']:.0%}" if shown else "",
                f"{sim['updates']:.1f}" if shown else "",
                f"{sim['pictures']:.1f}" if shown else "",
            )
            for name, phase, shown in (("closed", sim["idle"], False), ("open", sim["shown"], True))
        ],
    )
