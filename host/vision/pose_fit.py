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

from common.errors import JobError
from host.geometry import Geometry
from host.kinematics import euler_from_rotation, rotation

METHODS = ("lsq", "paper")


class PoseFitError(JobError):
    """The markers given cannot define a pose (fewer than three, or collinear)."""


def rigid_transform(model: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising sum |R model_i + t - measured_i|^2 with det R = +1 (Kabsch/Horn).
    PoseFitError for points that are not finite (LAPACK's SVD never returns on an infinity).
    The SVD is LAPACK's, called directly: numpy's wrapper costs three times as much for 3x3."""
    model_mean, measured_mean = model.sum(axis=0) / len(model), measured.sum(axis=0) / len(measured)
    covariance = (measured - measured_mean).T @ (model - model_mean)
    if not math.isfinite(covariance.sum()):
        raise PoseFitError("the measured marker positions are not finite")
    u, _, vt, info = dgesdd(covariance)
    if info != 0:
        raise PoseFitError(f"the markers' singular value decomposition failed (LAPACK info {info})")
    rot = u @ vt
    if _determinant(rot) < 0.0:
        rot = (u * (1.0, 1.0, -1.0)) @ vt
    return rot, measured_mean - rot @ model_mean


def _determinant(matrix: np.ndarray) -> float:
    """det of a 3x3 matrix, on floats (np.linalg.det costs more than the SVD for 3x3)."""
    a, b, c, d, e, f, g, h, i = matrix.ravel().tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def fit_residual(rot: np.ndarray, translation: np.ndarray, model: np.ndarray, measured: np.ndarray) -> float:
    """RMS distance (m) between measured points and the model placed by (R, t)."""
    error = model @ rot.T + (translation - measured)
    return math.sqrt(float(np.einsum("ij,ij->", error, error)) / len(error))


def pose_from_transform(rot: np.ndarray, translation: np.ndarray, home_height: float) -> np.ndarray:
    """Platform -> base (R, t) to a pose relative to home (6,)."""
    return np.array([translation[0], translation[1], translation[2] - home_height, *euler_from_rotation(rot)])


def fit_lsq(geometry: Geometry, ids: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, float]:
    """(pose (6,), residual m) by least squares over markers `ids` measured at `measured` (M, 3)."""
    _check_count(ids)
    model = geometry.markers[ids]
    rot, translation = rigid_transform(model, measured)
    return pose_from_transform(rot, translation, geometry.home_height), fit_residual(rot, translation, model, measured)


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
    pose = np.array([translation[0], translation[1], translation[2] - geometry.home_height, alpha, beta, theta])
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
        crossings.append((design[i, other] + fraction * (design[j, other] - design[i, other]),
                          points[i] + fraction * (points[j] - points[i])))
    return crossings


def _farthest_pair(crossings: list[tuple[float, np.ndarray]]):
    return max(itertools.combinations(crossings, 2), key=lambda pair: abs(pair[0][0] - pair[1][0]))
