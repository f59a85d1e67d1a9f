"""firmware_sim: the position loop's step and ramp figures in simulated time (harness/innerloop.py),
then its speed: lockstep real-time factor with six nodes, per-frame and per-step costs,
the CPU a real-time `firmware_sim` process uses (idle and following setpoints), its STATUS
reply time, and how many nodes a real-time (1 kHz) process sustains on one core; every figure
beside the baseline commit's, measured in the same run (benchmarks/baseline.py). Then the C
firmware (firmware/, built here with make): the differential test over 100 000 frames and
more, firmware_sim's CPU with --engine c beside --engine python (same run, alternating), the
target image's flash and RAM, and the worst-case 1 kHz step in Cortex-M4 instructions (QEMU).

Reference: six nodes in lockstep >= 20x real time on one core, i.e. about
120 000 node steps per wall second including frame handling; a real-time process of six nodes
<= 5 % of one core idle and <= 15 % following setpoints. The C firmware: 0 mismatches over
100 000 frames; --engine c at most half the CPU of --engine python; the worst-case step under
10 % of a 170 MHz Cortex-M4's 1 ms.
"""

from __future__ import annotations

import logging
import math
import os
import re
import tempfile
import time
from pathlib import Path

import can

from benchmarks.baseline import BASELINE, measure, print_comparison, side_by_side
from benchmarks.timing import print_table
from firmware_sim.benchhost import BenchHost, in_process
from firmware_sim.config import default_config
from firmware_sim.runtime import FirmwareRuntime
from harness.innerloop import ACTUATORS, GOAL, KAFF, ramp_errors, step_response
from harness.processes import make_firmware, remote_server, start_module
from protocol import Command, E2ESender, NodeState, default_codec
from protocol.busload import STATUS_DEADLINE
from protocol.frames import wire_time
from stewart_common.canbus import prepare_realtime

GOAL_FACTOR = 20.0
PERIOD = 0.005  # s, the SYNC period
LEAD = 4  # SYNC periods a setpoint is sent ahead of its time
NODES = (1, 2, 3, 4, 5, 6)


class _NullBus:
    """Swallows what the firmware sends: measures the firmware alone."""

    channel_info = "null"

    def send(self, msg, timeout=None):
        pass


def _trajectory(t: float) -> tuple[float, float]:
    """Setpoint t seconds into the move: a 50 mm sine of 10 s period (up to 31 mm/s): (m, m/s)."""
    w = 2 * math.pi / 10.0
    return 0.05 * math.sin(w * t), 0.05 * w * math.cos(w * t)


def _host_frames(sender: E2ESender, first: int, cycles: int, nodes=NODES) -> list[list[can.Message]]:
    """Host traffic of SYNCs first .. first + cycles - 1 (bus time k x 5 ms): heartbeat every
    100 ms, per node the setpoint LEAD periods ahead (the move starting at SYNC `first`), SYNC."""
    version = sender.codec.version
    out = []
    for k in range(first, first + cycles):
        frames = [sender.encode("host_heartbeat", None, version=version)] if k % 20 == 0 else []
        position, velocity = _trajectory((k - first) * PERIOD)
        at = wire_time((k + LEAD) * PERIOD)
        frames += [sender.encode("setpoint", n, time=at, position=position, velocity=velocity) for n in nodes]
        frames.append(sender.encode("sync", None, time=wire_time(k * PERIOD)))
        out.append(frames)
    return out


def _enabled_runtime(nodes=NODES, engine: str = "python") -> tuple[FirmwareRuntime, E2ESender, int]:
    """A lockstep runtime on a null bus (its nodes' logic run by `engine`), its nodes booted and
    ENABLED by frames from a host sender; returns (runtime, the sender, the next SYNC's number)."""
    codec = default_codec()
    options = {} if engine == "python" else {"engine": engine}  # older trees have no engine
    runtime = FirmwareRuntime(_NullBus(), node_ids=nodes, **options)
    sender = E2ESender(codec)
    k = 0
    while any(node.state is NodeState.BOOT for node in runtime.nodes.values()):
        if k % 20 == 0:
            runtime.on_message_received(sender.encode("host_heartbeat", None, version=codec.version))
        runtime.on_message_received(sender.encode("sync", None, time=wire_time(k * PERIOD)))
        k += 1
    for n in nodes:
        runtime.on_message_received(sender.encode("command", n, command=Command.ENABLE, sequence=n))
    return runtime, sender, k


