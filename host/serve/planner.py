"""The web process's side of every command: poses in named frames, motions (moves,
trajectories, waves) planned and checked before they reach the control process, a stream's
points checked, a wave's response read from its recording, reachability and travel limits.
Pure maths on the geometry and cameras the server was started with; SI units (m, rad).

Frames: "home" is the home convention (the platform frame relative to the home frame, what a
pose without a `frame` key means); others are named sets of pivot, work and tool frames
(host.frames), "work" from `serve --frames FILE` and any a client defines."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from host.frames import Frames, ToHome, frames_from_dict, frames_to_home, home_to_frames
from host.kinematics import POSE_AXES
from host.reach import Reachability
from host.serve.retarget import Approach, stopping_point
from host.telemetry.csvlog import pose_columns
from host.trajectory import (
    DEFAULT_MAX_ACCELERATION,
    DEFAULT_MAX_VELOCITY,
    Converted,
    Trajectory,
    check_move,
    lead_in,
    parse_trajectory,
    point_to_point,
    waypoints,
)
from host.wave import Wave, make_wave, response
from stewart_common.errors import InputError

HOME = "home"
#: The fastest translation a client may ask for (m/s); rotations scale with it.
MAX_SPEED = DEFAULT_MAX_VELOCITY[0]


#: The largest trajectory file's text a client may send (bytes): a CSV of 2 h of waypoints at 50 Hz.
MAX_TEXT = 64_000_000


@dataclass(frozen=True)
class WavePlan:
    """A wave as planned: the Wave (in `frame`'s coordinates) and when it begins within the
    motion handed to the control process (`lead_time` s after its start: the lead-in)."""

    wave: Wave
    frame: str
    lead_time: float


def velocity_scale(velocity) -> float:
    """The share (0, 1] of the fastest motion a `velocity` (m/s per translation axis; None:
    the fastest) asks for; InputError naming the field."""
    if velocity is None:
        return 1.0
    if isinstance(velocity, bool) or not isinstance(velocity, (int, float)) or not 0 < velocity <= MAX_SPEED:
        raise InputError(f"velocity: expected a speed in (0, {MAX_SPEED:g}] m/s, got {velocity!r}")
    return velocity / MAX_SPEED


def pose_dict(pose, frame: str) -> dict | None:
    """(6,) -> {"x", .., "theta", "frame"}; None stays None."""
    if pose is None:
        return None
    return {**{axis: float(value) for axis, value in zip(POSE_AXES, pose)}, "frame": frame}


def parse_pose(data, field: str = "pose") -> tuple[np.ndarray, str]:
    """{"x", .., "theta"[, "frame"]} (missing axes are 0) or six numbers -> ((6,), frame name);
    InputError naming the field."""
    if isinstance(data, (list, tuple)):
        data = dict(zip(POSE_AXES, data)) if len(data) == 6 else None
    if not isinstance(data, dict):
        raise InputError(f"{field}: expected an object with keys {', '.join(POSE_AXES)} and optional frame")
    unknown = sorted(set(data) - set(POSE_AXES) - {"frame"})
    if unknown:
        raise InputError(f"{field}.{unknown[0]}: unknown key (expected {', '.join(POSE_AXES)}, frame)")
    values = []
    for axis in POSE_AXES:
        value = data.get(axis, 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{field}.{axis}: expected a finite number, got {value!r}")
        values.append(float(value))
    frame = data.get("frame") or HOME
    if not isinstance(frame, str):
        raise InputError(f"{field}.frame: expected a frame name, got {frame!r}")
    return np.array(values), frame


class Planner:
    """Frames, planning and checks for one server's geometry and cameras (thread-safe)."""

    def __init__(self, geometry, cameras=None, frames: Frames | None = None) -> None:
        self.geometry = geometry
        self.model = Reachability(geometry, cameras=cameras)
        self._frames: dict[str, Frames] = {HOME: Frames()}
        if frames is not None:
            self._frames["work"] = frames
        self._lock = threading.Lock()

    # -- frames
    def frames(self) -> dict:
        with self._lock:
            return {name: frames.to_dict() for name, frames in self._frames.items()}

    def _named(self, name: str) -> Frames:
        with self._lock:
            if name not in self._frames:
                raise InputError(f"frame: unknown frame {name!r} (known: {', '.join(self._frames)})")
            return self._frames[name]

    def define_frame(self, name, data: dict) -> dict:
        """Define or replace the named frames from {pivot?, work?, tool?} (host.frames)."""
        if not isinstance(name, str) or not name or name == HOME:
            raise InputError(f"name: expected a frame name other than {HOME!r}, got {name!r}")
        frames = frames_from_dict(data, source=name)
        with self._lock:
            self._frames[name] = frames
        return frames.to_dict()

    def set_pivot(self, name, pivot) -> dict:
        """Move the pivot point of the named frames (created from the defaults if new)."""
        with self._lock:
            known = self._frames.get(name, Frames()).to_dict() if name != HOME else None
        if known is None:
            raise InputError("frame: the home frames are fixed; set the pivot of a named frame")
        return self.define_frame(name, {**known, "pivot": pivot})

    def to_home(self, pose, frame: str) -> np.ndarray:
        return (
            np.asarray(pose, float)
            if frame == HOME
            else frames_to_home(pose, self._named(frame), self.geometry.home_height)
        )

    def from_home(self, pose, frame: str):
        if pose is None:
            return None
        pose = np.asarray(pose, float)
        return pose if frame == HOME else home_to_frames(pose, self._named(frame), self.geometry.home_height)

    # -- moves
    def plan(self, start, goal, velocity=None):
        """A rest-to-rest move (home convention) from `start` to `goal`, at most `velocity`
        m/s per translation axis (rotations scaled alike), checked whole against the
        reachability model (workspace, the cameras' views) and the legs' speed and
        acceleration; InputError naming the limit."""
        scale = velocity_scale(velocity)
        found = self.model.check(goal)
        if not found:
            raise InputError(f"pose: out of reach: {found}")
        move = point_to_point(
            start, goal, np.array(DEFAULT_MAX_VELOCITY) * scale, np.array(DEFAULT_MAX_ACCELERATION) * scale
        )
        check_move(self.model, move)
        return move

    def retarget(self, splice: dict, pose, frame: str, relative: bool, velocity=None) -> tuple:
        """(an Approach taking over at the control process's `splice` ({"previous", "pose"}:
        host.serve.retarget), the goal in `frame`), checked whole like a move; a `relative`
        pose is added to where the platform can come to rest from there."""
        scale = velocity_scale(velocity)
        top, brake = np.array(DEFAULT_MAX_VELOCITY) * scale, np.array(DEFAULT_MAX_ACCELERATION) * scale
        previous, start = np.array(splice["previous"]), np.array(splice["pose"])
        goal = self.from_home(stopping_point(previous, start, brake), frame) + pose if relative else pose
        home = self.to_home(goal, frame)
        found = self.model.check(home)
        if not found:
            raise InputError(f"pose: out of reach: {found}")
        approach = Approach(previous, start, home, top, brake)
        check_move(self.model, approach)
        return approach, goal

    def in_frame(self, trajectory: Trajectory, frame: str) -> Trajectory:
        """A trajectory given in `frame`'s coordinates, in the home convention."""
        if frame == HOME:
            return trajectory
        return Converted(trajectory, ToHome(self._named(frame), self.geometry.home_height))

    def trajectory(self, body: dict) -> Trajectory:
        """The trajectory a client sends: {"file": {"name", "text"}} (a trajectory file's text,
        the formats `run --trajectory` reads) or {"t": [s], "poses": [[6]]} (waypoints), with an
        optional "frame" its poses are in; InputError naming the file or the field."""
        frame = _frame_field(body)
        sent = body.get("file")
        if sent is not None:
            if (
                not isinstance(sent, dict)
                or not isinstance(sent.get("name"), str)
                or not isinstance(sent.get("text"), str)
            ):
                raise InputError('file: expected {"name": the file\'s name, "text": its text}')
            if len(sent["text"]) > MAX_TEXT:
                raise InputError(f"{sent['name']}: more than {MAX_TEXT:,} bytes; split it")
            found = parse_trajectory(sent["text"], sent["name"])
        else:
            times, poses = body.get("t"), body.get("poses")
            if not isinstance(times, list) or not isinstance(poses, list) or len(times) != len(poses):
                raise InputError('t, poses: expected a list of times (s) and as many poses, or "file"')
            found = waypoints(
                [_finite(t, f"t[{k}]") for k, t in enumerate(times)],
                [parse_pose(pose, f"poses[{k}]")[0] for k, pose in enumerate(poses)],
                "trajectory",
            )
        return self.in_frame(found, frame)

    def lead_in(self, start, trajectory: Trajectory) -> Trajectory:
        """From rest at `start` to the trajectory's first pose, then the trajectory (its
        `lead_time` says when it begins), checked whole; InputError naming the limit."""
        whole = lead_in(start, trajectory)
        check_move(self.model, whole)
        return whole

    def wave(self, start, body: dict) -> tuple[Trajectory, WavePlan]:
        """A wave of one axis about `start` (home convention) in the body's frame, with its
        lead-in to an offset centre, checked whole: {"axis", "amplitude", "frequency",
        "cycles", "offset"?, "shape"?, "frame"?}."""
        frame = _frame_field(body)
        wave = make_wave(
            self.from_home(start, frame),
            body.get("axis"),
            body.get("amplitude"),
            body.get("frequency"),
            body.get("cycles"),
            body.get("shape", "sine"),
            body.get("offset", 0.0),
        )
        whole = self.lead_in(start, self.in_frame(wave, frame))
        return whole, WavePlan(wave, frame, whole.lead_time)

    def wave_response(self, plan: WavePlan, data: dict, start: float) -> dict:
        """How the platform followed a wave, from its recording `data` ({column: array};
        timeline s, the motion started at `start`): over its steady part, the measured pose
        (at its images' exposure) and, in simulation, the true pose, against the wave, on its
        axis in its frame. SI units; phase lags in rad."""
        wave, axis = plan.wave, plan.wave.axis
        begin = start + plan.lead_time
        low, high = (begin + t for t in wave.steady)

        def along(group: str, rows: np.ndarray) -> np.ndarray:
            poses = np.column_stack([data[name] for name in pose_columns(group)])[rows]
            return np.array([self.from_home(pose, plan.frame)[axis] for pose in poses]).reshape(-1)

        exposed = data["measured_t_s"]
        rows = np.isfinite(exposed) & (exposed >= low) & (exposed <= high)
        measured = response(
            exposed[rows],
            wave.centre[axis] + wave.offset(exposed[rows] - begin),
            along("measured", rows),
            wave.frequency,
        )
        result = {
            "axis": POSE_AXES[axis],
            "frame": plan.frame,
            "shape": wave.shape,
            "frequency": wave.frequency,
            "cycles": wave.cycles,
            "asked_amplitude": wave.amplitude,
            "measured_amplitude": wave.amplitude * measured.ratio,
            "amplitude_ratio": measured.ratio,
            "phase_lag": measured.lag,
            "rms_error": measured.rms,
            "measurements": measured.samples,
        }
        if "true_x_m" in data:
            times = data["t_s"]
            rows = (times >= low) & (times <= high)
            true = response(
                times[rows],
                wave.centre[axis] + wave.offset(times[rows] - begin),
                along("true", rows),
                wave.frequency,
            )
            result.update(
                true_amplitude=wave.amplitude * true.ratio,
                true_amplitude_ratio=true.ratio,
                true_phase_lag=true.lag,
                true_rms_error=true.rms,
            )
        return result

    def stream_point(self, pose, frame: str) -> np.ndarray:
        """A streamed target in the home convention, checked against the model; InputError
        naming what it breaks."""
        home = self.to_home(pose, frame)
        found = self.model.check(home)
        if not found:
            raise InputError(f"out of reach: {found}")
        return home

    # -- questions
    def reachable(self, pose, frame: str) -> dict:
        """{"reachable", "violations": [{limit, leg, marker, camera, value, bound, excess, text}]}."""
        found = self.model.check(self.to_home(pose, frame))
        return {"reachable": found.reachable, "violations": [_violation(v) for v in found.violations]}

    def limits(self, axis, from_pose, frame: str) -> dict:
        """host.reach.limits in `frame`, each stop with its text; InputError if the platform
        cannot be at `from_pose` (no travel to speak of)."""
        start = self.model.check(self.to_home(from_pose, frame))
        if not start:
            raise InputError(f"the start pose (from_pose, --from) is out of reach: {start}")
        frames = None if frame == HOME else self._named(frame)
        found = self.model.travel(axis, from_pose, frames)
        result = {**found.to_dict(), "frame": frame}
        for side, travel in (("negative", found.negative), ("positive", found.positive)):
            result[side]["stop"] = None if travel.stop is None else _violation(travel.stop)
        return result


def _frame_field(body: dict) -> str:
    frame = body.get("frame") or HOME
    if not isinstance(frame, str):
        raise InputError(f"frame: expected a frame name, got {frame!r}")
    return frame


def _finite(value, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{field}: expected a finite number, got {value!r}")
    return float(value)


def _violation(violation) -> dict:
    return {**violation.to_dict(), "text": str(violation)}
