"""Reachability queries for a controller: can the platform be at a pose (legs, joint cones,
singularity margin and, with cameras, every marker inside both images), and how far it can
travel along one pose axis before the first limit stops it. Pure maths; SI units (m, rad),
image distances in pixels."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.errors import InputError
from host.frames import Frames, frames_to_home
from host.geometry import Geometry
from host.kinematics import POSE_AXES
from host.vision.eccentricity import facing, marker_outlines
from host.workspace import Violation, WorkspaceLimits, check_pose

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


def view_violations(geometry: Geometry, pose, cameras, margin: float = 0.0) -> list[Violation]:
    """Markers that leave a camera's view at `pose` (home convention): facing away from the
    camera, or a rim point (16 per marker, projected with the camera's lens model) closer
    than `margin` px to the image edge (value: the rim's smallest distance inside, px)."""
    centres, outlines, normals = marker_outlines(geometry, pose, RIM_POINTS)
    width, height = cameras.image_size
    found = []
    rims = outlines.reshape(-1, 3)
    for camera in cameras.views:
        in_front = np.all(camera.to_camera(rims)[:, 2].reshape(len(centres), -1) > 0, axis=1)
        seen = facing(camera, centres, normals) & in_front
        pixels = camera.project(rims).reshape(len(centres), -1, 2)
        inside = np.min(np.minimum(pixels, np.array([width - 1, height - 1]) - pixels), axis=(1, 2))
        for index in range(len(centres)):
            if not seen[index]:
                found.append(Violation("marker_facing", None, math.nan, margin, marker=index + 1, camera=camera.name))
            elif inside[index] < margin:
                found.append(Violation("image_margin", None, float(inside[index]), margin, marker=index + 1, camera=camera.name))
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
class Travel:
    """How far (>= 0, m or rad) the pose can move one way along an axis, and the limit met
    just beyond (None: nothing within the travel searched)."""

    distance: float
    stop: Violation | None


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

    def check(offset: float) -> Reach:
        moved = start.copy()
        moved[index] += offset
        pose = moved if frames is None else frames_to_home(moved, frames, geometry.home_height)
        return reachable(geometry, pose, workspace, cameras)

    here = check(0.0)
    if not here:
        stopped = Travel(0.0, here.violations[0])
        return AxisLimits(POSE_AXES[index], float(start[index]), stopped, stopped)
    negative, positive = (
        _travel(check, sign, SCAN_STEP[index], RESOLUTION[index], reach_limit) for sign in (-1.0, 1.0)
    )
    return AxisLimits(POSE_AXES[index], float(start[index]), negative, positive)


def _travel(check, sign: float, step: float, resolution: float, reach_limit: float) -> Travel:
    """Scan out in `step`s to the first unreachable offset, then bisect the bracket."""
    good = 0.0
    while good < reach_limit:
        trial = min(good + step, reach_limit)
        found = check(sign * trial)
        if not found:
            bad = trial
            while bad - good > resolution:
                middle = 0.5 * (good + bad)
                at_middle = check(sign * middle)
                if at_middle:
                    good = middle
                else:
                    bad, found = middle, at_middle
            return Travel(good, found.violations[0])
        good = trial
    return Travel(reach_limit, None)


def _axis_index(axis) -> int:
    if isinstance(axis, str) and axis in POSE_AXES:
        return POSE_AXES.index(axis)
    if isinstance(axis, (int, np.integer)) and not isinstance(axis, bool) and 0 <= axis < 6:
        return int(axis)
    raise InputError(f"limits: axis: expected one of {', '.join(POSE_AXES)} (or 0..5), got {axis!r}")
