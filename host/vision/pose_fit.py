"""The platform's pose from measured marker centres (base frame): least squares over all
N >= 3 markers (Kabsch/Horn) and the paper's own intersection method (its §3.3).

Both return a pose relative to home and the rigid-fit residual: the RMS
distance (m) between the measured markers and the layout placed at that pose.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.linalg.lapack import dgesdd

from host.geometry import Geometry
from host.kinematics import euler_from_rotation, rotation
from stewart_common.errors import JobError

METHODS = ("lsq", "paper")


class PoseFitError(JobError):
    """The markers given cannot define a pose (fewer than three, or collinear)."""


def rigid_transform(model: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising sum |R model_i + t - measured_i|^2 with det R = +1 (Kabsch/Horn).
    PoseFitError for points that are not finite (LAPACK's SVD never returns on an infinity).
    The SVD is LAPACK's, called directly: numpy's wrapper costs three times as much for 3x3;
    the means, the covariance and t on floats (the few markers of a pose: 15 us, not 22)."""
    (a0, a1, a2), (b0, b1, b2), covariance = _means_and_covariance(model.tolist(), measured.tolist())
    if not math.isfinite(sum(covariance)):
        raise PoseFitError("the measured marker positions are not finite")
    u, _, vt, info = dgesdd(np.array(covariance).reshape(3, 3))
    if info != 0:
        raise PoseFitError(f"the markers' singular value decomposition failed (LAPACK info {info})")
    rot = u @ vt
    if _determinant(rot) < 0.0:
        rot = (u * (1.0, 1.0, -1.0)) @ vt
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot.ravel().tolist()
    return rot, np.array(
        [
            b0 - (r00 * a0 + r01 * a1 + r02 * a2),
            b1 - (r10 * a0 + r11 * a1 + r12 * a2),
            b2 - (r20 * a0 + r21 * a1 + r22 * a2),
        ]
    )


def _means_and_covariance(
    model: list, measured: list
) -> tuple[tuple[float, ...], tuple[float, ...], list[float]]:
    """(mean of model, mean of measured, the 3x3 sum of (measured_i - its mean)(model_i - its
    mean)^T row by row) of points given as lists of (x, y, z)."""
    n = len(model)
    a0, a1, a2 = (sum(column) / n for column in zip(*model))
    b0, b1, b2 = (sum(column) / n for column in zip(*measured))
    c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
    for (x, y, z), (u, v, w) in zip(model, measured):
        x, y, z, u, v, w = x - a0, y - a1, z - a2, u - b0, v - b1, w - b2
        c00, c01, c02 = c00 + u * x, c01 + u * y, c02 + u * z
        c10, c11, c12 = c10 + v * x, c11 + v * y, c12 + v * z
        c20, c21, c22 = c20 + w * x, c21 + w * y, c22 + w * z
    return (a0, a1, a2), (b0, b1, b2), [c00, c01, c02, c10, c11, c12, c20, c21, c22]


