"""The closed loop (the paper's Fig. 8, at 200 Hz): trajectory -> correction -> IK -> legs,
with vision feeding the correction, safety checks before every point, telemetry of every
cycle, and a controlled stop on any fault, signal or lost camera.

The legs follow time-stamped points that the host plans `lead` ahead of the nodes' clocks
(host.loop.link), so a correction computed now takes effect `lead` later. The correction is
therefore delay-aware: each measurement is compared with the command that was in effect when
its image was exposed (kept in a `CommandHistory`), not with the present one, so the camera's
latency and the lead add no loop dynamics (host.loop.correction).

One `ClosedLoop.run()` drives one trajectory. Time is the bus manager's clock, so the same
code runs in lockstep (simulation) and in real time (rig, bench).
"""

from __future__ import annotations

import bisect
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.cliutil import describe_residual
from host.geometry import Geometry
from host.kinematics import condition_number, extensions, jacobian
from host.loop.correction import (
    CorrectionState,
    CorrectorSettings,
    PoseCorrector,
    apply_correction,
    pose_error,
)
from host.loop.correction_limits import FixedLimits, ToleranceLimits
from host.loop.link import CONTROL_PERIOD, LinkManager
from host.reach import view_violations
from host.trajectory import DEFAULT_MAX_LEG_ACCELERATION, DEFAULT_MAX_LEG_VELOCITY, within
from host.workspace import Violation, WorkspaceLimits, check_pose
from protocol.enums import name_of
from stewart_common.errors import JobError


class StopRequested(JobError):
    """SIGINT/SIGTERM arrived: the platform was stopped in a controlled way."""


class VisionLost(JobError):
    """No valid measurement for longer than the vision timeout: the platform was stopped."""


@dataclass(frozen=True)
class LoopSettings:
    """closed_loop False = open loop (the comparison run; the cameras still measure);
    vision_timeout: s without a valid measurement before the loop stops; the corrector's
    gains and rate limits; `max_correction` (m, rad): the correction's size limits, None for
    what the rig's tolerance can need at each pose (host.loop.correction_limits); the limits
    every point sent must meet, as the planned motion did (host.trajectory.check_motion):
    `workspace` (joint cones, condition number, image margin), leg speed (m/s) and
    acceleration (m/s²)."""

    closed_loop: bool = True
    vision_timeout: float = 0.5
    corrector: CorrectorSettings = field(default_factory=CorrectorSettings)
    max_correction: tuple[float, float] | None = None
    workspace: WorkspaceLimits = field(default_factory=WorkspaceLimits)
    max_leg_velocity: float = DEFAULT_MAX_LEG_VELOCITY
    max_leg_acceleration: float = DEFAULT_MAX_LEG_ACCELERATION


def vision_timeout(rate: float, latency: float = 0.0) -> float:
    """The vision timeout (s) for cameras at `rate` (Hz) delivering `latency` (s) after the
    exposure: three frame periods plus the latency, at least 0.5 s (a slow camera is not a
    lost one)."""
    return max(0.5, 3.0 / rate + latency)


@dataclass
class LoopResult:
    """What a run did: the per-cycle truth errors (simulation), the last poses, counters, and
    the correction: its state at the last point recorded (host.loop.correction.CorrectionState,
    None before one) and for how long (s, points recorded from `record_from` on) its size
    limit cut its translation and its rotation."""

    cycles: int = 0
    measurements: int = 0
    rejected: int = 0
    vision_failures: int = 0
    last_desired: np.ndarray | None = None  # None until the first observation is recorded
    last_measured: np.ndarray | None = None
    last_measured_at: float | None = None  # bus time (s) of last_measured's exposure
    last_extensions: list = field(default_factory=list)
    last_following: np.ndarray | None = None  # the legs' following errors in the last row (m)
    true_errors: list = field(default_factory=list)  # desired - true pose per step, simulation only
    wall_time: float = 0.0
    correction: CorrectionState | None = None
    limited_time: list = field(default_factory=lambda: [0.0, 0.0])  # s: translation, rotation


