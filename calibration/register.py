"""Placing the stereo cameras in the platform's base frame.

Data: points whose base-frame position is known, and where the cameras (in their current
frame, after `stereo` that is the left camera's) triangulate them. Two sources:
- the platform's markers while it is driven through commanded poses: marker j at pose k is
  at T(pose_k) m_j in the base frame (m_j from the geometry file);
- markers fixed at surveyed places on the base.
Registration is then a rigid fit X_ref = R X_base + t (Kabsch, host.pose_fit.rigid_transform)
with outlier points dropped. This is the robot-world / hand-eye problem A X = Z B with the
hand-eye part X known: the markers' platform-frame coordinates are in the geometry file, so
the point fit is exact least squares, needs no rotation diversity in the poses beyond
non-collinear points, and does not need calibrateRobotWorldHandEye. The residual includes
the rig's open-loop error (the commanded poses are reached only as well as the nominal
geometry allows), which `stewart-calib geometry` then absorbs. Metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calibration.render import meeting_point
from host.geometry import Geometry
from host.kinematics import platform_points_in_base
from host.vision.cameras import Camera, StereoCameras
from host.vision.pose_fit import rigid_transform
from stewart_common.errors import InputError, JobError

#: A point is an outlier when its error exceeds this many times the median error ...
OUTLIER_FACTOR = 4.0
#: ... and this distance (m).
OUTLIER_FLOOR = 0.002
#: The points' second principal spread must exceed this (m), or the rotation is undefined.
MIN_SPREAD = 0.02
MIN_POINTS = 4
#: The largest RMS residual (m) accepted: real registrations leave 0.03-0.9 mm (the rig's
#: open-loop error, python -m benchmarks calibration); far above that the points are not one
#: rigid motion (swapped points, millimetres for metres, another rig's cameras file).
MAX_RESIDUAL = 0.01


@dataclass(frozen=True)
class Registration:
    """X_ref = R X_base + t (ref = the cameras file's current frame); errors per point (m)."""

    R: np.ndarray
    t: np.ndarray
    residual: float  # RMS distance over the points kept, m
    errors: np.ndarray  # (N,) m, all points
    kept: np.ndarray  # (N,) bool


def fit_registration(
    base_points: np.ndarray, camera_points: np.ndarray, source: str = "points"
) -> Registration:
    """Rigid fit of the cameras' points to the base-frame points, dropping outliers worst first;
    JobError when the kept points' residual exceeds MAX_RESIDUAL."""
    base = np.asarray(base_points, dtype=float).reshape(-1, 3)
    measured = np.asarray(camera_points, dtype=float).reshape(-1, 3)
    kept = np.all(np.isfinite(base), axis=1) & np.all(np.isfinite(measured), axis=1)
    while True:
        if np.count_nonzero(kept) < MIN_POINTS:
            raise InputError(
                f"{source}: only {np.count_nonzero(kept)} usable points, need at least {MIN_POINTS}"
            )
        spread = np.linalg.svd(base[kept] - base[kept].mean(axis=0), compute_uv=False)
        if spread[1] / np.sqrt(np.count_nonzero(kept)) < MIN_SPREAD:
            raise InputError(
                f"{source}: the points are (nearly) collinear, so the cameras' rotation is undefined"
            )
        R, t = rigid_transform(base[kept], measured[kept])
        errors = np.linalg.norm(base @ R.T + t - measured, axis=1)
        candidates = np.where(kept, errors, -np.inf)
        worst = int(np.argmax(candidates))
        median = float(np.median(errors[kept]))
        if errors[worst] > max(OUTLIER_FACTOR * median, OUTLIER_FLOOR):
            kept[worst] = False
            continue
        residual = float(np.sqrt(np.mean(errors[kept] ** 2)))
        if residual > MAX_RESIDUAL:
            raise JobError(
                f"{source}: residual {residual * 1e3:.1f} mm RMS over {np.count_nonzero(kept)} points, "
                f"more than {MAX_RESIDUAL * 1e3:g} mm: the points are not one rigid motion (wrong or "
                "swapped points, wrong units, another rig's cameras)"
            )
        return Registration(R, t, residual, errors, kept)


def marker_correspondences(
    geometry: Geometry, poses: np.ndarray, measured: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame marker positions at the commanded poses (K, 6) and the measured ones (K, N, 3)
    (NaN rows: not seen), flattened to matching (K*N, 3) arrays."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    base = np.stack([platform_points_in_base(geometry, pose, geometry.markers) for pose in poses])
    return base.reshape(-1, 3), np.asarray(measured, dtype=float).reshape(-1, 3)


def registered_cameras(
    cameras: StereoCameras, rotation: np.ndarray, translation: np.ndarray
) -> StereoCameras:
    """The cameras re-expressed in a new frame, given X_ref = rotation X_new + translation:
    x_cam = R_c (rotation X_new + translation) + t_c."""

    def moved(camera: Camera) -> Camera:
        R = _orthonormal(camera.R @ rotation)
        return Camera(
            camera.name, camera.K, camera.dist, R, camera.R @ translation + camera.t, camera.image_size
        )

    return StereoCameras(moved(cameras.left), moved(cameras.right), cameras.source)


def _orthonormal(matrix: np.ndarray) -> np.ndarray:
    """The nearest rotation (removes rounding drift from a product of rotations)."""
    u, _, vt = np.linalg.svd(matrix)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def provisional_meter(geometry: Geometry, cameras: StereoCameras):
    """(meter, R, t): a host.vision.PoseMeter for cameras that are not yet in the base frame,
    and X_cameras = R X_meter + t to bring what it measures back to the cameras' frame.

    The pipeline runs in a provisional base frame (see provisional_frame) that puts the
    platform about where the cameras look, so that it finds and sizes the markers' images, and
    the plausibility limits on the pose are lifted (the rigid-fit and reprojection limits stay)."""
    from host.vision.meter import Limits, PoseMeter

    rotation, translation = provisional_frame(cameras, geometry.home_height)
    provisional = registered_cameras(cameras, rotation, translation)
    meter = PoseMeter(geometry, provisional, limits=Limits(max_stroke_excess=np.inf))
    return meter, rotation, translation


def mean_markers(measurements, rotation: np.ndarray, translation: np.ndarray, count: int) -> np.ndarray:
    """(N, 3) mean marker centres over host.vision Measurements (NaN: never seen), brought to
    the cameras' frame by X = R X_meter + t."""
    if not measurements:
        return np.full((count, 3), np.nan)
    stacked = np.stack([m.markers_base for m in measurements])
    seen = np.isfinite(stacked[..., 0])
    mean = np.full((count, 3), np.nan)
    for marker in range(count):
        if seen[:, marker].any():
            mean[marker] = stacked[seen[:, marker], marker].mean(axis=0)
    return mean @ rotation.T + translation


def measure_markers(
    geometry: Geometry, cameras: StereoCameras, pairs, log=lambda message: None
) -> np.ndarray:
    """(K, N, 3) triangulated marker centres (cameras' frame, m; NaN: not measured) in each
    (left, right) image pair, with the vision pipeline on a provisional_meter."""
    from host.vision.meter import VisionError

    meter, rotation, translation = provisional_meter(geometry, cameras)
    measured = np.full((len(pairs), len(geometry.markers), 3), np.nan)
    for index, (left, right) in enumerate(pairs):
        meter.reset()
        try:
            measured[index] = mean_markers(
                [meter.measure(left, right)], rotation, translation, len(geometry.markers)
            )
        except VisionError as exc:
            log(f"pair {index + 1}: no measurement: {exc}")
    if not np.any(np.isfinite(measured)):
        raise JobError("register: the markers were not measured in any image pair")
    return measured


def provisional_frame(cameras: StereoCameras, home_height: float) -> tuple[np.ndarray, np.ndarray]:
    """A guess of the base frame in the cameras' frame, (R, t) with X_ref = R X + t: the home
    frame's origin where the two optical axes pass closest, its Z axis towards the cameras
    (the platform faces them), X along the baseline. Only used to size and find the markers'
    images; the registration itself does not depend on it."""
    centres = [camera.centre for camera in cameras.views]
    axes = [camera.R.T @ np.array([0.0, 0.0, 1.0]) for camera in cameras.views]
    home = meeting_point(centres, axes)
    if home is None:
        raise InputError(
            f"{cameras.source}: the cameras' optical axes are parallel; cannot guess where the platform is"
        )
    z = -(axes[0] + axes[1])
    z /= np.linalg.norm(z)
    x = centres[1] - centres[0]
    x -= (x @ z) * z
    x /= np.linalg.norm(x)
    rotation = np.column_stack([x, np.cross(z, x), z])
    return rotation, home - home_height * z