def _determinant(matrix: np.ndarray) -> float:
    """det of a 3x3 matrix, on floats (np.linalg.det costs more than the SVD for 3x3)."""
    a, b, c, d, e, f, g, h, i = matrix.ravel().tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def fit_residual(rot: np.ndarray, translation: np.ndarray, model: np.ndarray, measured: np.ndarray) -> float:
    """RMS distance (m) between measured points and the model placed by (R, t), on floats."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot.ravel().tolist()
    t0, t1, t2 = translation.tolist()
    total = 0.0
    for (x, y, z), (u, v, w) in zip(model.tolist(), measured.tolist()):
        ex, ey = r00 * x + r01 * y + r02 * z + t0 - u, r10 * x + r11 * y + r12 * z + t1 - v
        ez = r20 * x + r21 * y + r22 * z + t2 - w
        total += ex * ex + ey * ey + ez * ez
    return math.sqrt(total / len(model))


def pose_from_transform(rot: np.ndarray, translation: np.ndarray, home_height: float) -> np.ndarray:
    """Platform -> base (R, t) to a pose relative to home (6,)."""
    return np.array([translation[0], translation[1], translation[2] - home_height, *euler_from_rotation(rot)])


def fit_lsq(geometry: Geometry, ids: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, float]:
    """(pose (6,), residual m) by least squares over markers `ids` measured at `measured` (M, 3)."""
    _check_count(ids)
    model = geometry.markers[ids]
    rot, translation = rigid_transform(model, measured)
    return pose_from_transform(rot, translation, geometry.home_height), fit_residual(
        rot, translation, model, measured
    )


def fit_paper(geometry: Geometry, ids: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, float]:
    """(pose (6,), residual m) by the paper's §3.3 method, from three of the markers.

    The lines through pairs of markers cross the platform's X axis at P4, P5 and its Y axis
    at P6 (eqs. 21-23: each crossing divides its segment in a ratio known from the layout);
    the origin O_d lies on P4P5; beta and theta follow from O_dP5 (eq. 24), alpha from O_dP6
    (eq. 25), the translation from P1 (eq. 26); theta by atan2, the same as the paper's
    arcsin within its +-90 deg but without its loss of precision. With the paper's layout the crossings are on
    P2P3 and P1P3; for any other layout the best-conditioned pairs are taken. Of N > 3 markers,
    the three spanning the largest triangle are used (the paper has exactly three).
    """
    _check_count(ids)
    chosen = _largest_triangle(geometry.markers[ids])
    design = geometry.markers[ids][chosen]
    points = measured[chosen]
    x_axis = _axis_crossings(design, points, axis=1)  # points with design y = 0
    y_axis = _axis_crossings(design, points, axis=0)  # points with design x = 0
    if len(x_axis) < 2 or not y_axis:
        raise PoseFitError("paper method: the marker layout's lines do not cross the platform's X and Y axes")
    (x4, p4), (x5, p5) = _farthest_pair(x_axis)
    y6, p6 = max(y_axis, key=lambda item: abs(item[0]))
    origin = p4 + (p5 - p4) * (0.0 - x4) / (x5 - x4)  # O_d: the point of the X axis with x = 0
    if abs(x5) < abs(x4):
        x5, p5 = x4, p4
    v5 = p5 - origin  # = R (x5, 0, 0): eq. (24)
    v6 = p6 - origin  # = R (0, y6, 0): eq. (25)
    beta = np.arcsin(np.clip(-v5[2] / x5, -1.0, 1.0))
    theta = np.arctan2(v5[1], v5[0]) if x5 > 0 else np.arctan2(-v5[1], -v5[0])
    alpha = np.arcsin(np.clip(v6[2] / (np.cos(beta) * y6), -1.0, 1.0))
    rot = rotation(alpha, beta, theta)
    translation = points[0] - rot @ design[0]  # eq. (26)
    pose = np.array(
        [translation[0], translation[1], translation[2] - geometry.home_height, alpha, beta, theta]
    )
    return pose, fit_residual(rot, translation, geometry.markers[ids], measured)


def fit(method: str, geometry: Geometry, ids: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, float]:
    """Dispatch to fit_lsq or fit_paper by name."""
    if method == "paper":
        return fit_paper(geometry, ids, measured)
    return fit_lsq(geometry, ids, measured)


def _check_count(ids: np.ndarray) -> None:
    if len(ids) < 3:
        raise PoseFitError(f"need at least 3 markers to fit a pose, got {len(ids)}")


def _largest_triangle(design: np.ndarray) -> list[int]:
    def area(tri):
        a, b, c = design[list(tri)]
        return np.linalg.norm(np.cross(b - a, c - a))

    return list(max(itertools.combinations(range(len(design)), 3), key=area))


def _axis_crossings(design: np.ndarray, points: np.ndarray, axis: int) -> list[tuple[float, np.ndarray]]:
    """Where the lines through marker pairs cross design coordinate `axis` = 0: (the other
    design coordinate there, the measured point there), eqs. (21)-(23). Pairs nearly
    parallel to the axis are skipped."""
    other = 1 - axis
    crossings = []
    for i, j in itertools.combinations(range(3), 2):
        a, b = design[i, axis], design[j, axis]
        if abs(a - b) < 1e-6 * (abs(a) + abs(b) + 1e-9) or abs(a - b) < 1e-9:
            continue
        fraction = a / (a - b)  # |P_i P_k| / |P_i P_j| with lambda = fraction / (1 - fraction)
        if not -2.0 <= fraction <= 3.0:
            continue
        crossings.append(
            (
                design[i, other] + fraction * (design[j, other] - design[i, other]),
                points[i] + fraction * (points[j] - points[i]),
            )
        )
    return crossings


def _farthest_pair(crossings: list[tuple[float, np.ndarray]]):
    return max(itertools.combinations(crossings, 2), key=lambda pair: abs(pair[0][0] - pair[1][0]))
