"""Soak in lockstep: the host's LinkManager and ClosedLoop (open loop, no vision) driving six
firmware_sim nodes for many control cycles while random faults are injected and cleared.

After every stop the host clears the latched faults and re-enables the legs, as an operator
would. Counted: cycles, faults injected, stops, telemetry rows written against rows expected
(one per loop iteration), unhandled exceptions (anything but the host's own JobError),
bad-CRC setpoints a node accepted, and the memory growth (RSS and traced Python heap).
The bus is `harness.direct.DirectBus`. `soak(cycles, seed)` is what
`python -m benchmarks reliability` runs for 1 000 000 cycles.
"""

from __future__ import annotations

import random
import time
import tracemalloc
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.direct import DirectRig
from harness.faults import CrcOracle, JammedLeg, Reorder
from host.geometry import load_geometry
from host.kinematics import forward_kinematics
from host.loop.closed_loop import ClosedLoop, LoopSettings
from host.loop.link import LinkManager
from host.packaged import paper_rig
from host.telemetry.csvlog import TelemetryCsv
from host.trajectory import concatenate, hold, lead_in, point_to_point
from protocol import NodeState
from stewart_common.errors import JobError

GEOMETRY = load_geometry(paper_rig())
SEGMENT = 4.0  # s of motion per loop run (800 cycles)
FAULTS = (
    "corruption",
    "frame_loss",
    "silent",
    "encoder",
    "reboot",
    "jam",
    "host_silent",
    "duplicates",
    "reorder",
    "adapter_gone",
    "estop",
)


@dataclass
class SoakReport:
    cycles: int = 0
    segments: int = 0
    faults_injected: dict = field(default_factory=dict)
    stops: int = 0
    stop_reasons: dict = field(default_factory=dict)
    telemetry_rows: int = 0
    telemetry_expected: int = 0
    unhandled: list = field(default_factory=list)
    first_seen: dict = field(default_factory=dict)  # stop reason -> (segment, fault injected)
    bad_crc_accepted: int = 0
    wall_time: float = 0.0
    rss_start: int = 0  # bytes, after the first segment (warm)
    rss_end: int = 0
    heap_start: int = 0  # bytes traced by tracemalloc
    heap_end: int = 0

    @property
    def rate(self) -> float:
        return self.cycles / self.wall_time if self.wall_time else 0.0


def _rss() -> int:
    """Resident set size of this process (bytes)."""
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * 4096


def _current_pose(manager: LinkManager) -> np.ndarray:
    lengths = GEOMETRY.leg_length_at_zero + np.array(manager.extensions())
    return forward_kinematics(GEOMETRY, lengths, np.zeros(6)).pose


def _segment_trajectory(rng: random.Random, start: np.ndarray):
    """From where the platform is to a random pose within ±20 mm / ±20 mrad, held a little."""
    goal = np.array(
        [rng.uniform(-0.02, 0.02) for _ in range(3)] + [rng.uniform(-0.02, 0.02) for _ in range(3)]
    )
    vmax, amax = np.full(6, 0.03), np.full(6, 0.2)
    move = point_to_point(goal, -goal, vmax, amax)
    return lead_in(start, concatenate(move, hold(-goal, max(0.1, SEGMENT - move.duration))))


class _Injector:
    """Injects one random fault at a random cycle of a segment and clears it some cycles later."""

    def __init__(self, rig: DirectRig, rng: random.Random) -> None:
        self.rig, self.rng = rig, rng
        self.kind = None
        self.node = None
        self.at = self.until = -1

    def plan(self, report: SoakReport, cycles: int) -> None:
        self.kind = self.rng.choice(FAULTS)
        self.node = self.rng.randint(1, 6)
        self.at = self.rng.randrange(10, cycles)
        self.until = self.at + self.rng.randrange(1, 60)
        report.faults_injected[self.kind] = report.faults_injected.get(self.kind, 0) + 1

    def tick(self, k: int) -> None:
        if k == self.at:
            self._inject()
        elif k == self.until:
            self.clear()

    def _inject(self) -> None:
        node = self.rig.firmware.nodes[self.node]
        kind, rng = self.kind, self.rng
        if kind == "corruption":
            node.inject_corruption(rng.choice((0.01, 0.1, 0.5)))
        elif kind == "frame_loss":
            node.inject_frame_loss(rng.choice((0.05, 0.3)))
        elif kind == "silent":
            node.inject_frame_loss(1.0)
        elif kind == "encoder":
            node.inject_encoder_fault()
        elif kind == "reboot":
            node.reboot()
        elif kind == "jam":
            node.leg = JammedLeg(node.leg)
        elif kind == "host_silent":
            self.rig.firmware.advance(rng.randrange(5, 100))  # the host stalls; the nodes' time goes on
        elif kind == "duplicates":
            self.rig.host_bus.filter = lambda msg: (msg, msg)
        elif kind == "reorder":
            self.rig.host_bus.filter = Reorder()
        elif kind == "adapter_gone":
            self.rig.host_bus.gone = True
        elif kind == "estop":
            self.rig.manager.emergency_stop()

    def clear(self) -> None:
        if self.kind is None:
            return
        node = self.rig.firmware.nodes[self.node]
        node.inject_corruption(0.0)
        node.inject_frame_loss(0.0)
        node.clear_encoder_fault()
        if isinstance(node.leg, JammedLeg):
            node.leg = node.leg.leg
        self.rig.host_bus.filter = None
        self.rig.host_bus.gone = False
        self.kind = None


