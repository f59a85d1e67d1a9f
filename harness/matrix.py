"""The fault matrix, in lockstep: each scenario injects one fault into a running closed loop
(six firmware_sim nodes, the host's LinkManager and ClosedLoop, simulated cameras where the
row needs vision) and measures what the system does, in simulated time.

Every scenario returns a `Row` of figures: detection (ms from the injection to the first
reaction: a node leaving ENABLED, or the host raising), stop (ms from the detection until no
leg is ENABLED any more: each is STOPPING, DISABLED or FAULT), standstill (ms from the
detection until no leg moves more than 1 um per period), stop distance (mm, the largest leg
travel after the detection) and frames rejected (dropped by nodes and host). The tests
assert the safe outcome; `python -m benchmarks reliability` prints the table.
"""

from __future__ import annotations

import functools
import os
import random
import signal
from dataclasses import dataclass, field

import numpy as np

from harness.direct import DirectRig
from harness.faults import (
    Corrupt,
    CrcOracle,
    Delay,
    DropKind,
    Duplicate,
    FaultyCamera,
    JammedLeg,
    Reorder,
    StrayDevice,
)
from host.geometry import load_geometry
from host.loop.closed_loop import ClosedLoop, LoopSettings, StopSignals
from host.loop.link import CONTROL_PERIOD
from host.packaged import paper_cameras, paper_rig
from host.sim.cameras import SimulatedCameras
from host.sim.render import RenderOptions
from host.sim.rig import PoseFromExtensions, perturbed_geometry
from host.trajectory import check_motion, concatenate, hold, point_to_point
from host.vision.cameras import load_cameras
from host.vision.feed import LockstepVision
from host.vision.meter import PoseMeter
from protocol import NodeState
from stewart_common.errors import InputError, JobError

NOMINAL = load_geometry(paper_rig())
CAMERAS = load_cameras(paper_cameras())
TRUE = perturbed_geometry(NOMINAL, seed=3)
MOVING = (NodeState.ENABLED, NodeState.HOMING)
STOP_BOUND = (
    3 * CONTROL_PERIOD
)  # s: every leg the host can reach stopping within 3 control periods of the detection
SELF_STOP_BOUND = (
    0.015  # s: a leg the host cannot reach begins its stop within this of its last buffered point
)
INJECT_AT = 200  # control cycle of the injection: 1 s into the trajectory, at speed
STANDSTILL = 1e-6  # m per period


@dataclass
class Row:
    """One matrix row's figures (simulated time). None = does not apply."""

    name: str
    outcome: str = ""  # the host's one-line error, or "kept running"
    kept_running: bool = False
    detection_ms: float | None = None
    stop_ms: float | None = None
    standstill_ms: float | None = None
    stop_distance_mm: float | None = None
    rejected: int = 0
    extra: dict = field(default_factory=dict)


