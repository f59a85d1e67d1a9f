"""Reachability queries for a controller: can the platform be at a pose (legs, joint cones,
singularity margin and, with cameras, every marker inside both images), and how far it can
travel along one pose axis before the first limit stops it. `Reachability` is the one model
of it that every check uses. Pure maths; SI units (m, rad), image distances in pixels."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.frames import Frames, frames_to_home
from host.geometry import Geometry
from host.kinematics import POSE_AXES, rotations
from host.vision.eccentricity import unit_circle
from host.workspace import Violation, WorkspaceLimits, check_pose, first_violation
from stewart_common.errors import InputError

#: Points on each marker's rim projected for the view check.
RIM_POINTS = 16
#: Bisection ends when the bracket is this narrow: 1 um, 1 urad.
RESOLUTION = (1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6)
#: The scan for the first limit steps this far (m, rad); a limit crossed and left again
#: within one step (a region thinner than 2 mm / 2 mrad) is not seen.
SCAN_STEP = (0.002, 0.002, 0.002, 0.002, 0.002, 0.002)
#: Default travel searched each way (m, rad).
MAX_TRAVEL = (1.0, 1.0, 1.0, math.pi, math.pi, math.pi)


@dataclass(frozen=True)
class Reach:
    """The answer for one pose: reachable, or every limit it breaks (each with `excess`)."""

    violations: tuple[Violation, ...]

    @property
    def reachable(self) -> bool:
        return not self.violations

    def __bool__(self) -> bool:
        return self.reachable

    def __str__(self) -> str:
        return "reachable" if self.reachable else "; ".join(map(str, self.violations))

    def to_dict(self) -> dict:
        """Plain values for strict JSON."""
        return {"reachable": self.reachable, "violations": [v.to_dict() for v in self.violations]}


def view_margins(geometry: Geometry, poses: np.ndarray, cameras) -> tuple[np.ndarray, np.ndarray]:
    """For (N, 6) poses (home convention), per camera and marker: whether the camera sees the
    marker's front with its whole rim in front of the lens, and the rim's smallest distance
    inside the image (px; 16 rim points projected with the cameras' lens model). Both
    (N, cameras, markers)."""
    poses = np.asarray(poses, dtype=float)
    matrices = rotations(poses[:, 3:])
    origins = poses[:, :3] + (0.0, 0.0, geometry.home_height)
    centres = np.einsum("nij,mj->nmi", matrices, geometry.markers) + origins[:, None, :]
    ring = np.einsum("nij,cj->nci", matrices[:, :, :2], unit_circle(RIM_POINTS) * geometry.marker_radius)
    rims = (centres[:, :, None, :] + ring[:, None, :, :]).reshape(-1, 3)
    shape = (len(poses), len(geometry.markers), RIM_POINTS)
    far_corner = np.array(cameras.image_size) - 1.0
    projected = cameras.project_rigid(rims, np.eye(3), np.zeros(3))  # (2, points, 2): no Jacobians
    seen, inside = [], []
    for camera, pixels in zip(cameras.views, projected):
        front = np.einsum("nmi,ni->nm", camera.centre - centres, matrices[:, :, 2]) > 0
        seen.append(front & np.all((camera.to_camera(rims)[:, 2] > 0).reshape(shape), axis=2))
        pixels = pixels.reshape(*shape, 2)
        inside.append(np.min(np.minimum(pixels, far_corner - pixels), axis=(2, 3)))
    return np.stack(seen, axis=1), np.stack(inside, axis=1)


def view_violations(geometry: Geometry, pose, cameras, margin: float = 0.0) -> list[Violation]:
    """Markers that leave a camera's view at `pose` (home convention): facing away from the
    camera (marker_facing) or closer than `margin` px to the image edge (image_margin, value:
    the rim's smallest distance inside, px); see view_margins."""
    seen, inside = (
        values[0] for values in view_margins(geometry, np.asarray(pose, dtype=float)[None, :], cameras)
    )
    found = []
    for c, camera in enumerate(cameras.views):
        for m in range(len(geometry.markers)):
            if not seen[c, m]:
                found.append(
                    Violation("marker_facing", None, math.nan, margin, marker=m + 1, camera=camera.name)
                )
            elif inside[c, m] < margin:
                found.append(
                    Violation(
                        "image_margin", None, float(inside[c, m]), margin, marker=m + 1, camera=camera.name
                    )
                )
    return found


def reachable(geometry: Geometry, pose, limits: WorkspaceLimits = WorkspaceLimits(), cameras=None) -> Reach:
    """Whether the platform can be at `pose` (home convention, (6,)): leg lengths, joint cones
    and singularity margin (host.workspace.check_pose) and, with `cameras`
    (host.vision.cameras.StereoCameras), every marker inside both images by
    `limits.image_margin` px."""
    pose = np.asarray(pose, dtype=float)
    found = check_pose(geometry, pose, limits)
    if cameras is not None and pose.shape == (6,) and np.all(np.isfinite(pose)):
        found += view_violations(geometry, pose, cameras, limits.image_margin)
    return Reach(tuple(found))


@dataclass(frozen=True)
class Reachability:
    """Where the platform may be sent, the one model every check uses: `limits` and `reachable`
    (the command line, the client, the API), the serve planner and the dashboard's jog, the
    control process's re-check of every move and check_motion's (host.trajectory.check_move).

    A pose is reachable when its legs are within their stroke, the joint cones and the
    singularity margin hold (`workspace`) and, with `cameras`, every marker is inside both
    images by `workspace.image_margin` px. Vision accepts every such pose: its plausibility
    check (host.vision.meter.implausibility) refuses only a pose that puts a leg more than
    `Limits.max_stroke_excess` beyond the same stroke, so closed loop holds wherever this
    model lets the platform go."""

    geometry: Geometry
    workspace: WorkspaceLimits = WorkspaceLimits()
    cameras: object = None  # host.vision.cameras.StereoCameras, or None: no view check

    def check(self, pose) -> Reach:
        """Whether the platform can be at `pose` (home convention, (6,)); see `reachable`."""
        return reachable(self.geometry, pose, self.workspace, self.cameras)

    def check_path(self, poses: np.ndarray) -> tuple[int, Reach] | None:
        """The first of (N, 6) poses that is not reachable, with why, or None when all are."""
        poses = np.asarray(poses, dtype=float)
        first_from = _first_unreachable(self.geometry, poses, self.workspace, self.cameras)
        index = first_from(0)
        while index < len(poses):
            found = self.check(poses[index])
            if not found:
                return index, found
            index = first_from(index + 1)  # at a bound, rounded differently one pose at a time: go on
        return None

    def travel(
        self, axis, from_pose, frames: Frames | None = None, max_travel: float | None = None
    ) -> AxisLimits:
        """The travel along one axis from `from_pose` to the first limit each way; see `limits`."""
        return limits(self.geometry, axis, from_pose, self.workspace, self.cameras, frames, max_travel)


@dataclass(frozen=True)
class Travel:
    """How far (>= 0, m or rad) the pose can move one way along an axis, and the limit met
    just beyond (None: nothing within the travel searched)."""

    distance: float
    stop: Violation | None

    def to_dict(self) -> dict:
        """Plain values for strict JSON."""
        return {"distance": self.distance, "stop": None if self.stop is None else self.stop.to_dict()}


@dataclass(frozen=True)
class AxisLimits:
    """The travel both ways along `axis` from `start`, and the axis range it makes."""

    axis: str
    start: float
    negative: Travel
    positive: Travel

    @property
    def low(self) -> float:
        return self.start - self.negative.distance

    @property
    def high(self) -> float:
        return self.start + self.positive.distance

    def to_dict(self) -> dict:
        """Plain values for strict JSON."""
        return {
            "axis": self.axis,
            "start": self.start,
            "low": self.low,
            "high": self.high,
            "negative": self.negative.to_dict(),
            "positive": self.positive.to_dict(),
        }


def limits(
    geometry: Geometry,
    axis,
    from_pose,
    workspace: WorkspaceLimits = WorkspaceLimits(),
    cameras=None,
    frames: Frames | None = None,
    max_travel: float | None = None,
) -> AxisLimits:
    """The travel along one pose axis (name or index 0..5), the other five held, from
    `from_pose` to the first limit each way (see `reachable`), to 1 um / 1 urad by
    bisection after a scan in 2 mm / 2 mrad steps up to `max_travel` (default 1 m, pi rad).
    With `frames`, `from_pose` and the axis are in those frames (an angle then turns about
    the pivot). A start pose that is not reachable gives zero travel, stopped by its limit."""
    index = _axis_index(axis)
    start = np.asarray(from_pose, dtype=float)
    if start.shape != (6,) or not np.all(np.isfinite(start)):
        raise InputError(f"limits: from_pose: expected six finite numbers {','.join(POSE_AXES)}")
    reach_limit = MAX_TRAVEL[index] if max_travel is None else float(max_travel)
    if not reach_limit > 0:
        raise InputError(f"limits: max_travel: must be > 0, got {max_travel}")

    def poses_at(offsets: np.ndarray) -> np.ndarray:
        moved = np.repeat(start[None, :], len(offsets), axis=0)
        moved[:, index] += offsets
        if frames is None:
            return moved
        return np.array([frames_to_home(pose, frames, geometry.home_height) for pose in moved])

    def check(offset: float) -> Reach:
        return reachable(geometry, poses_at(np.array([offset]))[0], workspace, cameras)

    here = check(0.0)
    if not here:
        stopped = Travel(0.0, here.violations[0])
        return AxisLimits(POSE_AXES[index], float(start[index]), stopped, stopped)
    scan = np.minimum(
        np.arange(1, math.ceil(reach_limit / SCAN_STEP[index]) + 1) * SCAN_STEP[index], reach_limit
    )
    negative, positive = (
        _travel(
            check,
            sign * scan,
            _first_unreachable(geometry, poses_at(sign * scan), workspace, cameras),
            RESOLUTION[index],
        )
        for sign in (-1.0, 1.0)
    )
    return AxisLimits(POSE_AXES[index], float(start[index]), negative, positive)


def _first_unreachable(geometry: Geometry, poses: np.ndarray, workspace: WorkspaceLimits, cameras):
    """A function of k: the index of the first of (N, 6) poses from k on that `reachable`
    would refuse (N if none), found for all of them at once."""

    def first_from(k: int) -> int:
        end = k + first_violation(geometry, poses[k:], workspace)
        if cameras is not None:
            seen, inside = view_margins(geometry, poses[k:end], cameras)
            hidden = np.flatnonzero(~np.all(seen & (inside >= workspace.image_margin), axis=(1, 2)))
            end = k + int(hidden[0]) if hidden.size else end
        return end

    return first_from


def _travel(check, offsets: np.ndarray, first_from, resolution: float) -> Travel:
    """Along the scan `offsets` to the first unreachable one (first_from, vectorised,
    confirmed by `check`), then bisection between it and the offset before."""
    index = first_from(0)
    while index < len(offsets):
        found = check(offsets[index])
        if not found:
            good, bad = (0.0 if index == 0 else float(offsets[index - 1])), float(offsets[index])
            while abs(bad - good) > resolution:
                middle = 0.5 * (good + bad)
                at_middle = check(middle)
                if at_middle:
                    good = middle
                else:
                    bad, found = middle, at_middle
            return Travel(abs(good), found.violations[0])
        index = first_from(index + 1)  # at a bound, rounded differently one pose at a time: go on
    return Travel(float(abs(offsets[-1])), None)


def _axis_index(axis) -> int:
    if isinstance(axis, str) and axis in POSE_AXES:
        return POSE_AXES.index(axis)
    if isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < 6:
        return int(axis)
    raise InputError(f"limits: axis: expected one of {', '.join(POSE_AXES)} (or 0..5), got {axis!r}")