def _recover(rig: DirectRig, attempts: int = 3) -> None:
    """After a stop: let the nodes finish stopping, clear the faults and re-enable, as an
    operator would; a cause still active (e.g. the E2E error window not yet empty) makes
    the node refuse, so wait 0.2 s and try again."""
    manager = rig.manager
    for attempt in range(attempts):
        manager.idle_until(
            lambda: all(
                node.state in (NodeState.DISABLED, NodeState.FAULT) for node in rig.firmware.nodes.values()
            ),
            timeout=1.0,
        )
        try:
            manager.bring_up(timeout=2.0, clear_faults=True)
            manager.enable()
            return
        except JobError:
            if attempt == attempts - 1:
                raise
            manager.idle_until(lambda: False, timeout=0.2)


def soak(
    cycles: int,
    seed: int = 0,
    directory: Path | None = None,
    fault_every: int = 1,
    trace_memory: bool = True,
    on_stop=None,
) -> SoakReport:
    """Run at least `cycles` control cycles (SYNC periods) of loop runs, a random fault in every
    `fault_every`-th segment; telemetry of each segment to a CSV in `directory` (then deleted)."""
    import tempfile

    rng = random.Random(seed)
    report = SoakReport()
    rig = DirectRig(seed)
    scratch = tempfile.TemporaryDirectory() if directory is None else None
    directory = Path(scratch.name) if scratch is not None else Path(directory)
    counted = {"setpoint_cycles": 0}
    original_cycle = rig.manager.cycle

    def counting_cycle(at=None):
        if rig.manager._streaming:
            counted["setpoint_cycles"] += 1
        injector.tick(counted["setpoint_cycles"])
        return original_cycle(at)

    injector = _Injector(rig, rng)
    oracle = CrcOracle(rig.firmware.codec)
    started = time.perf_counter()
    try:
        rig.manager.bring_up()
        rig.manager.enable()
        while report.cycles < cycles:
            trajectory = _segment_trajectory(rng, _current_pose(rig.manager))
            counted["setpoint_cycles"] = 0
            if report.segments % fault_every == 0:
                injector.plan(report, int(trajectory.duration / 0.005))
            else:
                injector.kind = None
                injector.at = -1
            rig.manager.cycle = counting_cycle
            path = directory / "soak.csv"
            before = rig.manager.cycles
            stopped = False
            try:
                with TelemetryCsv(path, has_truth=False) as telemetry:
                    loop = ClosedLoop(
                        rig.manager, GEOMETRY, telemetry=telemetry, settings=LoopSettings(closed_loop=False)
                    )
                    try:
                        loop.run(trajectory)
                    except JobError as exc:
                        stopped = True
                        report.stops += 1
                        reason = _reason(exc)
                        report.stop_reasons[reason] = report.stop_reasons.get(reason, 0) + 1
                        report.first_seen.setdefault(reason, (report.segments, injector.kind))
                        if on_stop is not None:
                            on_stop(rig, reason, injector.kind)
                    report.telemetry_expected += loop.recorded
                rig.manager.cycle = original_cycle
                report.telemetry_rows += sum(1 for _ in path.open()) - 1
                injector.clear()
                if stopped or any(v.state != NodeState.ENABLED for v in rig.manager.nodes.values()):
                    _recover(rig)
            except JobError as exc:  # recovery itself failed: counted, then retried next segment
                rig.manager.cycle = original_cycle
                injector.clear()
                report.unhandled.append(f"recovery: {exc}")
            except Exception as exc:
                rig.manager.cycle = original_cycle
                injector.clear()
                report.unhandled.append(f"{type(exc).__name__}: {exc}")
                _recover(rig)
            report.cycles += rig.manager.cycles - before
            report.segments += 1
            if report.segments == 1:
                report.rss_start = _rss()
                if trace_memory:
                    tracemalloc.start()
                    report.heap_start = tracemalloc.get_traced_memory()[0]
    finally:
        report.bad_crc_accepted = oracle.accepted_bad
        report.wall_time = time.perf_counter() - started
        report.rss_end = _rss()
        if tracemalloc.is_tracing():
            report.heap_end = tracemalloc.get_traced_memory()[0]
            tracemalloc.stop()
        oracle.remove()
        rig.close()
        if scratch is not None:
            scratch.cleanup()
    return report


def _reason(exc: Exception) -> str:
    """A short class of stop reason: the fault bit names, or the first known phrase of the message."""
    text = str(exc)
    for key in (
        "fault ",
        "no status",
        "no heartbeat",
        "CAN send failed",
        "rejected",
        "setpoint refused",
        "no acknowledgement",
        "while enabled",
        "did not reach",
    ):
        if key in text:
            return key.strip() if key != "fault " else text.split("fault ", 1)[1].split(" ", maxsplit=1)[0]
    return text[:40]