class Bench:
    """A DirectRig enabled and ready (its nodes' logic run by `engine`), optional vision, and a
    recorder of every control period: (time s, node states, true extensions m) after each SYNC
    or firmware advance."""

    def __init__(
        self,
        seed: int = 1,
        vision: bool = False,
        render_options: RenderOptions = RenderOptions(),
        stray: StrayDevice | None = None,
        engine: str = "python",
    ) -> None:
        self.rig = DirectRig(seed, engine=engine)
        self.stray = stray  # frames of a third device, delivered before every host cycle
        self.manager = self.rig.manager
        self.truth = PoseFromExtensions(TRUE)
        self.samples: list[tuple[float, tuple, tuple]] = []
        self.raised_at: float | None = None
        self.vision = None
        if vision:
            self.camera = FaultyCamera(
                SimulatedCameras(
                    TRUE,
                    CAMERAS,
                    self.rig.true_extensions,
                    self.manager.clock.now,
                    seed,
                    options=render_options,
                )
            )
            self.vision = LockstepVision(
                self.camera, PoseMeter(NOMINAL, CAMERAS), every=4, clock=self.manager.clock.now
            )
        self._cycle = self.manager.cycle
        self.manager.cycle = self._recorded_cycle
        self.manager.bring_up()
        self.manager.enable()
        self.hooks: dict[int, callable] = {}  # setpoint cycle -> action, run before that SYNC
        self.setpoint_cycles = 0
        self.dropped_before = self.rig.dropped()

    def pose_now(self):
        return self.truth(self.rig.true_extensions()), self.manager.clock.now()

    def _recorded_cycle(self, at=None):
        if self.stray is not None:
            for frame in self.stray.burst(CONTROL_PERIOD):
                self.rig.firmware.on_message_received(frame)
                self.manager.receive(frame)
        if self.manager._streaming:
            self.setpoint_cycles += 1
            action = self.hooks.pop(self.setpoint_cycles, None)
            if action is not None:
                self.injected_at = self.manager.clock.now()
                action()
        try:
            return self._cycle(at)
        except JobError:
            if self.raised_at is None:
                self.raised_at = self.manager.clock.now()
            raise
        finally:
            self.record()

    def record(self) -> None:
        """One sample per simulated instant (a failed send does not advance time)."""
        states = tuple(self.rig.firmware.nodes[n].state for n in sorted(self.rig.firmware.nodes))
        sample = (self.manager.clock.now(), states, tuple(self.rig.true_extensions()))
        if self.samples and abs(self.samples[-1][0] - sample[0]) < 1e-12:
            self.samples[-1] = sample
        else:
            self.samples.append(sample)

    def nodes_run_on(self, periods: int) -> None:
        """The host is gone: the nodes' own clock goes on for `periods` SYNC periods."""
        for _ in range(periods):
            self.rig.firmware.advance(5)
            self.manager.clock.advance()
            self.record()

    def idle(self, seconds: float) -> None:
        """The host keeps SYNC going (no setpoints) for `seconds`: the legs finish their stops."""
        for _ in range(int(round(seconds / CONTROL_PERIOD))):
            self.manager.idle_cycle()

    def loop(self, closed: bool = False, **settings) -> ClosedLoop:
        return ClosedLoop(
            self.manager,
            NOMINAL,
            self.vision,
            truth=None,
            settings=LoopSettings(closed_loop=closed and self.vision is not None, **settings),
        )

    def run(
        self, trajectory, inject, at: int = INJECT_AT, closed: bool = False, stop_signals=None, **settings
    ) -> JobError | None:
        """Run `trajectory`, calling `inject()` before setpoint cycle `at`; the error the loop
        raised (after its controlled stop), or None if it ran to the end."""
        self.hooks[at] = inject
        self.last_loop = self.loop(closed, **settings)
        try:
            self.last_loop.run(trajectory, stop_signals=stop_signals)
        except JobError as exc:
            return exc
        return None

    def row(self, name: str, error: Exception | None, ignore: tuple[int, ...] = ()) -> Row:
        """The figures from the recorded samples; `ignore` = node ids left out (a hung MCU)."""
        keep = [i for i in range(6) if i + 1 not in ignore]
        row = Row(
            name,
            outcome=str(error) if error is not None else "kept running",
            kept_running=error is None,
            rejected=self.rig.dropped() - self.dropped_before,
        )
        if error is None:
            return row
        after = [s for s in self.samples if s[0] > self.injected_at - 1e-9]
        left = next((t for t, states, _ in after if any(states[i] not in MOVING for i in keep)), None)
        candidates = [t for t in (left, self.raised_at) if t is not None]
        if not candidates:
            return row
        detected = min(candidates)
        row.detection_ms = (detected - self.injected_at) * 1e3
        start = next(e for t, _, e in self.samples if t >= detected - 1e-9)
        stopped = next(
            (
                t
                for t, states, _ in self.samples
                if t >= detected - 1e-9 and all(states[i] not in MOVING for i in keep)
            ),
            None,
        )
        if stopped is not None:
            row.stop_ms = (stopped - detected) * 1e3
        still = None
        for (t0, _, e0), (t1, _, e1) in zip(self.samples, self.samples[1:]):  # one sample per instant
            if t0 >= detected - 1e-9 and max(abs(e1[i] - e0[i]) for i in keep) < STANDSTILL:
                still = (t1, e1)
                break
        if still is not None:
            row.standstill_ms = (still[0] - detected) * 1e3
            travelled = [
                max(abs(e[i] - start[i]) for t, _, e in self.samples if detected <= t <= still[0] + 1e-9)
                for i in keep
            ]
            row.stop_distance_mm = max(travelled) * 1e3
        return row

    def self_stop(self, *nodes: int) -> dict:
        """For nodes the host could not reach: how long after its buffer's last point each
        began its stop (ms), worst of them."""
        left = {}
        for index, node in ((n - 1, self.rig.firmware.nodes[n]) for n in nodes):
            when = next(
                (
                    t
                    for t, states, _ in self.samples
                    if t > self.injected_at - 1e-9 and states[index] not in MOVING
                ),
                None,
            )
            if when is not None:
                left[node.node_id] = (when - node.path_end) * 1e3
        return {"self-stop after the last buffered point, ms (worst)": max(left.values())} if left else {}

    def path_errors(self) -> list[float]:
        """Each leg's true extension minus the host's planned one at that instant (m), over the
        recorded samples of the last run (following error included)."""
        history = self.last_loop.history
        out = []
        for t, _, true in self.samples:
            planned = history.at(t)
            if planned is not None:
                out += [a - b for a, b in zip(true, planned[2])]
        return out

    def close(self) -> None:
        self.rig.close()


