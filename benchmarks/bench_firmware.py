"""firmware_sim speed: lockstep real-time factor with six nodes, per-frame and per-step costs,
and how many nodes a real-time (1 kHz) process sustains on one core.

Reference: six nodes in lockstep >= 20x real time on one core, i.e. about
120 000 node steps per wall second including frame handling.
"""

from __future__ import annotations

import logging
import math
import time

import can

from firmware_sim.benchhost import BenchHost, in_process
from firmware_sim.config import default_config
from firmware_sim.runtime import FirmwareRuntime
from protocol import Command, E2ESender, NodeState, default_codec
from protocol.busload import STATUS_DEADLINE
from protocol.frames import wire_time

GOAL_FACTOR = 20.0
PERIOD = 0.005  # s, the SYNC period
LEAD = 4  # SYNC periods a setpoint is sent ahead of its time
NODES = (1, 2, 3, 4, 5, 6)


class _NullBus:
    """Swallows what the firmware sends: measures the firmware alone."""

    channel_info = "null"

    def send(self, msg, timeout=None):
        pass


def _trajectory(k: int) -> tuple[float, float]:
    """Setpoint k SYNC periods into the move: a 50 mm sine of 10 s period (up to 31 mm/s): (m, m/s)."""
    w = 2 * math.pi / 10.0
    return 0.05 * math.sin(w * k * PERIOD), 0.05 * w * math.cos(w * k * PERIOD)


def _host_frames(sender: E2ESender, first: int, cycles: int, nodes=NODES) -> list[list[can.Message]]:
    """Host traffic of SYNCs first .. first + cycles - 1 (bus time k x 5 ms): heartbeat every
    100 ms, per node the setpoint LEAD periods ahead (the move starting at SYNC `first`), SYNC."""
    version = sender.codec.version
    out = []
    for k in range(first, first + cycles):
        frames = [sender.encode("host_heartbeat", None, version=version)] if k % 20 == 0 else []
        position, velocity = _trajectory(k - first)
        at = wire_time((k + LEAD) * PERIOD)
        frames += [sender.encode("setpoint", n, time=at, position=position, velocity=velocity) for n in nodes]
        frames.append(sender.encode("sync", None, time=wire_time(k * PERIOD)))
        out.append(frames)
    return out


def _enabled_runtime(nodes=NODES) -> tuple[FirmwareRuntime, E2ESender, int]:
    """A lockstep runtime on a null bus, its nodes booted and ENABLED by frames from a host
    sender; returns (runtime, the sender, the next SYNC's number)."""
    codec = default_codec()
    runtime = FirmwareRuntime(_NullBus(), node_ids=nodes)
    sender = E2ESender(codec)
    k = 0
    while any(node.sm.state is NodeState.BOOT for node in runtime.nodes.values()):
        if k % 20 == 0:
            runtime.on_message_received(sender.encode("host_heartbeat", None, version=codec.version))
        runtime.on_message_received(sender.encode("sync", None, time=wire_time(k * PERIOD)))
        k += 1
    for n in nodes:
        runtime.on_message_received(sender.encode("command", n, command=Command.ENABLE, sequence=n))
    return runtime, sender, k


def lockstep_firmware_only(cycles: int, repeats: int) -> tuple[float, float]:
    """Best (simulated s per wall s, node steps per wall s) feeding frames straight to the runtime."""
    best = 0.0
    for _ in range(repeats):
        runtime, sender, first = _enabled_runtime()
        frames = _host_frames(sender, first, cycles)
        handle = runtime.on_message_received
        started = time.perf_counter()
        for batch in frames:
            for msg in batch:
                handle(msg)
        wall = time.perf_counter() - started
        assert all(node.sm.state is NodeState.ENABLED for node in runtime.nodes.values())
        best = max(best, cycles * PERIOD / wall)
    return best, best * 1000 * len(NODES)


def lockstep_virtual_bus(cycles: int) -> float:
    """Simulated s per wall s with a bench host in the same process on python-can's virtual bus."""
    with in_process(NODES) as (runtime, host):
        host.bring_up()
        started = time.perf_counter()
        for k in range(cycles):
            position, velocity = _trajectory(k)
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
    for name, call in (("STATUS encode", node.send_status), ("SETPOINT decode", lambda: codec.decode(setpoint)),
                       ("SYNC decode", lambda: codec.decode(sync))):
        started = time.perf_counter()
        for _ in range(n):
            call()
        out[name] = (time.perf_counter() - started) / n * 1e6
    return out


