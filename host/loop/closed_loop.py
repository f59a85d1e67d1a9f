"""The closed loop (the paper's Fig. 8, at 200 Hz): trajectory -> correction -> IK -> legs,
with vision feeding the correction, safety checks before every frame, telemetry of every
cycle, and a controlled stop on any fault, signal or lost camera.

One `ClosedLoop.run()` drives one trajectory. Time is the bus manager's clock, so the same
code runs in lockstep (simulation) and in real time (rig, bench).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from common.errors import JobError, StewartError
from host.geometry import Geometry
from host.kinematics import extensions, jacobian
from host.loop.correction import CorrectorSettings, PoseCorrector, pose_error
from host.loop.link import CONTROL_PERIOD, LinkManager
from protocol.enums import name_of

#: Largest extension change per control period the loop will command (m): 0.25 m/s.
MAX_SETPOINT_STEP = 0.25 * CONTROL_PERIOD


class StopRequested(JobError):
    """SIGINT/SIGTERM arrived: the platform was stopped in a controlled way."""


class VisionLost(JobError):
    """No valid measurement for longer than the vision timeout: the platform was stopped."""


@dataclass(frozen=True)
class LoopSettings:
    """closed_loop False = open loop (the comparison run; the cameras still measure);
    vision_timeout: s without a valid measurement before the loop stops; the corrector's
    gains and limits."""

    closed_loop: bool = True
    vision_timeout: float = 0.5
    corrector: CorrectorSettings = field(default_factory=CorrectorSettings)


@dataclass
class LoopResult:
    """What a run did: the per-cycle truth errors (simulation), the last poses, counters."""

    cycles: int = 0
    measurements: int = 0
    rejected: int = 0
    vision_failures: int = 0
    last_desired: np.ndarray = field(default_factory=lambda: np.zeros(6))
    last_measured: np.ndarray | None = None
    last_extensions: list = field(default_factory=list)
    true_errors: list = field(default_factory=list)  # desired - true pose per step, simulation only
    wall_time: float = 0.0


class StopSignals:
    """Turns SIGINT/SIGTERM into a flag the loop checks every cycle (main thread only)."""

    def __init__(self) -> None:
        self.received: str | None = None
        self._previous = {}

    def __enter__(self) -> "StopSignals":
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        self.received = signal.Signals(signum).name

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class ClosedLoop:
    """Run trajectories on the legs through `manager`, planning with `geometry`."""

    def __init__(self, manager: LinkManager, geometry: Geometry, vision=None, telemetry=None,
                 truth=None, settings: LoopSettings = LoopSettings(), status_line=None) -> None:
        self.manager, self.geometry, self.vision = manager, geometry, vision
        self.telemetry, self.truth, self.settings = telemetry, truth, settings
        self.status_line = status_line
        self.corrector = PoseCorrector(settings.corrector)
        self.min_extension = geometry.leg_length_min - geometry.leg_length_at_zero
        self.max_extension = geometry.leg_length_max - geometry.leg_length_at_zero
        self._previous_setpoint: np.ndarray | None = None

    def setpoints_for(self, desired, velocity) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(commanded pose, extensions m, extension rates m/s) for a desired pose and its
        rate; raises JobError before anything is sent if a leg limit would be broken."""
        commanded = self.corrector.command(desired) if self.settings.closed_loop else np.asarray(desired, float)
        ext = extensions(self.geometry, commanded)
        rates = jacobian(self.geometry, commanded) @ velocity
        low, high = ext < self.min_extension, ext > self.max_extension
        if low.any() or high.any():
            leg = int(np.flatnonzero(low | high)[0])
            raise JobError(f"setpoint refused: leg {leg + 1} extension {ext[leg] * 1e3:+.3f} mm outside "
                           f"[{self.min_extension[leg] * 1e3:+.1f}, {self.max_extension[leg] * 1e3:+.1f}] mm")
        if self._previous_setpoint is not None:
            jump = np.abs(ext - self._previous_setpoint)
            if jump.max() > MAX_SETPOINT_STEP:
                leg = int(np.argmax(jump))
                raise JobError(f"setpoint refused: leg {leg + 1} would jump {jump[leg] * 1e3:.3f} mm in one period")
        return commanded, ext, rates

    def run(self, trajectory, record_from: float = 0.0, stop_signals: StopSignals | None = None) -> LoopResult:
        """Drive `trajectory` to its end, one SYNC per control period. At step k (time
        t_k = k * period) the loop observes the platform (vision, and the truth in
        simulation), then sends the setpoints for t_(k+1): the legs travel to them during
        the period, so what is observed at t_k is compared with the desired pose at t_k.
        Errors against the truth are recorded from trajectory time `record_from`. On any
        failure: controlled stop of all legs, then the error is raised."""
        result = LoopResult()
        clock = self.manager.clock
        count = int(math.floor(trajectory.duration / CONTROL_PERIOD + 1e-9)) + 1
        times = np.arange(count) * CONTROL_PERIOD
        desired_all = trajectory.sample_many(times)
        velocity_all = trajectory.velocity_many(times)
        start_wall, start = time.perf_counter(), clock.now()
        last_valid = start
        last_error = np.full(6, np.nan)
        nodes = self.manager.node_ids
        try:
            for k in range(count):
                if stop_signals is not None and stop_signals.received:
                    raise StopRequested(f"{stop_signals.received} received: platform stopped")
                measured = self._take_measurements(trajectory, start, result)
                if measured is not None:
                    last_valid = clock.now()
                elif self.vision is not None and self.settings.closed_loop and clock.now() - last_valid > self.settings.vision_timeout:
                    raise VisionLost(f"no valid vision measurement for {clock.now() - last_valid:.2f} s "
                                     f"({self.vision.last_failure or 'camera silent'}): platform stopped")
                true_pose = self.truth() if self.truth is not None else None
                if true_pose is not None and times[k] >= record_from - 1e-12:
                    result.true_errors.append(desired_all[k] - true_pose)
                views = self.manager.nodes
                if k + 1 < count:
                    self.corrector.slew(CONTROL_PERIOD)
                    commanded, ext, rates = self.setpoints_for(desired_all[k + 1], velocity_all[k + 1])
                else:
                    commanded, ext = desired_all[k], np.asarray(result.last_extensions or self.manager.extensions())
                if self.telemetry is not None:
                    self.telemetry.write(times[k], desired_all[k], measured, commanded, self.corrector.applied, ext,
                                         [views[n].position for n in nodes], [name_of(views[n].state) for n in nodes],
                                         true=true_pose)
                if measured is not None:
                    last_error = pose_error(desired_all[k], measured)
                if self.status_line is not None:
                    self.status_line.update([name_of(views[n].state) for n in nodes],
                                            float(np.linalg.norm(last_error[:3])), float(np.linalg.norm(last_error[3:])),
                                            {"sync": k, "vision": result.measurements}, t=clock.now() - start)
                result.last_desired = desired_all[k]
                if k + 1 < count:
                    if not clock.lockstep:
                        _sleep_until(start + times[k + 1] - CONTROL_PERIOD)
                    self.manager.cycle(list(zip(ext.tolist(), rates.tolist())))
                    if self.vision is not None:
                        self.vision.publish_extensions(self.manager.extensions())
                    self._previous_setpoint = ext
                    result.last_extensions = ext.tolist()
                result.cycles += 1
        except BaseException:
            # Whatever ended the loop (a fault, a signal, a bug), the legs stop first.
            try:
                self.manager.controlled_stop()
            except StewartError:
                pass  # the bus itself is gone: the nodes' watchdogs stop the legs
            raise
        finally:
            result.wall_time = time.perf_counter() - start_wall
            result.rejected = self.corrector.rejected
            result.vision_failures = self.vision.failures if self.vision is not None else 0
        return result

    def _take_measurements(self, trajectory, start: float, result: LoopResult):
        """Feed new vision measurements to the corrector; the newest pose, or None."""
        if self.vision is None:
            return None
        newest = None
        for measurement in self.vision.poll():
            desired_at_image = trajectory.sample(measurement.timestamp - start)
            result.measurements += 1
            result.last_measured = measurement.pose
            if self.settings.closed_loop and not self.corrector.update(desired_at_image, measurement.pose):
                continue
            newest = measurement.pose
        return newest


def _sleep_until(deadline: float) -> None:
    """Sleep to a monotonic deadline; the last half millisecond spins for a steady SYNC."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        if left > 0.0005:
            time.sleep(left - 0.0004)