def moving_trajectory(duration: float = 3.0):
    """A short hold, then a move of 60 mm in x, 30 mm in z and 40 mrad in theta at up to
    40 mm/s (40 mrad/s) per axis, then a hold up to `duration` (s): at INJECT_AT (1 s) the
    platform is cruising."""
    goal = np.array([0.06, 0.0, 0.03, 0.0, 0.0, 0.04])
    move = point_to_point(np.zeros(6), goal, np.full(6, 0.04), np.full(6, 0.2))
    return concatenate(hold(np.zeros(6), 0.2), move, hold(goal, max(0.1, duration - 0.2 - move.duration)))


def node_silent(engine: str = "python") -> Row:
    """Node 3's transceiver goes deaf and mute (it receives nothing, SYNC included): the host
    stops the five it can reach; node 3 follows its buffer to the end and stops by itself."""
    bench = Bench(engine=engine)
    try:
        error = bench.run(moving_trajectory(), lambda: bench.rig.firmware.nodes[3].inject_frame_loss(1.0))
        bench.idle(0.3)
        row = bench.row("node silent (link lost)", error, ignore=(3,))
        row.extra.update(bench.self_stop(3))
        return row
    finally:
        bench.close()


def node_hang(engine: str = "python") -> Row:
    """Node 3's MCU hangs (no frames, no control; its valve keeps its last opening); its
    hardware watchdog resets it 50 ms later (reboot: BOOT, valve closed)."""
    bench = Bench(engine=engine)
    try:
        node = bench.rig.firmware.nodes[3]
        error = bench.run(moving_trajectory(), node.freeze)
        row = bench.row("node MCU hangs (others)", error, ignore=(3,))
        before = node.true_extension
        bench.idle(0.05)
        row.extra["hung leg drift before watchdog reset, mm"] = abs(node.true_extension - before) * 1e3
        node.reboot()
        bench.idle(0.1)
        after = node.true_extension
        bench.idle(0.1)
        row.extra["hung leg moves after reset, mm"] = abs(node.true_extension - after) * 1e3
        return row
    finally:
        bench.close()


class HostStalled(Exception):
    """Raised by a scenario's hook: the host process stopped doing anything (not a JobError,
    so the loop does not get to stop the legs itself)."""


def host_silent(engine: str = "python") -> Row:
    """The host process stalls: no SYNC, no setpoint, no heartbeat; the nodes' time goes on."""
    bench = Bench(engine=engine)
    try:

        def stall():
            bench.nodes_run_on(60)
            raise HostStalled

        try:
            bench.run(moving_trajectory(), stall)
        except HostStalled as stalled:
            row = bench.row("host silent (stalls)", stalled)
        else:
            raise AssertionError("the stall hook did not run")
        row.kept_running, row.outcome = False, "every node trips SETPOINT_TIMEOUT by itself"
        row.extra.update(bench.self_stop(*range(1, 7)))
        return row
    finally:
        bench.close()


