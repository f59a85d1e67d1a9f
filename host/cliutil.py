"""Small helpers shared by the command-line tools: vectors from the command line, poses
as JSON objects and as human tables (mm, degrees), the correction's settings from --gain and
--max-correction."""

from __future__ import annotations

import math

import numpy as np

from host.kinematics import POSE_AXES
from stewart_common.errors import InputError


def parse_vector(text: str, count: int, option: str) -> np.ndarray:
    """'a,b,c' -> float array of `count` finite numbers, or InputError naming the option."""
    try:
        values = np.array([float(part) for part in text.split(",")])
    except ValueError:
        raise InputError(f"{option}: expected {count} comma-separated numbers, got {text!r}") from None
    if values.shape != (count,):
        raise InputError(f"{option}: expected {count} comma-separated numbers, got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{option}: values must be finite, got {text!r}")
    return values


def parse_pose(text: str, option: str = "--pose") -> np.ndarray:
    """'x,y,z,alpha,beta,theta' in metres and radians -> (6,)."""
    return parse_vector(text, 6, option)


def pose_to_dict(pose) -> dict:
    """(6,) -> {"x":..,"y":..,"z":..,"alpha":..,"beta":..,"theta":..} (SI)."""
    return {axis: float(value) for axis, value in zip(POSE_AXES, pose)}


def pose_from_dict(data: dict, source: str) -> np.ndarray:
    """Inverse of pose_to_dict, with an InputError naming a missing axis."""
    try:
        return np.array([float(data[axis]) for axis in POSE_AXES])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{source}: expected a pose with keys {', '.join(POSE_AXES)}") from None


def format_pose(pose) -> str:
    """A pose for people: mm and degrees."""
    x, y, z, alpha, beta, theta = pose
    return (
        f"x {x * 1e3:+9.4f} mm  y {y * 1e3:+9.4f} mm  z {z * 1e3:+9.4f} mm  "
        f"alpha {math.degrees(alpha):+8.4f}°  beta {math.degrees(beta):+8.4f}°  theta {math.degrees(theta):+8.4f}°"
    )


def describe_residual(residual) -> tuple[str, str]:
    """What a correction leaves uncorrected, for people, by part: ('0.012 mm (x +0.010 y -0.006
    z +0.002)', '1.92 mrad (x +0.21 y -1.9 z +0.12)'), from (6,) translation m and rotation
    vector rad (base frame), as the correction's JSON "residual" gives it by pose axis."""
    values = [float(v) for v in residual]
    parts = []
    for size, unit, (x, y, z) in ((1e3, "mm", values[:3]), (1e3, "mrad", values[3:])):
        each = f"x {x * size:+.3g} y {y * size:+.3g} z {z * size:+.3g}"
        parts.append(f"{math.hypot(x, y, z) * size:.3g} {unit} ({each})")
    return parts[0], parts[1]


def corrector_settings(gain: float | None):
    """host.loop.correction.CorrectorSettings with --gain (None: the default gain);
    InputError outside (0, 1]."""
    from host.loop.correction import CorrectorSettings

    if gain is None:
        return CorrectorSettings()
    if not 0 < gain <= 1:
        raise InputError(f"--gain: must be in (0, 1], got {gain}")
    return CorrectorSettings(gain=gain)


def max_correction(text: str | None) -> tuple[float, float] | None:
    """--max-correction 'M,RAD' -> (m, rad), both > 0; None when not given (the limits then
    come from the rig's tolerance)."""
    if text is None:
        return None
    limits = parse_vector(text, 2, "--max-correction")
    if not np.all(limits > 0):
        raise InputError(f"--max-correction: translation (m) and rotation (rad) must be > 0, got {text!r}")
    return float(limits[0]), float(limits[1])
