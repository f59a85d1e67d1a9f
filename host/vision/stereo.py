"""Stereo correspondence and marker identity: which left blob, which right blob, which marker.

Candidate pairs satisfy the epipolar constraint; each is triangulated; the markers are then
named by the known layout (the paper's "relative positions"): the assignment of markers to
candidate points whose mutual distances best match the layout's, with every blob used at most
once. Up to N - 3 markers may be missing (hidden in a view); blobs matching nothing
(reflections, spurious candidates) are left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.vision.cameras import StereoCameras

#: Epipolar distance (px) under which a left and a right blob may be the same marker. Wide
#: enough for the uncorrected eccentricity bias (about 1 px) and calibration errors.
EPIPOLAR_TOLERANCE = 4.0
#: Largest difference (m) between a measured and a layout distance in an accepted assignment.
DISTANCE_TOLERANCE = 0.012


@dataclass(frozen=True)
class Assignment:
    """Marker k is left blob `left[k]` and right blob `right[k]` (-1: not found), and the
    triangulated points (N, 3) (NaN where not found)."""

    left: np.ndarray
    right: np.ndarray
    points: np.ndarray
    distance_error: float  # worst |measured - layout| distance, m


def candidate_pairs(cameras: StereoCameras, left_norm: np.ndarray, right_norm: np.ndarray,
                    tolerance: float = EPIPOLAR_TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """(pairs (C, 2) of (left index, right index), points (C, 3)) satisfying the epipolar
    constraint and in front of both cameras."""
    if len(left_norm) == 0 or len(right_norm) == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3))
    distances = cameras.epipolar_distances(left_norm, right_norm)
    pairs = np.argwhere(distances < tolerance)
    if len(pairs) == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3))
    points = cameras.triangulate(left_norm[pairs[:, 0]], right_norm[pairs[:, 1]])
    in_front = np.ones(len(pairs), bool)
    for camera in cameras.views:
        in_front &= camera.to_camera(points)[:, 2] > 0
    return pairs[in_front], points[in_front]


def identify(layout: np.ndarray, pairs: np.ndarray, points: np.ndarray,
             tolerance: float = DISTANCE_TOLERANCE) -> Assignment | None:
    """The assignment of the layout's N markers to candidate points with the most markers
    found (at least 3, at most N - 3 missing) and then the least squared distance error;
    None when there is none within `tolerance`."""
    n = len(layout)
    layout_distances = np.linalg.norm(layout[:, None] - layout[None, :], axis=2)
    point_distances = np.linalg.norm(points[:, None] - points[None, :], axis=2)
    allowed_missing = n - 3
    best: tuple | None = None
    chosen: list[int] = []

    def search(k: int, missing: int, cost: float, worst: float) -> None:
        nonlocal best
        if k == n:
            key = (missing, cost)
            if best is None or key < best[0]:
                best = (key, list(chosen), worst)
            return
        if best is not None and (missing, cost) > best[0] and missing >= best[0][0]:
            return
        for c in range(len(points)):
            if any(c == d or pairs[c, 0] == pairs[d, 0] or pairs[c, 1] == pairs[d, 1] for d in chosen if d >= 0):
                continue
            errors = [abs(point_distances[c, d] - layout_distances[k, j]) for j, d in enumerate(chosen) if d >= 0]
            if errors and max(errors) > tolerance:
                continue
            chosen.append(c)
            search(k + 1, missing, cost + sum(e * e for e in errors), max([worst, *errors]))
            chosen.pop()
        if missing < allowed_missing:
            chosen.append(-1)
            search(k + 1, missing + 1, cost, worst)
            chosen.pop()

    search(0, 0, 0.0, 0.0)
    if best is None:
        return None
    found = np.array(best[1])
    left = np.where(found >= 0, pairs[np.maximum(found, 0), 0], -1) if len(pairs) else np.full(n, -1)
    right = np.where(found >= 0, pairs[np.maximum(found, 0), 1], -1) if len(pairs) else np.full(n, -1)
    marker_points = np.full((n, 3), np.nan)
    marker_points[found >= 0] = points[found[found >= 0]]
    return Assignment(left, right, marker_points, float(best[2]))