def host_heartbeat_lost(engine: str = "python") -> Row:
    """The host's heartbeat stops (its task died) while SYNC and setpoints go on."""
    bench = Bench(engine=engine)
    try:

        def cut():
            bench.rig.host_bus.filter = DropKind("host_heartbeat")

        error = bench.run(moving_trajectory(), cut)
        bench.idle(0.3)
        return bench.row("host heartbeat lost", error)
    finally:
        bench.close()


def corrupted(share: float, engine: str = "python") -> Row:
    """`share` of the frames corrupted in both directions: nodes see flipped bits / short
    frames (firmware injection), the host sees flipped bits on what the nodes send."""
    bench = Bench(seed=7, engine=engine)
    try:

        def corrupt():
            for node in bench.rig.firmware.nodes.values():
                node.inject_corruption(share)
            bench.rig.node_bus.filter = Corrupt(share, seed=8)

        oracle = CrcOracle(bench.rig.firmware.codec)
        try:
            error = bench.run(moving_trajectory(), corrupt)
            for node in bench.rig.firmware.nodes.values():
                node.inject_corruption(0.0)
            bench.rig.node_bus.filter = None
            bench.idle(0.3)
        finally:
            oracle.remove()
        row = bench.row(f"{share:.0%} of frames corrupted", error)
        row.extra["bad-CRC frames accepted"] = oracle.accepted_bad
        row.extra["protected frames decoded"] = oracle.checked
        return row
    finally:
        bench.close()


def filtered(name: str, make_filter, engine: str = "python") -> Row:
    """A bus filter on both directions from INJECT_AT on (duplicates, delays, reordering)."""
    bench = Bench(seed=5, engine=engine)
    try:

        def start():
            bench.rig.host_bus.filter = make_filter(1)
            bench.rig.node_bus.filter = make_filter(2)

        error = bench.run(moving_trajectory(), start)
        bench.rig.host_bus.filter = bench.rig.node_bus.filter = None
        bench.idle(0.3)
        return bench.row(name, error)
    finally:
        bench.close()


def adapter_gone(engine: str = "python") -> Row:
    """The host's CAN adapter vanishes (bus-off, unplugged): every send raises can.CanError.
    The nodes' time goes on without the host."""
    bench = Bench(engine=engine)
    try:

        def unplug():
            bench.rig.host_bus.shutdown()

        error = bench.run(moving_trajectory(), unplug)
        bench.nodes_run_on(60)
        row = bench.row("bus adapter vanishes", error)
        row.extra.update(bench.self_stop(*range(1, 7)))
        return row
    finally:
        bench.close()


def leg_jam(engine: str = "python") -> Row:
    """Leg 2 jams mid-move (the valve drives, the leg does not follow)."""
    bench = Bench(engine=engine)
    try:
        node = bench.rig.firmware.nodes[2]
        error = bench.run(moving_trajectory(), lambda: setattr(node, "leg", JammedLeg(node.leg)))
        bench.idle(0.3)
        return bench.row("leg jams (following error)", error)
    finally:
        bench.close()


def node_reboot(engine: str = "python") -> Row:
    """Node 5 reboots mid-move (watchdog reset, brown-out): BOOT, then DISABLED, leg held."""
    bench = Bench(engine=engine)
    try:
        error = bench.run(moving_trajectory(), bench.rig.firmware.nodes[5].reboot)
        bench.idle(0.3)
        return bench.row("node reboots mid-run", error)
    finally:
        bench.close()


def leaves_workspace(engine: str = "python") -> Row:
    """A trajectory beyond the legs' stroke: refused before the first frame (check_motion),
    and, if it got past that check, refused by the loop at the first setpoint beyond a limit."""
    bench = Bench(engine=engine)
    try:
        far = concatenate(
            hold(np.zeros(6), 0.2),
            point_to_point(np.zeros(6), np.array([0, 0, 0.5, 0, 0, 0]), np.full(6, 0.1), np.full(6, 0.5)),
        )
        sent_before = bench.manager.cycles
        try:
            check_motion(NOMINAL, far)
            refused = ""
        except InputError as exc:
            refused = str(exc)
        frames_before_refusal = bench.manager.cycles - sent_before
        bench.injected_at = bench.manager.clock.now()
        try:
            bench.loop().run(far)
            error = None
        except JobError as exc:
            error = exc
        bench.idle(0.3)
        row = bench.row("trajectory leaves the workspace", error)
        row.detection_ms = None  # refused before the first frame; the bypass at the first bad setpoint
        row.extra["check_motion"] = refused
        row.extra["SYNC periods before the refusal"] = frames_before_refusal
        row.extra["largest leg extension reached, mm"] = (
            max(abs(e) for _, _, ex in bench.samples for e in ex) * 1e3
        )
        return row
    finally:
        bench.close()