class StopSignals:
    """Turns SIGINT/SIGTERM into a flag the loop checks every cycle (main thread only)."""

    def __init__(self) -> None:
        self.received: str | None = None
        self._previous: dict[signal.Signals, Any] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        self.received = signal.Signals(signum).name

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


class CommandHistory:
    """The commanded poses of the points sent, by bus time, for the last `span` seconds:
    what was in effect at any instant of that span (linear between points)."""

    def __init__(self, span: float = 2.0) -> None:
        self.span = span
        self._times: deque[float] = deque()
        self._entries: deque[tuple[np.ndarray, ...]] = deque()
        self._states: deque = deque()

    def add(
        self,
        t: float,
        commanded: np.ndarray,
        correction: np.ndarray,
        extensions: np.ndarray,
        desired: np.ndarray,
        state=None,
    ) -> None:
        """One point sent; `state`: the correction's (CorrectionState) for it, or None."""
        self._times.append(t)
        self._entries.append((commanded, correction, extensions, desired))
        self._states.append(state)
        while self._times and self._times[0] < t - self.span:
            self._times.popleft()
            self._entries.popleft()
            self._states.popleft()

    def at(self, t: float) -> tuple[np.ndarray, ...] | None:
        """(commanded pose, correction applied, extensions, desired pose) in effect at bus time
        t, None when t is outside the history."""
        times = self._times
        if not times or t < times[0] - 1e-9 or t > times[-1] + CONTROL_PERIOD:
            return None
        index = bisect.bisect_right(times, t) - 1
        if index < 0:
            return self._entries[0]
        if index + 1 >= len(times):
            return self._entries[index]
        share = (t - times[index]) / (times[index + 1] - times[index])
        a, b = self._entries[index], self._entries[index + 1]
        return tuple(x + share * (y - x) for x, y in zip(a, b))

    def state_at(self, t: float):
        """The correction's state of the last point sent at or before bus time t (None when t
        is before the history, or the point had none)."""
        index = bisect.bisect_right(self._times, t) - 1
        return self._states[index] if index >= 0 else None


