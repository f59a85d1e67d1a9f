"""Can the platform go there? Leg-length limits, optional joint cone limits and a
singularity margin, checked for one pose or a whole trajectory before anything moves."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.geometry import Geometry
from host.kinematics import (
    POSE_AXES,
    condition_number,
    condition_numbers,
    leg_directions,
    leg_lengths_batch,
    rotations,
)

#: Default largest Jacobian condition number (rotations scaled by the platform radius).
DEFAULT_MAX_CONDITION = 200.0


@dataclass(frozen=True)
class WorkspaceLimits:
    """Limits beyond the geometry's own leg-length range. Angles in radians, measured between
    a leg and the joint's axis (the base's or the platform's +Z); None = not checked.
    `image_margin` (px): how far inside both images every marker's rim must stay, checked
    only where cameras are given (host.reach)."""

    base_cone: float | None = None
    platform_cone: float | None = None
    max_condition: float = DEFAULT_MAX_CONDITION
    image_margin: float = 0.0


#: Limits whose value must stay above the bound (the others must stay below it).
_LOWER_BOUNDS = ("leg_length_min", "image_margin")


@dataclass(frozen=True)
class Violation:
    """One limit a pose breaks: `limit` names it, `leg` is 1-based (None if not per leg);
    for the cameras' view, `marker` (1-based) and `camera` name what left it."""

    limit: str
    leg: int | None
    value: float
    bound: float
    marker: int | None = None
    camera: str | None = None

    @property
    def excess(self) -> float:
        """How far beyond the bound (>= 0; m, rad, px or condition number; NaN if not a number)."""
        return self.bound - self.value if self.limit in _LOWER_BOUNDS else self.value - self.bound

    def to_dict(self) -> dict:
        """Plain values for strict JSON (a number that is not finite becomes None)."""

        def number(value: float) -> float | None:
            return float(value) if math.isfinite(value) else None

        return {
            "limit": self.limit,
            "leg": self.leg,
            "marker": self.marker,
            "camera": self.camera,
            "value": number(self.value),
            "bound": number(self.bound),
            "excess": number(self.excess),
        }

    def __str__(self) -> str:
        who = f"leg {self.leg} " if self.leg is not None else ""
        if self.limit == "condition":
            return f"{who}condition number {self.value:.4g} beyond {self.bound:.4g} (near a singularity)"
        if "cone" in self.limit:
            return f"{who}{self.limit}: {math.degrees(self.value):.3f} deg beyond {math.degrees(self.bound):.3f} deg"
        if self.limit == "marker_facing":
            return f"marker {self.marker} faces away from camera {self.camera}"
        if self.limit == "image_margin":
            return (
                f"marker {self.marker} in camera {self.camera}: {self.value:.1f} px inside the image, "
                f"{self.excess:.3g} px short of image_margin {self.bound:g} px"
            )
        if math.isnan(self.value):
            return f"{who}{self.limit}"
        return (
            f"{who}{self.limit}: {self.value:.6f} m is {abs(self.value - self.bound) * 1e3:.3f} mm beyond "
            f"{self.bound:.6f} m"
        )


def check_pose(geometry: Geometry, pose, limits: WorkspaceLimits = WorkspaceLimits()) -> list[Violation]:
    """Every limit that `pose` violates (empty list: the pose is reachable). The condition
    number is checked only when every other limit holds."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (6,) or not np.all(np.isfinite(pose)):
        return [Violation("pose must be six finite numbers " + ",".join(POSE_AXES), None, math.nan, math.nan)]
    found = length_violations(geometry, leg_lengths_batch(geometry, pose[None, :])[0])
    if limits.base_cone is not None or limits.platform_cone is not None:
        for name, angles, bound in zip(
            ("base_cone", "platform_cone"),
            cone_angles(geometry, pose[None, :]),
            (limits.base_cone, limits.platform_cone),
        ):
            if bound is not None:
                found += [
                    Violation(name, i + 1, float(a), bound) for i, a in enumerate(angles[0]) if a > bound
                ]
    if not found:
        cond = condition_number(geometry, pose)
        if not cond <= limits.max_condition:
            found.append(Violation("condition", None, cond, limits.max_condition))
    return found


def length_violations(geometry: Geometry, lengths) -> list[Violation]:
    """The legs of six lengths (m) outside [leg_length_min, leg_length_max]."""
    found = []
    for i, length in enumerate(lengths):
        if length < geometry.leg_length_min:
            found.append(Violation("leg_length_min", i + 1, float(length), geometry.leg_length_min))
        elif length > geometry.leg_length_max:
            found.append(Violation("leg_length_max", i + 1, float(length), geometry.leg_length_max))
    return found


def cone_angles(geometry: Geometry, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) poses -> angles (rad) between each leg and the base's +Z, and between each leg
    and the platform's +Z, both (N, 6)."""
    _, units = leg_directions(geometry, poses)
    normals = rotations(np.asarray(poses, dtype=float)[:, 3:])[:, :, 2]
    base = np.arccos(np.clip(units[:, :, 2], -1, 1))
    platform = np.arccos(np.clip(np.einsum("nki,ni->nk", units, normals), -1, 1))
    return base, platform


def first_violation(
    geometry: Geometry, poses: np.ndarray, limits: WorkspaceLimits = WorkspaceLimits()
) -> int:
    """Index of the first of (N, 6) finite poses that breaks a limit (N if none), vectorised
    and cheapest first: leg lengths for every pose, joint cones only up to the first pose
    already found, condition numbers (an SVD each) only up to the first after that."""
    lengths = leg_lengths_batch(geometry, poses)
    end = _first_true(
        np.any((lengths < geometry.leg_length_min) | (lengths > geometry.leg_length_max), axis=1), len(poses)
    )
    if limits.base_cone is not None or limits.platform_cone is not None:
        base, platform = cone_angles(geometry, poses[:end])
        broken = np.zeros(end, dtype=bool)
        for angles, bound in ((base, limits.base_cone), (platform, limits.platform_cone)):
            if bound is not None:
                broken |= np.any(angles > bound, axis=1)
        end = _first_true(broken, end)
    return _first_true(~(condition_numbers(geometry, poses[:end]) <= limits.max_condition), end)


def _first_true(mask: np.ndarray, default: int) -> int:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else default