def lockstep_firmware_only(cycles: int, repeats: int, engine: str = "python") -> tuple[float, float]:
    """Best (simulated s per wall s, node steps per wall s) feeding frames straight to the runtime."""
    best = 0.0
    for _ in range(repeats):
        runtime, sender, first = _enabled_runtime(engine=engine)
        frames = _host_frames(sender, first, cycles)
        handle = runtime.on_message_received
        started = time.perf_counter()
        for batch in frames:
            for msg in batch:
                handle(msg)
        wall = time.perf_counter() - started
        assert all(node.state is NodeState.ENABLED for node in runtime.nodes.values())
        best = max(best, cycles * PERIOD / wall)
    return best, best * 1000 * len(NODES)


def lockstep_virtual_bus(cycles: int) -> float:
    """Simulated s per wall s with a bench host in the same process on python-can's virtual bus."""
    with in_process(NODES) as (runtime, host):
        host.bring_up()
        started = time.perf_counter()
        for k in range(cycles):
            position, velocity = _trajectory(k * PERIOD)
            host.cycle(positions=position, velocities=velocity)
        wall = time.perf_counter() - started
        assert all(node.sm.state is NodeState.ENABLED for node in runtime.nodes.values())
    return cycles * PERIOD / wall


def costs(n: int) -> dict[str, float]:
    """Microseconds per node step (ENABLED, following the sine), STATUS encode, SETPOINT
    decode, SYNC decode."""
    runtime, sender, first = _enabled_runtime((1,))
    node = runtime.nodes[1]
    stepping = 0.0
    for batch in _host_frames(sender, first, n // 5, (1,)):
        *frames, sync = batch
        for msg in frames:
            runtime.on_message_received(msg)
        node.handle(sync, "sync")  # the node's share of a SYNC, without the runtime's steps
        started = time.perf_counter()
        for _ in range(5):
            node.step()
        stepping += time.perf_counter() - started
    assert node.sm.state is NodeState.ENABLED, node.sm.faults
    codec = default_codec()
    setpoint = sender.encode("setpoint", 1, time=0, position=0.0, velocity=0.0)
    sync = sender.encode("sync", None, time=1)
    out = {"node step": stepping / (n // 5 * 5) * 1e6}
    for name, call in (
        ("STATUS encode", node.send_status),
        ("SETPOINT decode", lambda: codec.decode(setpoint)),
        ("SYNC decode", lambda: codec.decode(sync)),
    ):
        started = time.perf_counter()
        for _ in range(n):
            call()
        out[name] = (time.perf_counter() - started) / n * 1e6
    return out


def _paced(cycles: int):
    """Yield 0 .. cycles - 1, each at the next SYNC period's start on the wall clock (the
    periods missed while late are skipped, not made up in a burst)."""
    started = time.monotonic()
    for k in range(cycles):
        yield k
        elapsed = time.monotonic() - started
        time.sleep((math.floor(elapsed / PERIOD) + 1) * PERIOD - elapsed)


def realtime_reply_latency(cycles: int) -> tuple[list[float], int]:
    """Seconds from sending SYNC to receiving the sixth STATUS (decoded), real-time clock,
    a bench host on the wall clock in-process on the virtual bus (setpoints sent before the
    SYNC, 100 ms ahead); and how many nodes ended in FAULT (a host thread that stalls past its
    lead runs the buffers dry)."""
    latencies = []
    with in_process(NODES, clock="realtime") as (runtime, in_process_host):
        host = BenchHost(in_process_host.bus, NODES, realtime=True, lead=20)
        host.bring_up()
        origin = host.now() + host.lead * PERIOD  # the move starts at the first point
        for k in _paced(cycles):
            at = host.now() + host.lead * PERIOD
            position, velocity = _trajectory(at - origin)
            for node in NODES:
                host.setpoint(node, at, position, velocity)
            if k % host.heartbeat_every == 0:
                host.host_heartbeat()
            started = time.perf_counter()
            host.cycle(heartbeat=False)
            latencies.append(time.perf_counter() - started)
        faulted = sum(node.state is NodeState.FAULT for node in runtime.nodes.values())
    return sorted(latencies), faulted


def _cpu_seconds(pid: int) -> float:
    """CPU time (user + system, all threads) a process has used so far (s), from /proc."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
        fields = stat.read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _cpu_percent(pid: int, during) -> float:
    """% of one core that process `pid` uses while `during()` runs."""
    cpu, wall = _cpu_seconds(pid), time.monotonic()
    during()
    return 100 * (_cpu_seconds(pid) - cpu) / (time.monotonic() - wall)


def realtime_cpu(seconds: float, engine: str = "python") -> dict[str, float]:
    """CPU of a real-time `firmware_sim` process with six nodes on a python-can-remote server on
    127.0.0.1, in % of one core: `idle` (nodes DISABLED, no host traffic) for `seconds`, then
    `enabled` following the sine from a bench host at 200 Hz (200 ms ahead) for `seconds`;
    `still_enabled`, the nodes ENABLED at the end. The host runs as stewart-host does, with
    real-time scheduling where allowed (it is this benchmark's subprocess). `engine`: its
    --engine (the C one's library from $STEWART_LINK_LIBRARY)."""
    prepare_realtime()
    with remote_server() as url:
        engine_option = () if engine == "python" else ("--engine", engine)  # older trees have no --engine
        process = start_module("firmware_sim", "--interface", "remote", "--can", url, *engine_option)
        try:
            for line in process.stderr:  # until it is on the bus
                if "firmware_sim: nodes" in line:
                    break
            time.sleep(1.0)  # the nodes boot (130 ms)
            idle = _cpu_percent(process.pid, lambda: time.sleep(seconds))
            bus = can.Bus(interface="remote", channel=url)
            try:
                host = BenchHost(bus, NODES, realtime=True, lead=40)
                host.wait_ready()
                host.bring_up()
                origin = host.now() + host.lead * PERIOD  # the move starts at the first point

                def follow(cycles: int) -> None:
                    for _ in _paced(cycles):
                        position, velocity = _trajectory(host.now() + host.lead * PERIOD - origin)
                        host.cycle(positions=position, velocities=velocity)

                follow(200)  # 1 s to settle
                enabled = _cpu_percent(process.pid, lambda: follow(round(seconds / PERIOD)))
                still = sum(f.signals["state"] is NodeState.ENABLED for f in host.cycle().values())
            finally:
                bus.shutdown()
        finally:
            process.terminate()
            process.communicate(timeout=20)
    return {"idle": idle, "enabled": enabled, "still_enabled": still}


def realtime_sustained(runtimes: int, seconds: float) -> tuple[float, int]:
    """Run `runtimes` x 6 nodes on the wall clock (no bus traffic): achieved step rate / 1 kHz, overruns."""
    config = default_config()
    buses = [can.Bus(interface="virtual", channel=f"bench-realtime-{runtimes}-{i}") for i in range(runtimes)]
    group = [FirmwareRuntime(bus, clock="realtime", config=config) for bus in buses]
    try:
        started = time.monotonic()
        for runtime in group:
            runtime.start()
        time.sleep(seconds)
        elapsed = time.monotonic() - started
        for runtime in group:
            runtime.stop()
    finally:
        for bus in buses:
            bus.shutdown()
    ticks = min(node.tick for runtime in group for node in runtime.nodes.values())
    return ticks / (elapsed * 1000), sum(runtime.overruns for runtime in group)


def _per_sync(per: dict[str, float]) -> float:
    """us of one 5 ms SYNC period of six nodes, from the per-call costs."""
    return 6 * (5 * per["node step"] + per["STATUS encode"] + per["SETPOINT decode"]) + per["SYNC decode"]


def inner_loop() -> None:
    """The position loop's figures per actuator, in simulated time (the same whatever the load)."""
    responses = {actuator: step_response(actuator) for actuator in ACTUATORS}
    ramps = {actuator: ramp_errors(actuator) for actuator in ACTUATORS}

    def row(name, value, unit, goal):
        return (name, *(f"{value(a):.3g} {unit}" for a in ACTUATORS), goal)

    print_table(
        "position loop, one node, defaults, SYNC every 5 ms, simulated time (kaff = the actuator's lag: "
        + ", ".join(f"{a} {KAFF[a]:g} s" for a in ACTUATORS)
        + ")",
        ("figure", *ACTUATORS, "tests' bound"),
        [
            row("1 mm step: rise time 10-90 %", lambda a: responses[a].rise * 1e3, "ms", "<= 40 ms"),
            row("1 mm step: overshoot", lambda a: responses[a].overshoot * 100, "%", "<= 5 %"),
            row(
                "1 mm step: steady-state error (last 0.1 s)",
                lambda a: responses[a].steady * 1e6,
                "µm",
                "<= 2 µm",
            ),
            row("30 mm/s ramp: following error, settled", lambda a: ramps[a].settled * 1e6, "µm", ""),
            row(
                "30 mm/s ramp: max error from 50 ms after an instant start",
                lambda a: ramps[a].from_50ms * 1e6,
                "µm",
                f"<= {GOAL * 1e6:g} µm",
            ),
            row(
                f"instant 0 -> 30 mm/s: error above {GOAL * 1e6:g} µm for",
                lambda a: ramps[a].above_goal * 1e3,
                "ms",
                "<= 50 ms",
            ),
            row(
                "30 mm/s from rest at 0.5 m/s²: max error",
                lambda a: ramps[a].smooth_start * 1e6,
                "µm",
                f"<= {GOAL * 1e6:g} µm",
            ),
        ],
    )
    print()


def run(quick: bool) -> None:
    inner_loop()
    cycles, rounds = (400, 1) if quick else (2000, 3)
    now, then = side_by_side(lockstep_firmware_only, cycles, rounds, rounds=rounds)
    bus_now, bus_then = side_by_side(lockstep_virtual_bus, cycles // 4 if quick else 1000, rounds=rounds)
    factor, base_factor = max(f for f, _ in now), max(f for f, _ in then)
    print(
        "lockstep, six nodes (50 mm sine, up to 31 mm/s, on every leg; heartbeats; SETPOINT+SYNC+STATUS "
        f"every 5 ms); best of {rounds * rounds} alone, of {rounds} with the bus; goal {GOAL_FACTOR:g}x real time"
    )
    print_comparison(
        "lockstep",
        [
            ("firmware alone (frames fed to the runtime), x real time", base_factor, factor, ".1f"),
            ("  node steps per wall second", base_factor * 6000, factor * 6000, ".0f"),
            ("+ bench host on python-can virtual bus, x real time", max(bus_then), max(bus_now), ".1f"),
        ],
    )
    per_now, per_then = side_by_side(costs, 2000 if quick else 20000, rounds=rounds)
    per = {name: min(r[name] for r in per_now) for name in per_now[0]}
    base = {name: min(r[name] for r in per_then) for name in per_then[0]}
    print()
    print_comparison(
        "cost per call (us), best of each",
        [(name, base[name], per[name], ".2f") for name in per]
        + [("one 5 ms SYNC period, six nodes (us)", _per_sync(base), _per_sync(per), ".0f")],
    )
    print(
        f"  now: {PERIOD * 1e6 / _per_sync(per):.1f}x real time from the costs, "
        f"{per['STATUS encode'] * 6 / _per_sync(per):.0%} of it STATUS encoding in protocol.codec"
    )
    node_cost = per["node step"] + (per["STATUS encode"] + per["SETPOINT decode"]) / 5
    print(
        f"  real time (1 kHz), one process: a node costs {node_cost:.1f} us per ms with its frames "
        f"-> about {1000 / node_cost:.0f} nodes per core at 100% load"
    )
    seconds, rounds = (2.0, 1) if quick else (10.0, 2)
    cpu_now, cpu_then = side_by_side(realtime_cpu, seconds, rounds=rounds)
    cpu, base_cpu = _least_cpu(cpu_now), _least_cpu(cpu_then)
    print()
    print_comparison(
        f"firmware_sim process, six nodes in real time on a python-can-remote bus, % of one core "
        f"over {seconds:g} s, least of {rounds} (goals: idle <= 5 %, enabled <= 15 %)",
        [
            ("idle: DISABLED, no host traffic", base_cpu["idle"], cpu["idle"], ".1f"),
            ("enabled: following setpoints, 200 Hz SYNC", base_cpu["enabled"], cpu["enabled"], ".1f"),
        ],
    )
    print(
        f"  runs whose six nodes stayed ENABLED (the others' enabled figure is left out): "
        f"{sum(r['still_enabled'] == 6 for r in cpu_now)} of {rounds} (baseline "
        f"{sum(r['still_enabled'] == 6 for r in cpu_then)} of {rounds})"
    )
    (latency, faulted), (base_latency, base_faulted) = (
        measure(realtime_reply_latency, 100 if quick else 1000, commit=commit) for commit in (None, BASELINE)
    )
    print()
    print_comparison(
        "six nodes in real time, 200 Hz SETPOINT+SYNC from an in-process host: SYNC sent .. sixth "
        f"STATUS decoded, ms (reply deadline {STATUS_DEADLINE * 1e3:g} ms, SPEC.md)",
        [
            (name, _quantile(base_latency, q) * 1e3, _quantile(latency, q) * 1e3, ".2f")
            for name, q in (("median", 0.5), ("99 %", 0.99), ("max", 1.0))
        ],
    )
    print(f"  nodes faulted: {faulted} (baseline {base_faulted})")
    rows = []
    for count in (1, 4) if quick else (1, 2, 4, 8):
        (rate, overruns), (base_rate, base_overruns) = (
            measure(realtime_sustained, count, 0.5 if quick else 2.0, commit=commit)
            for commit in (None, BASELINE)
        )
        rows += [
            (
                f"{count * 6} nodes ({count} runtimes): achieved step rate, %",
                100 * base_rate,
                100 * rate,
                ".1f",
            ),
            ("  overruns", base_overruns, overruns, ".0f"),
        ]
    print()
    print_comparison("real-time runtimes in one process, no bus traffic", rows)
    _c_firmware(quick)


def _least_cpu(runs: list[dict[str, float]]) -> dict[str, float]:
    """The least idle and enabled CPU of `realtime_cpu` runs, enabled only from runs whose
    nodes stayed ENABLED (NaN if none did: a host stall ran their buffers dry)."""
    enabled = [r["enabled"] for r in runs if r["still_enabled"] == len(NODES)]
    return {"idle": min(r["idle"] for r in runs), "enabled": min(enabled, default=math.nan)}


def _quantile(ordered: list[float], q: float) -> float:
    return ordered[min(len(ordered) - 1, int(len(ordered) * q))]


CLOCK_HZ = 170e6  # the target's clock: an STM32G474 at 170 MHz
BUDGET = 0.1  # of the 1 ms control period, the goal for the worst-case step


def differential(frames: int, build: str) -> dict:
    """Seeded streams (harness.differential, seeds from 10 000) played on the reference and on
    the C node until `frames` frames: per build ("double" exact, "float32" within its
    tolerances) the frames, steps and frames sent, the streams with a mismatch, the largest
    drive command difference."""
    from firmware_sim.cengine import LIBRARY, CEngine  # this module runs on older trees too (baseline.py)
    from harness.differential import (
        FLOAT32_DRIVE,
        FLOAT32_FRAMES,
        RandomChoices,
        Stream,
        compare,
        frames_within,
    )

    logging.getLogger("firmware_sim").setLevel(logging.ERROR)
    out = {}
    for name, library, options in (
        ("double", LIBRARY, {}),
        (
            "float32",
            LIBRARY.replace(".so", "_f32.so"),
            {"drive_tolerance": FLOAT32_DRIVE, "frames_equal": frames_within(FLOAT32_FRAMES)},
        ),
    ):
        engine = CEngine(Path(build) / "host" / library)
        figures = {"frames": 0, "steps": 0, "sent": 0, "streams": 0, "mismatching": 0, "drive": 0.0}
        while figures["frames"] < frames:
            result = compare(
                Stream(RandomChoices(10_000 + figures["streams"]), periods=300), engine, **options
            )
            figures["streams"] += 1
            figures["frames"] += result.frames
            figures["steps"] += result.steps
            figures["sent"] += result.sent
            figures["mismatching"] += bool(result.mismatches)
            figures["drive"] = max(figures["drive"], result.drive_error)
        out[name] = figures
    return out


def target(build: str) -> dict:
    """`make target` and `make qemu-check` into `build`: flash and RAM of the STM32G4 image, the
    check's events and mismatches, and its instruction counts (worst-case millisecond, dearest
    step, dearest frame)."""
    size = make_firmware(Path(build), "target").stdout
    check = make_firmware(Path(build), "qemu-check").stdout
    flash, ram = map(int, re.search(r"flash (\d+) bytes, RAM (\d+) bytes", size).groups())
    events, streams, mismatching = map(
        int, re.search(r"qemu-check: (\d+) events of (\d+) streams, (\d+) mismatching", check).groups()
    )
    worst, step, frame = map(
        int,
        re.search(r"worst-case millisecond (\d+), dearest step (\d+), dearest frame (\d+)", check).groups(),
    )
    return {
        "flash": flash,
        "ram": ram,
        "events": events,
        "streams": streams,
        "mismatching": mismatching,
        "worst": worst,
        "step": step,
        "frame": frame,
    }


def _c_firmware(quick: bool) -> None:
    """The C firmware's figures (module docstring), built into a temporary directory."""
    from firmware_sim.cengine import LIBRARY, LIBRARY_VARIABLE

    build = tempfile.mkdtemp(prefix="bench-firmware-")
    make_firmware(Path(build))
    os.environ[LIBRARY_VARIABLE] = str(Path(build) / "host" / LIBRARY)  # for firmware_sim --engine c
    frames = 20_000 if quick else 100_000
    started = time.perf_counter()
    found = differential(frames, build)
    print(
        f"\nC firmware: differential test (harness.differential, seeded streams of 300 SYNC periods, "
        f"{time.perf_counter() - started:.0f} s)"
    )
    for name, f in found.items():
        print(
            f"  {name:7s} build: {f['frames']} frames and {f['steps']} steps in {f['streams']} streams, "
            f"{f['sent']} frames sent by the reference; streams mismatching: {f['mismatching']}; largest "
            f"drive difference {f['drive']:.2e}"
        )
    factors = {engine: [] for engine in ("python", "c")}
    for _ in range(1 if quick else 3):
        for engine, found in factors.items():
            found.append(lockstep_firmware_only(400 if quick else 2000, 3, engine)[0])
    python, c = max(factors["python"]), max(factors["c"])
    print(
        f"\nfirmware alone, six nodes in lockstep, frames fed to the runtime (best of {3 * len(factors['c'])}): "
        f"python {python:.1f}x real time, c {c:.1f}x: c takes {python / c:.2f} of python's time"
    )
    seconds, rounds = (2.0, 1) if quick else (10.0, 3)
    runs = {engine: [] for engine in ("python", "c")}
    for _ in range(rounds):
        for engine, found in runs.items():
            found.append(realtime_cpu(seconds, engine))
    least = {engine: _least_cpu(found) for engine, found in runs.items()}  # enabled: runs that stayed ENABLED
    print(
        f"\nfirmware_sim process, six nodes in real time on a python-can-remote bus, % of one core over "
        f"{seconds:g} s, least of {rounds}, engines alternating (goal: c at most half of python, enabled)"
    )
    for state in ("idle", "enabled"):
        python, c = least["python"][state], least["c"][state]
        print(f"  {state:8s} python {python:5.1f}  c {c:5.1f}  c/python {c / python:.2f}")
    print(
        "  runs whose six nodes stayed ENABLED: "
        + ", ".join(f"{e} {sum(r['still_enabled'] == 6 for r in runs[e])} of {rounds}" for e in runs)
    )
    t = target(build)
    worst = t["worst"] / CLOCK_HZ * 1e3  # ms at one instruction per cycle
    print(
        f"\ntarget (STM32G474, Cortex-M4F): flash {t['flash']} bytes, RAM {t['ram']} bytes without the stack; "
        f"qemu-check: {t['events']} events of {t['streams']} streams, {t['mismatching']} mismatching"
    )
    print(
        f"  worst-case 1 kHz step (SYNC + SETPOINT replacing a full buffer + the step with every protection and "
        f"a DIAGNOSTIC): {t['worst']} instructions (QEMU -icount, +-40 per call) = {worst:.1%} of 1 ms at "
        f"170 MHz at one cycle per instruction, {2 * worst:.1%} at two (goal {BUDGET:.0%})"
    )
    print(
        f"  dearest step of the vectors {t['step']} instructions; dearest frame {t['frame']} (REBOOT: power-on)"
    )