def realtime_reply_latency(cycles: int) -> tuple[list[float], int]:
    """Seconds from sending SYNC to receiving the sixth STATUS (decoded), real-time clock,
    a bench host on the wall clock in-process on the virtual bus; and how many nodes ended in
    FAULT (a host thread that stalls past its lead runs the buffers dry)."""
    latencies = []
    with in_process(NODES, clock="realtime") as (runtime, in_process_host):
        host = BenchHost(in_process_host.bus, NODES, realtime=True, lead=20)
        host.bring_up()
        origin = host.now()
        for _ in range(cycles):
            position, velocity = _trajectory(round((host.now() - origin) / PERIOD))
            started = time.perf_counter()
            host.cycle(positions=position, velocities=velocity)
            latencies.append(time.perf_counter() - started)
            pause = PERIOD - (time.perf_counter() - started)
            if pause > 0:
                time.sleep(pause)
        faulted = sum(node.state is NodeState.FAULT for node in runtime.nodes.values())
    return sorted(latencies), faulted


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


def run(quick: bool) -> None:
    cycles = 400 if quick else 4000
    factor, steps = lockstep_firmware_only(cycles, 1 if quick else 5)
    bus_factor = lockstep_virtual_bus(cycles // 4 if quick else 1000)
    print("lockstep, six nodes (50 mm sine, up to 31 mm/s, on every leg; heartbeats; SETPOINT+SYNC+STATUS "
          "every 5 ms)")
    print(f"{'configuration':<52}{'x real time':>12}{'node steps/s':>14}{'goal':>8}")
    print(f"{'firmware alone (frames fed to the runtime)':<52}{factor:>12.1f}{steps:>14.0f}{GOAL_FACTOR:>8.0f}")
    print(f"{'+ bench host on python-can virtual bus, 2 threads':<52}{bus_factor:>12.1f}"
          f"{bus_factor * 6000:>14.0f}{'-':>8}")
    per = costs(2000 if quick else 20000)
    print("\ncost per call (us), one core")
    for name, us in per.items():
        print(f"  {name:<20}{us:>8.2f}")
    per_sync = 6 * (5 * per["node step"] + per["STATUS encode"] + per["SETPOINT decode"]) + per["SYNC decode"]
    print(f"  one 5 ms SYNC period, six nodes: {per_sync:.0f} us -> {PERIOD * 1e6 / per_sync:.1f}x real time "
          f"({per['STATUS encode'] * 6 / per_sync:.0%} of it STATUS encoding in protocol.codec)")
    node_cost = per["node step"] + (per["STATUS encode"] + per["SETPOINT decode"]) / 5
    print(f"\nreal time (1 kHz), one process: a node costs {node_cost:.1f} us per ms with its frames "
          f"-> about {1000 / node_cost:.0f} nodes per core at 100% load")
    quiet = logging.getLogger("firmware_sim")
    level, quiet.level = quiet.level, logging.ERROR
    try:
        latencies, faulted = realtime_reply_latency(100 if quick else 1000)
    finally:
        quiet.setLevel(level)
    print(f"six nodes, 200 Hz SETPOINT+SYNC from an in-process host: SYNC sent .. sixth STATUS decoded: "
          f"median {latencies[len(latencies) // 2] * 1e3:.2f} ms, 99% {latencies[int(len(latencies) * 0.99)] * 1e3:.2f}"
          f" ms, max {latencies[-1] * 1e3:.2f} ms (reply deadline {STATUS_DEADLINE * 1e3:g} ms, SPEC.md); "
          f"nodes faulted: {faulted}")
    print(f"{'nodes (6 per runtime)':<24}{'achieved rate':>16}{'overruns':>10}")
    for count in ((1, 4) if quick else (1, 2, 4, 8)):
        rate, overruns = realtime_sustained(count, 0.5 if quick else 2.0)
        print(f"{count * 6:<24}{rate:>15.1%}{overruns:>10}")