class ClosedLoop:
    """Run trajectories on the legs through `manager`, planning with `geometry`."""

    def __init__(
        self,
        manager: LinkManager,
        geometry: Geometry,
        vision=None,
        telemetry=None,
        truth=None,
        settings: LoopSettings = LoopSettings(),
        status_line=None,
        cameras=None,
    ) -> None:
        """`cameras` (host.vision.cameras.StereoCameras), when given: every point sent keeps
        every marker in both views by the workspace's image margin, as check_motion's."""
        self.manager, self.geometry, self.vision = manager, geometry, vision
        self.telemetry, self.truth, self.settings = telemetry, truth, settings
        self.recorder: Any = None  # a second sink of the telemetry rows (serve's data recorder), or None
        self.status_line = status_line
        self.cameras = cameras
        self.limits = (
            ToleranceLimits(geometry)
            if settings.max_correction is None
            else FixedLimits(*settings.max_correction)
        )
        self.corrector = PoseCorrector(settings.corrector, self.limits)
        self.history = CommandHistory()
        self.recorded = 0  # observations recorded (telemetry rows written), over every run
        self.result: LoopResult | None = None  # of the latest run, also when it raised
        self.min_extension = geometry.leg_length_min - geometry.leg_length_at_zero
        self.max_extension = geometry.leg_length_max - geometry.leg_length_at_zero
        self._previous_setpoint: np.ndarray | None = None
        self._previous_speed: np.ndarray | None = None  # m/s of each leg, between the last two points
        self.origin = 0.0  # bus time of the running trajectory's time 0 (s)
        self.unmatched = 0  # measurements exposed when no command in the history was in effect
        self.last_unmatched = ""

    def forget_setpoints(self) -> None:
        """The legs were stopped and are enabled again where they are now: the next setpoint
        is checked against the leg limits only, not as a step from the last one sent before
        the stop (a lost leg may have followed its buffer on for millimetres meanwhile)."""
        self._previous_setpoint = self._previous_speed = None

    def setpoints_for(self, desired, velocity) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(commanded pose, extensions m, extension rates m/s) for a desired pose and its
        rate, one control period after the last, which it then becomes; raises JobError before
        anything is sent if the point breaks a limit the planned motion was checked against
        (check_motion): leg stroke, speed and acceleration, joint cones, condition number, the
        cameras' views."""
        closed = self.settings.closed_loop
        commanded = self.corrector.command(desired, CONTROL_PERIOD) if closed else np.asarray(desired, float)
        ext = extensions(self.geometry, commanded)
        rates = jacobian(self.geometry, commanded) @ velocity
        low, high = ext < self.min_extension, ext > self.max_extension
        if low.any() or high.any():
            leg = int(np.flatnonzero(low | high)[0])
            raise JobError(
                f"setpoint refused: leg {leg + 1} extension {ext[leg] * 1e3:+.3f} mm outside "
                f"[{self.min_extension[leg] * 1e3:+.1f}, {self.max_extension[leg] * 1e3:+.1f}] mm"
                f"{self._blame(commanded, desired)}"
            )
        speed = self._check_leg_motion(ext, commanded, desired)
        found = self._workspace_violations(commanded)
        if found:
            raise JobError(f"setpoint refused: {found[0]}{self._blame(commanded, desired)}")
        self._previous_setpoint, self._previous_speed = ext, speed
        return commanded, ext, rates

    def _workspace_violations(self, pose) -> list[Violation]:
        """The limits beyond the legs' stroke a point sent must meet, as check_motion's: joint
        cones (when set), condition number, and, with cameras, every marker in both views.
        Leg lengths are not checked again here (setpoints_for has the extensions)."""
        limits = self.settings.workspace
        if limits.base_cone is not None or limits.platform_cone is not None:
            found = check_pose(self.geometry, pose, limits)
        else:
            condition = condition_number(self.geometry, pose)
            found = (
                []
                if condition <= limits.max_condition
                else [Violation("condition", None, condition, limits.max_condition)]
            )
        if self.cameras is not None and not found:
            found = view_violations(self.geometry, pose, self.cameras, limits.image_margin)
        return found

    def _check_leg_motion(self, ext: np.ndarray, commanded, desired) -> np.ndarray | None:
        """Leg speed and acceleration between this point and the last two, against the limits
        (as check_motion computes them on the planned motion); the legs' speeds (m/s), None
        for a first point."""
        if self._previous_setpoint is None:
            return None
        speed = (ext - self._previous_setpoint) / CONTROL_PERIOD
        s = self.settings
        checks = [("speed", speed, s.max_leg_velocity, "m/s")]
        if self._previous_speed is not None:
            checks.append(
                (
                    "acceleration",
                    (speed - self._previous_speed) / CONTROL_PERIOD,
                    s.max_leg_acceleration,
                    "m/s²",
                )
            )
        for what, values, bound, unit in checks:
            if not within(np.abs(values).max(), bound):
                leg = int(np.argmax(np.abs(values)))
                raise JobError(
                    f"setpoint refused: leg {leg + 1} {what} {abs(values[leg]):.4g} {unit} beyond "
                    f"{bound:.4g} {unit}{self._blame(commanded, desired)}"
                )
        return speed

    def _blame(self, commanded, desired) -> str:
        """' (the desired pose corrected by vision by x mm / y mrad)': the correction's share of a
        refused point, in closed loop; '' in open loop."""
        if not self.settings.closed_loop:
            return ""
        change = pose_error(commanded, desired)
        return (
            f" (the desired pose corrected by vision by {np.linalg.norm(change[:3]) * 1e3:.3f} mm / "
            f"{np.linalg.norm(change[3:]) * 1e3:.3f} mrad)"
        )

    def run(
        self,
        trajectory,
        record_from: float = 0.0,
        stop_signals: StopSignals | None = None,
        on_cycle: Callable[[LoopResult], None] | None = None,
    ) -> LoopResult:
        """Drive `trajectory` to its end. Its time 0 is `lead` after the start, so the nodes'
        buffers are full from the first point; every cycle plans the points that have come
        within the lead (desired pose, correction, IK, limits checked before they are queued),
        observes the platform (vision, and the truth in simulation) and records a telemetry
        row for the present instant, then runs one SYNC cycle. Errors against the truth are
        recorded from trajectory time `record_from`. After the end the final pose keeps being
        streamed for a whole lead, so the caller can stop or disable the legs at rest. On any
        failure: controlled stop of all legs, then the error is raised. `on_cycle(result)`, when
        given, is called once a cycle before its SYNC (what it raises stops the legs too)."""
        result = self.result = LoopResult()
        manager, clock = self.manager, self.manager.clock
        period = CONTROL_PERIOD
        start_wall = time.perf_counter()
        begin = clock.now()
        origin = self.origin = begin + manager.lead  # bus time of trajectory time 0
        last_valid = begin
        last_seen = None  # the newest measurement recorded (the status line's error is of it)
        nodes = manager.node_ids
        end_pose = trajectory.sample_many(np.array([trajectory.duration]))[0]
        next_point = origin
        due = begin
        try:
            while True:
                if stop_signals is not None and stop_signals.received:
                    raise StopRequested(f"{stop_signals.received} received: platform stopped")
                now = clock.now()
                newest = self._take_measurements(result)
                measured = None if newest is None else newest.pose
                if measured is not None:
                    last_valid = now
                elif (
                    self.vision is not None
                    and self.settings.closed_loop
                    and now - last_valid > self.settings.vision_timeout
                ):
                    raise VisionLost(
                        f"no valid vision measurement for {now - last_valid:.2f} s "
                        f"({self._why_no_measurement()}): platform stopped"
                    )
                while next_point <= now + manager.lead + 1e-9:
                    self._plan(trajectory, next_point - origin, next_point, end_pose)
                    next_point += period
                tau = now - origin
                if tau >= -1e-9:
                    self._record(trajectory, tau, newest, record_from, result)
                    if newest is not None:
                        last_seen = newest
                ended = tau >= trajectory.duration - 1e-9  # the last line is always shown
                if self.status_line is not None and (ended or self.status_line.due()):
                    if last_seen is None:
                        last_error = np.full(6, np.nan)
                    else:
                        last_error = pose_error(
                            _desired_at(trajectory, last_seen.timestamp - origin), last_seen.pose
                        )
                    views = manager.nodes
                    self.status_line.update(
                        [name_of(views[n].state) for n in nodes],
                        float(np.linalg.norm(last_error[:3])),
                        float(np.linalg.norm(last_error[3:])),
                        {"sync": manager.cycles, "vision": result.measurements},
                        t=now - begin,
                        force=ended,
                        note=correction_note(result.correction),
                    )
                if ended:
                    break
                if on_cycle is not None:
                    on_cycle(result)
                if not clock.lockstep:
                    due = _next_due(due, period)
                    _sleep_until(due)
                manager.cycle(at=due if not clock.lockstep else None)
                if self.vision is not None:
                    self.vision.publish_extensions(manager.extensions())
                result.cycles += 1
        except BaseException:
            manager.stop_after_failure()  # whatever ended the loop (a fault, a signal, a bug)
            raise
        finally:
            result.wall_time = time.perf_counter() - start_wall
            result.rejected = self.corrector.rejected
            result.vision_failures = self.vision.failures if self.vision is not None else 0
        return result

    def _plan(self, trajectory, tau: float, t: float, end_pose: np.ndarray) -> None:
        """Queue the point for bus time t (trajectory time tau; the final pose beyond the end)."""
        if tau <= trajectory.duration + 1e-9:
            desired = trajectory.sample_many(np.array([max(tau, 0.0)]))[0]
            velocity = trajectory.velocity_many(np.array([tau]))[0]
        else:
            desired, velocity = end_pose, np.zeros(6)
        commanded, ext, rates = self.setpoints_for(desired, velocity)
        self.manager.queue(t, list(zip(ext.tolist(), rates.tolist())))
        state = self.corrector.state() if self.settings.closed_loop else None
        self.history.add(t, commanded, self.corrector.applied.copy(), ext, np.asarray(desired, float), state)

    def _record(self, trajectory, tau: float, newest, record_from: float, result: LoopResult) -> None:
        """The observation at trajectory time tau: truth error (simulation), the correction in
        effect (its state, how long it was limited) and a telemetry row (`newest`: the
        measurement taken this cycle, or None)."""
        desired = trajectory.sample_many(np.array([tau]))[0]
        true_pose = self.truth() if self.truth is not None else None
        if true_pose is not None and tau >= record_from - 1e-12:
            result.true_errors.append(desired - true_pose)
        now = self.manager.clock.now()
        effect = self.history.at(now)
        commanded, correction, ext, _ = (
            effect if effect is not None else (desired, np.zeros(6), np.full(6, np.nan), desired)
        )
        state = self.history.state_at(now)
        if state is not None:
            result.correction = state
            if tau >= record_from - 1e-12:
                result.limited_time[0] += CONTROL_PERIOD * state.limited_translation
                result.limited_time[1] += CONTROL_PERIOD * state.limited_rotation
        views = self.manager.nodes
        nodes = self.manager.node_ids
        reported = [views[n].position for n in nodes]
        following = self._following_errors(reported, [views[n].sampled_at for n in nodes])
        for sink in (self.telemetry, self.recorder):
            if sink is not None:
                sink.write(
                    tau,
                    desired,
                    None if newest is None else newest.pose,
                    commanded,
                    correction,
                    ext,
                    reported,
                    [name_of(views[n].state) for n in nodes],
                    true=true_pose,
                    measured_at=None if newest is None else newest.timestamp - self.origin,
                    following=following,
                    correction_state=state,
                )
        result.last_desired = desired
        result.last_extensions = ext.tolist()
        result.last_following = following
        self.recorded += 1

    def _why_no_measurement(self) -> str:
        """What the vision timeout's message says: the camera's last failure, else the
        measurements the corrector rejected, else that the camera is silent."""
        if self.vision.last_failure:
            return self.vision.last_failure
        return self.corrector.last_rejection or self.last_unmatched or "camera silent"

    def _following_errors(self, reported: list[float], sampled_at: list[float]) -> np.ndarray:
        """Per leg (m): the extension commanded for the instant its last STATUS read the
        position, minus that 1 um position (NaN when that instant is outside the history)."""
        errors = np.full(6, np.nan)
        for instant in set(sampled_at):
            effect = self.history.at(instant) if np.isfinite(instant) else None
            if effect is not None:
                legs = [i for i, t in enumerate(sampled_at) if t == instant]
                errors[legs] = effect[2][legs] - np.asarray(reported)[legs]
        return errors

    def _take_measurements(self, result: LoopResult):
        """Feed new vision measurements to the corrector, each against the command in effect
        when its image was exposed; the newest measurement taken, or None."""
        if self.vision is None:
            return None
        newest = None
        for measurement in self.vision.poll():
            result.measurements += 1
            result.last_measured, result.last_measured_at = measurement.pose, measurement.timestamp
            if self.settings.closed_loop:
                effect = self.history.at(measurement.timestamp)
                if effect is None:
                    self.unmatched += 1
                    self.last_unmatched = (
                        f"{self.unmatched} measurement(s) not used: exposed at bus time "
                        f"{measurement.timestamp:.3f} s, outside the {self.history.span:g} s of commands kept "
                        "(a latency that long, or timestamps on another clock)"
                    )
                    continue
                commanded = (
                    effect[0]
                    if self.settings.corrector.delay_aware
                    else apply_correction(effect[3], self.corrector.applied)
                )
                if not self.corrector.update(commanded, measurement.pose, effect[3]):
                    continue
            newest = measurement
        return newest


