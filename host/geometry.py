"""The platform's geometry: joint positions, home height, leg limits, markers.

Loaded from (and written to) the geometry YAML file (docs/files.md), validated on load so
that every later computation can trust it. All values SI (metres).
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import numpy as np

from stewart_common.errors import InputError
from stewart_common.files import (
    as_array,
    as_float,
    read_yaml_mapping,
    require,
    warn_misspelt_keys,
    write_yaml,
)

#: Markers closer than this to a line through the others define no orientation (m).
MARKER_MIN_SPREAD = 0.01


@dataclass(frozen=True)
class Geometry:
    """A Stewart platform. Leg i joins base joint i (base frame) to platform joint i
    (platform frame); leg length = leg_length_at_zero[i] + actuator extension s_i."""

    base_joints: np.ndarray  # (6, 3) m, base frame
    platform_joints: np.ndarray  # (6, 3) m, platform frame
    home_height: float  # m
    leg_length_min: float  # m
    leg_length_max: float  # m
    markers: np.ndarray  # (N, 3) m, platform frame, N >= 3
    marker_radius: float  # m
    leg_length_at_zero: np.ndarray  # (6,) m
    source: str = field(default="<geometry>", compare=False)
    #: m: each joint coordinate and leg zero is within ±this of the rig's; None when the file
    #: does not say (host.loop.correction_limits has a default); sets the correction's limits
    tolerance: float | None = None

    @cached_property
    def joint_rows(self) -> tuple[tuple[float, ...], ...]:
        """Per leg (px, py, pz, bx, by, bz) as plain floats (m): the platform joint in the
        platform frame, the base joint in the home frame (z less home_height). Computed once,
        for the float maths of host.kinematics, where numpy's per-call cost would dominate."""
        base = self.base_joints - (0.0, 0.0, self.home_height)
        return tuple(tuple(p) + tuple(b) for p, b in zip(self.platform_joints.tolist(), base.tolist()))

    @cached_property
    def platform_radius(self) -> float:
        """Mean platform-joint radius (m), computed once: the length host.kinematics scales
        rotations by (condition numbers are computed at every point the loop sends)."""
        return float(np.mean(np.linalg.norm(self.platform_joints[:, :2], axis=1)))

    def with_changes(self, **changes) -> Geometry:
        """A copy with some fields replaced (for calibration and simulated errors)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """The file schema (docs/files.md): all seven keys plus leg_length_at_zero, and
        tolerance when it is known."""
        keys = {
            "base_joints": self.base_joints,
            "platform_joints": self.platform_joints,
            "home_height": self.home_height,
            "leg_length_min": self.leg_length_min,
            "leg_length_max": self.leg_length_max,
            "markers": self.markers,
            "marker_radius": self.marker_radius,
            "leg_length_at_zero": self.leg_length_at_zero,
        }
        return keys if self.tolerance is None else {**keys, "tolerance": self.tolerance}


#: The geometry file's own keys (Geometry's fields, to_dict's keys); a file may hold more.
KEYS = tuple(f.name for f in fields(Geometry) if f.name != "source")


def home_leg_lengths(base_joints: np.ndarray, platform_joints: np.ndarray, home_height: float) -> np.ndarray:
    """Leg lengths at the home pose (all zeros), in metres."""
    return np.linalg.norm(platform_joints + [0.0, 0.0, home_height] - base_joints, axis=1)


def geometry_from_dict(data: dict, source: str = "<geometry>") -> Geometry:
    """Validate a parsed geometry mapping; InputError('<source>: <field>: ...') on any fault."""
    warn_misspelt_keys(data, KEYS, source)  # more keys are allowed: other tools may add their own
    base = as_array(require(data, "base_joints", source), "base_joints", source, (6, 3))
    platform = as_array(require(data, "platform_joints", source), "platform_joints", source, (6, 3))
    home_height = as_float(require(data, "home_height", source), "home_height", source, positive=True)
    lmin = as_float(require(data, "leg_length_min", source), "leg_length_min", source, positive=True)
    lmax = as_float(require(data, "leg_length_max", source), "leg_length_max", source, positive=True)
    if lmin >= lmax:
        raise InputError(f"{source}: leg_length_min: must be below leg_length_max ({lmin} >= {lmax})")
    markers = as_array(require(data, "markers", source), "markers", source, (None, 3))
    radius = as_float(require(data, "marker_radius", source), "marker_radius", source, positive=True)
    check_marker_layout(markers, radius, source)
    if data.get("leg_length_at_zero") is None:
        at_zero = home_leg_lengths(base, platform, home_height)
    else:
        at_zero = as_array(data["leg_length_at_zero"], "leg_length_at_zero", source, (6,))
        if np.any(at_zero <= 0):
            raise InputError(f"{source}: leg_length_at_zero: must be > 0")
    tolerance = None
    if data.get("tolerance") is not None:
        tolerance = as_float(data["tolerance"], "tolerance", source, positive=True)
    home = home_leg_lengths(base, platform, home_height)
    outside = np.flatnonzero((home < lmin) | (home > lmax))
    if outside.size:
        i = int(outside[0])
        raise InputError(
            f"{source}: home_height: leg {i + 1} is {home[i]:.4f} m long at home, "
            f"outside [leg_length_min, leg_length_max] = [{lmin}, {lmax}]"
        )
    return Geometry(base, platform, home_height, lmin, lmax, markers, radius, at_zero, source, tolerance)


def check_marker_layout(markers: np.ndarray, radius: float, source: str) -> None:
    """Markers must define a pose (three or more, in one plane, not collinear) and not overlap.
    A symmetric layout is allowed: vision names its markers from a prior pose."""
    if len(markers) < 3:
        raise InputError(f"{source}: markers: need at least 3 markers, got {len(markers)}")
    if np.ptp(markers[:, 2]) > 1e-9:
        raise InputError(
            f"{source}: markers: all markers must lie in one plane parallel to the platform's XY plane"
        )
    centred = markers - markers.mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)
    if spread[1] / math.sqrt(len(markers)) < MARKER_MIN_SPREAD:
        raise InputError(f"{source}: markers: collinear (they cannot define an orientation)")
    distances = np.linalg.norm(markers[:, None, :] - markers[None, :, :], axis=2)
    for i, j in itertools.combinations(range(len(markers)), 2):
        if distances[i, j] < 2 * radius:
            raise InputError(
                f"{source}: markers: markers {i + 1} and {j + 1} overlap (centres {distances[i, j]:.3f} m apart, radius {radius} m)"
            )


def load_geometry(path: str | os.PathLike) -> Geometry:
    """Read and validate a geometry YAML file."""
    return geometry_from_dict(read_yaml_mapping(path), source=str(path))


def save_geometry(geometry: Geometry, path: str | os.PathLike, header: str = "") -> None:
    """Write a geometry file (same schema as the input), atomically."""
    write_yaml(path, geometry.to_dict(), header=header)


def six_six_layout(
    base_radius: float,
    platform_radius: float,
    base_pair_angle: float,
    platform_pair_angle: float,
    home_height: float,
    leg_length_min: float,
    leg_length_max: float,
    markers: np.ndarray,
    marker_radius: float,
    source: str = "<six_six_layout>",
) -> Geometry:
    """The usual 6-6 hexapod: base joints in three pairs centred on 0°, 120°, 240°, platform
    joints in three pairs centred on 60°, 180°, 300°; each pair's joints `*_pair_angle` (rad)
    apart. Leg i joins the base joint and the platform joint that face each other."""
    half_b, half_p = base_pair_angle / 2, platform_pair_angle / 2
    third = 2 * math.pi / 3
    base_angles = [k * third + sign * half_b for k in range(3) for sign in (-1, 1)]
    platform_angles = [k * third + sign * (math.pi / 3 - half_p) for k in range(3) for sign in (-1, 1)]

    def ring(radius: float, angles: list) -> np.ndarray:
        return np.array([[radius * math.cos(a), radius * math.sin(a), 0.0] for a in angles])

    return geometry_from_dict(
        {
            "base_joints": ring(base_radius, base_angles),
            "platform_joints": ring(platform_radius, platform_angles),
            "home_height": home_height,
            "leg_length_min": leg_length_min,
            "leg_length_max": leg_length_max,
            "markers": np.asarray(markers, dtype=float),
            "marker_radius": marker_radius,
        },
        source,
    )