def stop_signal(signame: str, at: int, engine: str = "python") -> Row:
    """SIGINT or SIGTERM delivered to this process at setpoint cycle `at`."""
    bench = Bench(engine=engine)
    try:
        with StopSignals() as stop:
            error = bench.run(
                moving_trajectory(),
                lambda: os.kill(os.getpid(), getattr(signal, signame)),
                at=at,
                stop_signals=stop,
            )
        bench.idle(0.3)
        row = bench.row(f"{signame} at cycle {at}", error)
        row.extra["signal"] = stop.received
        return row
    finally:
        bench.close()


def camera_fault(mode: str, engine: str = "python") -> Row:
    """Closed loop on vision; from INJECT_AT the cameras drop every third pair ("drop") or
    freeze on the last pair ("freeze"), for the rest of the run."""
    bench = Bench(vision=True, engine=engine)
    try:
        error = bench.run(moving_trajectory(2.5), lambda: setattr(bench.camera, "mode", mode), closed=True)
        bench.idle(0.3)
        row = bench.row(f"camera {'drops frames' if mode == 'drop' else 'freezes'}", error)
        row.extra["vision failures"] = bench.vision.failures
        row.extra["largest correction, mm"] = bench.last_loop.corrector.magnitude()[0] * 1e3
        return row
    finally:
        bench.close()


def vision_options(name: str, options: RenderOptions, engine: str = "python") -> Row:
    """Closed loop on vision; from INJECT_AT the cameras see the scene rendered with `options`
    (a marker hidden, reflection blobs)."""
    bench = Bench(vision=True, engine=engine)
    try:
        other = SimulatedCameras(
            TRUE, CAMERAS, bench.rig.true_extensions, bench.manager.clock.now, 2, options=options
        )
        errors = []
        original = bench.vision.meter.measure

        def measure(left, right, *times):
            found = original(left, right, *times)
            errors.append(np.abs(found.pose - bench.pose_now()[0]))
            return found

        bench.vision.meter.measure = measure
        error = bench.run(moving_trajectory(2.5), lambda: setattr(bench.camera, "mode", other), closed=True)
        bench.idle(0.3)
        row = bench.row(name, error)
        row.extra["vision failures"] = bench.vision.failures
        row.extra["outliers rejected"] = bench.last_loop.corrector.rejected
        if errors:
            worst = np.max(errors, axis=0)
            row.extra["worst measurement error, mm / mrad"] = (
                f"{worst[:3].max() * 1e3:.3f} / {worst[3:].max() * 1e3:.3f}"
            )
        return row
    finally:
        bench.close()


def process_killed(engine: str = "python") -> Row:
    """The firmware process is killed (kill -9 on a bench): no node receives, sends or steps
    any more. The host finds all six silent and stops; in wall time that ends within a bound
    (benchmarks/bench_reliability.py measures it across processes)."""
    bench = Bench(engine=engine)
    try:

        def kill():
            bench.rig.node_bus.deliver = None
            bench.rig.firmware.stop()

        error = bench.run(moving_trajectory(), kill)
        row = bench.row("firmware process killed", error)
        row.kept_running = error is None
        return row
    finally:
        bench.close()