def correction_report(loop: ClosedLoop, result: LoopResult | None) -> dict | None:
    """The correction at the end of a closed-loop run, for JSON and summaries (SI): its
    limits and where they come from, whether its size limit cut the translation or the
    rotation at the last point, whether the rate limits held it back, the residual it left per
    pose axis, for how long (s) each part was limited, and how many measurements it rejected
    as outliers or could not use (exposed outside the command history). None in open loop."""
    if not loop.settings.closed_loop:
        return None
    state = result.correction if result is not None else None
    report: dict[str, Any] = {"limits": loop.limits.to_dict()}
    report.update(
        state.to_dict() if state is not None else {"limited": None, "converging": None, "residual": None}
    )
    limited = result.limited_time if result is not None else [0.0, 0.0]
    report["limited_s"] = {"translation": limited[0], "rotation": limited[1]}
    report["measurements_rejected"] = loop.corrector.rejected
    report["measurements_unmatched"] = loop.unmatched
    return report


def correction_warning(loop: ClosedLoop, result: LoopResult | None) -> str:
    """One line when a closed-loop run ends with the correction short of what the vision
    model asks for, saying by how much and what to do; '' otherwise."""
    if result is None or result.correction is None or not loop.settings.closed_loop:
        return ""
    state = result.correction
    if not (state.limited or state.converging):
        return ""
    left = " / ".join(describe_residual(state.residual)) + " left uncorrected"
    if not state.limited:
        return (
            f"the correction was still converging at the end: {left}; give it longer at the end (run --hold)"
        )
    translation, rotation = loop.limits.at(result.last_desired)
    cut = [
        text
        for limited, text in (
            (state.limited_translation, f"translation to {translation * 1e3:.3g} mm"),
            (state.limited_rotation, f"rotation to {rotation * 1e3:.3g} mrad"),
        )
        if limited
    ]
    if isinstance(loop.limits, FixedLimits):
        fix = "raise --max-correction, or calibrate the rig (stewart-calib geometry or bundle)"
    else:
        fix = "calibrate the rig (stewart-calib geometry or bundle), or set --max-correction"
    return (
        f"the correction ended LIMITED, {' and '.join(cut)} by {loop.limits.describe()}: {left}; "
        f"the rig is further off than that allows: {fix}"
    )


