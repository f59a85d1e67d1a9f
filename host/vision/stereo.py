"""Stereo correspondence and marker identity: which left blob, which right blob, which marker.

Candidate pairs satisfy the epipolar constraint; each is triangulated; the markers are then
named by the known layout (the paper's "relative positions"): the assignment of markers to
candidate points whose mutual distances best match the layout's, with every blob used at most
once. Up to N - 3 markers may be missing (hidden in a view); blobs matching nothing
(reflections, spurious candidates) are left out. When distances cannot name the markers (a
symmetric layout), the naming nearest a prior pose does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.vision.cameras import StereoCameras

#: Epipolar distance (px) under which a left and a right blob may be the same marker. Wide
#: enough for the uncorrected eccentricity bias (about 1 px) and calibration errors.
EPIPOLAR_TOLERANCE = 4.0
#: Largest difference (m) between a measured and a layout distance in an accepted assignment.
DISTANCE_TOLERANCE = 0.012
#: A prior pose decides between namings of a symmetric layout when the nearest naming is at
#: least this many times nearer to it than the next.
PRIOR_DECISION = 2.0


@dataclass(frozen=True)
class Assignment:
    """Marker k is left blob `left[k]` and right blob `right[k]` (-1: not found), and the
    triangulated points (N, 3) (NaN where not found)."""

    left: np.ndarray
    right: np.ndarray
    points: np.ndarray
    distance_error: float  # worst |measured - layout| distance, m


def candidate_pairs(
    cameras: StereoCameras,
    left_norm: np.ndarray,
    right_norm: np.ndarray,
    tolerance: float = EPIPOLAR_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """(pairs (C, 2) of (left index, right index), points (C, 3)) satisfying the epipolar
    constraint and in front of both cameras."""
    if len(left_norm) == 0 or len(right_norm) == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3))
    distances = cameras.epipolar_distances(left_norm, right_norm)
    pairs = np.argwhere(distances < tolerance)
    if len(pairs) == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3))
    points = cameras.triangulate(left_norm[pairs[:, 0]], right_norm[pairs[:, 1]])
    depths = [points @ camera.R[2] + camera.t[2] for camera in cameras.views]  # m, along each optical axis
    in_front = (depths[0] > 0) & (depths[1] > 0)
    return pairs[in_front], points[in_front]


class MarkerAmbiguity(ValueError):
    """The markers' distances fit more than one naming of the points, and no prior pose tells
    which (a symmetric layout, e.g. three markers 120 degrees apart)."""


def identify(
    layout: np.ndarray,
    pairs: np.ndarray,
    points: np.ndarray,
    prior: np.ndarray | None = None,
    tolerance: float = DISTANCE_TOLERANCE,
) -> Assignment | None:
    """The assignment of the layout's N markers to candidate points: the most markers found
    (at least 3, at most N - 3 missing), then the set of points whose distances best match the
    layout's; when several namings of those points match within `tolerance` (a symmetric
    layout), the one nearest `prior` (N, 3), where the markers are expected (m, base frame).
    None when no assignment is within `tolerance`; MarkerAmbiguity when the prior is missing,
    or is not at least twice as near one naming as the next."""
    n = len(layout)
    # plain lists: the search below reads them element by element
    layout_distances, point_distances = _distance_table(layout), _distance_table(points)
    lefts, rights = pairs[:, 0].tolist(), pairs[:, 1].tolist()
    allowed_missing = n - 3
    found: list[tuple[int, float, float, tuple[int, ...]]] = []  # (missing, cost, worst, chosen)
    chosen: list[int] = []

    def search(k: int, missing: int, cost: float, worst: float) -> None:
        if k == n:
            found.append((missing, cost, worst, tuple(chosen)))
            return
        for c in range(len(points)):
            if any(c == d or lefts[c] == lefts[d] or rights[c] == rights[d] for d in chosen if d >= 0):
                continue
            errors = [
                abs(point_distances[c][d] - layout_distances[k][j]) for j, d in enumerate(chosen) if d >= 0
            ]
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
    if not found:
        return None
    fewest = min(f[0] for f in found)
    complete = [f for f in found if f[0] == fewest]
    best_set = frozenset(min(complete, key=lambda f: f[1])[3]) - {-1}
    namings = [f for f in complete if frozenset(f[3]) - {-1} == best_set]
    if len(namings) > 1:
        namings = _by_prior(namings, points, prior)
    _, _, worst, assignment = namings[0]
    left = np.array([lefts[c] if c >= 0 else -1 for c in assignment])
    right = np.array([rights[c] if c >= 0 else -1 for c in assignment])
    marker_points = np.full((n, 3), np.nan)
    named = [k for k, c in enumerate(assignment) if c >= 0]
    marker_points[named] = points[[assignment[k] for k in named]]
    return Assignment(left, right, marker_points, float(worst))


def _distance_table(points: np.ndarray) -> list[list[float]]:
    """The distances between every two of the points (N, 3), as plain lists: math.dist, for
    the few points of a layout quicker than np.linalg.norm over broadcast differences (3
    points: 2.5 vs 6.1 us; 9: 15 vs 10 us)."""
    rows = points.tolist()
    return [[math.dist(p, q) for q in rows] for p in rows]


def _by_prior(namings: list, points: np.ndarray, prior: np.ndarray | None) -> list:
    """The namings sorted by their RMS distance from the prior marker positions; refuses
    (MarkerAmbiguity) when there is no prior or it does not decide."""
    if prior is None:
        raise MarkerAmbiguity(
            f"the markers' layout is symmetric: {len(namings)} namings of the blobs fit its "
            "distances, and no prior pose was given to choose"
        )

    def rms(naming) -> float:
        ids = [k for k, c in enumerate(naming[3]) if c >= 0]
        return float(
            np.sqrt(np.mean(np.sum((points[[naming[3][k] for k in ids]] - prior[ids]) ** 2, axis=1)))
        )

    ranked = sorted(namings, key=rms)
    nearest, next_nearest = rms(ranked[0]), rms(ranked[1])
    if not nearest * PRIOR_DECISION < next_nearest:
        raise MarkerAmbiguity(
            f"the markers' layout is symmetric and the prior pose cannot tell which marker is which "
            f"(the two nearest namings are {nearest * 1e3:.0f} and {next_nearest * 1e3:.0f} mm from it)"
        )
    return ranked