def stray_device(rate: float, engine: str = "python") -> Row:
    """A third device sends random frames at `rate` per second on the host's identifiers (the
    emergency stop aside) and on unused ones, from before bring-up to the end: every frame
    that fails its checks is counted and changes nothing; the rig enables and runs."""
    stray = StrayDevice(rate, seed=int(rate))
    bench = Bench(stray=stray, engine=engine)
    try:
        oracle = CrcOracle(bench.rig.firmware.codec)
        try:
            error = bench.run(moving_trajectory(), lambda: None)
            bench.idle(0.1)
        finally:
            oracle.remove()
        row = bench.row(f"stray device, {rate:g} frames/s", error)
        nodes = bench.rig.firmware.nodes.values()
        row.extra["stray frames sent"] = stray.sent
        row.extra["refused by the nodes"] = sum(n.counters["dropped"] for n in nodes)
        row.extra["setpoints refused as implausible"] = sum(n.counters["dropped_implausible"] for n in nodes)
        row.extra["bad-CRC frames accepted"] = oracle.accepted_bad
        worst = max(abs(e) for e in bench.path_errors()) if bench.path_errors() else 0.0
        row.extra["largest leg error from the host's path, mm"] = worst * 1e3
        return row
    finally:
        bench.close()


def scenarios(quick: bool = False, engine: str = "python"):
    """(name, function) of every matrix row, in docs/safety.md's order; `engine` runs the nodes'
    logic (firmware_sim.runtime.ENGINES)."""
    rng = random.Random(20261213)
    moments = {sig: sorted(rng.sample(range(1, 500), 2 if quick else 4)) for sig in ("SIGINT", "SIGTERM")}
    rows = [
        ("node_silent", node_silent),
        ("node_hang", node_hang),
        ("host_silent", host_silent),
        ("host_heartbeat_lost", host_heartbeat_lost),
        ("corrupt_1", functools.partial(corrupted, 0.01)),
        ("corrupt_10", functools.partial(corrupted, 0.10)),
        (
            "duplicated",
            functools.partial(filtered, "10% of frames duplicated", lambda s: Duplicate(0.1, seed=s)),
        ),
        (
            "delayed",
            functools.partial(filtered, "10% of frames delayed by 3 frames", lambda s: Delay(0.1, 3, seed=s)),
        ),
        ("reordered", functools.partial(filtered, "frames reordered (pairs swapped)", lambda s: Reorder())),
        ("adapter_gone", adapter_gone),
        ("camera_drops", functools.partial(camera_fault, "drop")),
        ("camera_freezes", functools.partial(camera_fault, "freeze")),
        (
            "marker_hidden",
            functools.partial(vision_options, "marker hidden (left view)", RenderOptions(occluded=((0, 1),))),
        ),
        (
            "reflection",
            functools.partial(vision_options, "reflection blob (2 per image)", RenderOptions(spurious=2)),
        ),
        ("leg_jam", leg_jam),
        ("node_reboot", node_reboot),
        ("leaves_workspace", leaves_workspace),
        ("process_killed", process_killed),
        ("stray_100", functools.partial(stray_device, 100.0)),
        ("stray_1000", functools.partial(stray_device, 1000.0)),
    ]
    for sig, cycles in moments.items():
        rows += [(f"{sig}_{at}", functools.partial(stop_signal, sig, at)) for at in cycles]
    return [(name, functools.partial(row, engine=engine)) for name, row in rows]


KEEP_RUNNING = {
    "corrupt_1",
    "duplicated",
    "delayed",
    "reordered",
    "camera_drops",
    "reflection",
    "stray_100",
    "stray_1000",
}
#: Rows where nodes the host cannot reach stop by themselves at the end of their buffers.
SELF_STOPPING = {"node_silent", "host_silent", "adapter_gone"}
#: What the one-line reason of each stopping row says.
REASONS = {
    "node_silent": "SETPOINT_TIMEOUT|no status",
    "node_hang": "no status for 3 SYNC periods",
    "host_silent": "SETPOINT_TIMEOUT",
    "host_heartbeat_lost": "HOST_HEARTBEAT_TIMEOUT",
    "corrupt_10": "no status|E2E_ERRORS|SETPOINT_TIMEOUT",
    "process_killed": "no status",
    "adapter_gone": "CAN send failed",
    "camera_freezes": "camera frozen",
    "marker_hidden": "no valid vision",
    "leg_jam": "FOLLOWING_ERROR",
    "node_reboot": "node 5: in BOOT",
    "leaves_workspace": "setpoint refused",
    "SIG": "received: platform stopped",
}