def correction_note(state) -> str:
    """The status line's word on the correction: '' when it is not limited, else e.g.
    'correction LIMITED (rotation): 1.92 mrad (x +0.21 y -1.9 z +0.12) left' (what the limited
    part leaves uncorrected: its size and per axis, mm or mrad)."""
    if state is None or not state.limited:
        return ""
    parts = zip((state.limited_translation, state.limited_rotation), describe_residual(state.residual))
    left = " / ".join(text for cut, text in parts if cut)
    return f"correction LIMITED ({state.limited_parts()}): {left} left"


def _desired_at(trajectory, tau: float) -> np.ndarray:
    """The desired pose at trajectory time tau (s), held at the ends: what a measurement whose
    images were exposed then is compared with on the status line (against the pose desired
    now, the camera latency times the speed would count as error)."""
    return trajectory.sample_many(np.array([min(max(tau, 0.0), trajectory.duration)]))[0]


def _next_due(due: float, period: float) -> float:
    """The next cycle's due time: one period on, or now if the host fell behind (a stall
    is not made up by a burst of cycles)."""
    return max(due + period, time.monotonic())


def _sleep_until(deadline: float) -> None:
    """Sleep to a monotonic deadline; the last half millisecond spins for a steady SYNC."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        if left > 0.0005:
            time.sleep(left - 0.0004)
