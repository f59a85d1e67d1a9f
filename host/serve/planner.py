"""The web process's side of every command: poses in named frames, moves planned and checked
before they reach the control process, reachability and travel limits. Pure maths on the
geometry and cameras the server was started with; SI units (m, rad).

Frames: "home" is the home convention (the platform frame relative to the home frame, what a
pose without a `frame` key means); others are named sets of pivot, work and tool frames
(host.frames), "work" from `serve --frames FILE` and any a client defines."""

from __future__ import annotations

import math
import threading

import numpy as np

from host.frames import Frames, frames_from_dict, frames_to_home, home_to_frames
from host.kinematics import POSE_AXES
from host.reach import Reachability
from host.trajectory import (
    DEFAULT_MAX_ACCELERATION,
    DEFAULT_MAX_VELOCITY,
    check_move,
    point_to_point,
)
from stewart_common.errors import InputError

HOME = "home"
#: The fastest translation a client may ask for (m/s); rotations scale with it.
MAX_SPEED = DEFAULT_MAX_VELOCITY[0]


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
        scale = 1.0
        if velocity is not None:
            if (
                isinstance(velocity, bool)
                or not isinstance(velocity, (int, float))
                or not 0 < velocity <= MAX_SPEED
            ):
                raise InputError(f"velocity: expected a speed in (0, {MAX_SPEED:g}] m/s, got {velocity!r}")
            scale = velocity / MAX_SPEED
        found = self.model.check(goal)
        if not found:
            raise InputError(f"pose: out of reach: {found}")
        move = point_to_point(
            start, goal, np.array(DEFAULT_MAX_VELOCITY) * scale, np.array(DEFAULT_MAX_ACCELERATION) * scale
        )
        check_move(self.model, move)
        return move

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


def _violation(violation) -> dict:
    return {**violation.to_dict(), "text": str(violation)}
