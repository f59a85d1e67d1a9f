"""Stereo camera calibration from board views: each camera alone (calibrateCamera), then the
pair with the intrinsics fixed (stereoCalibrate), then optionally everything jointly.

Views whose reprojection error is an outlier (above OUTLIER_FACTOR x the median view error
and above OUTLIER_FLOOR px) are dropped one at a time, worst first, and reported. Before the
stereo fit, each pair is also checked against the median of the per-view relative poses, so a
mismatched pair (images from different moments) cannot spread its error over the others. The left
camera is the reference frame (R = I, t = 0) until `stewart-calib register` places the pair
in the platform's base frame. Pixels, metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from calibration.boards import Board, Detection
from stewart_common.errors import JobError

#: A view is an outlier when its RMS error exceeds this many times the median view's ...
OUTLIER_FACTOR = 3.0
#: ... and this many pixels (clean views are never dropped for being a little worse).
OUTLIER_FLOOR = 0.5
#: Fewest views a camera (and the pair) must keep.
MIN_VIEWS = 5
#: Fewest corners a view must share between the cameras to be used in the stereo step.
MIN_COMMON_CORNERS = 8
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)

Log = Callable[[str], None]


@dataclass(frozen=True)
class CameraCalibration:
    """One camera: K (3, 3) px, dist (5,), RMS reprojection error (px) over the kept views,
    per-view RMS (px) by view index, and the dropped views with their error."""

    K: np.ndarray
    dist: np.ndarray
    rms: float
    view_errors: dict[int, float]
    dropped: dict[int, float] = field(default_factory=dict)


@dataclass(frozen=True)
class StereoCalibration:
    """The pair: right camera pose relative to the left (x_right = R x_left + T, metres)."""

    left: CameraCalibration
    right: CameraCalibration
    R: np.ndarray
    T: np.ndarray
    rms_stereo: float  # px, both cameras' points together
    view_errors: dict[int, tuple[float, float]]  # per-view RMS (px) left, right in the stereo fit
    dropped: dict[int, tuple[float, float]]
    image_size: tuple[int, int]
    refined: bool

    @property
    def baseline(self) -> float:
        """Distance between the optical centres (m)."""
        return float(np.linalg.norm(self.T))

    def cameras_dict(self) -> dict:
        """The cameras file (docs/files.md), with the left camera as the reference frame."""
        return {
            "image_size": list(self.image_size),
            "cameras": [
                {"name": "left", "K": self.left.K, "dist": self.left.dist, "R": np.eye(3), "t": np.zeros(3)},
                {"name": "right", "K": self.right.K, "dist": self.right.dist, "R": self.R, "t": self.T},
            ],
        }


def board_points(board: Board, detection: Detection) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) board-frame points and (K, 2) pixels of a detection, float32 for OpenCV."""
    return board.corners()[detection.ids].astype(np.float32), detection.pixels.astype(np.float32)


def _outlier(errors: dict[int, float]) -> int | None:
    """The worst view if it is an outlier, else None."""
    median = float(np.median(list(errors.values())))
    worst = max(errors, key=lambda view: errors[view])
    if errors[worst] > max(OUTLIER_FACTOR * median, OUTLIER_FLOOR):
        return worst
    return None


def calibrate_camera(
    board: Board, detections: dict[int, Detection], image_size: tuple[int, int], name: str, log: Log
) -> CameraCalibration:
    """calibrateCamera on the views a camera saw (view index -> detection), dropping outliers."""
    kept = dict(detections)
    dropped: dict[int, float] = {}
    while True:
        if len(kept) < MIN_VIEWS:
            raise JobError(f"{name} camera: only {len(kept)} usable board views, need at least {MIN_VIEWS}")
        views = sorted(kept)
        points = [board_points(board, kept[v]) for v in views]
        try:
            rms, K, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(  # type: ignore[call-overload]
                [p[0] for p in points], [p[1] for p in points], image_size, None, None, criteria=CRITERIA
            )  # (OpenCV's stubs lack the None camera matrix and distortion that start from scratch)
        except cv2.error as exc:
            raise JobError(
                f"{name} camera: calibrateCamera failed: {str(exc).strip().splitlines()[-1]}"
            ) from None
        errors = {v: float(e) for v, e in zip(views, np.ravel(per_view))}
        worst = _outlier(errors)
        if worst is None:
            return CameraCalibration(K, np.ravel(dist)[:5], float(rms), errors, dropped)
        log(
            f"{name} camera: dropping view {worst + 1}: {errors[worst]:.3f} px "
            f"(median {np.median(list(errors.values())):.3f} px)"
        )
        dropped[worst] = errors[worst]
        del kept[worst]


def common_corners(board: Board, left: Detection, right: Detection):
    """Board points and both views' pixels for the corners both cameras found (None if too few)."""
    ids, in_left, in_right = np.intersect1d(left.ids, right.ids, return_indices=True)
    if len(ids) < MIN_COMMON_CORNERS:
        return None
    return (
        board.corners()[ids].astype(np.float32),
        left.pixels[in_left].astype(np.float32),
        right.pixels[in_right].astype(np.float32),
    )


def calibrate_stereo(
    board: Board,
    pairs: list[tuple[Detection | None, Detection | None]],
    image_size: tuple[int, int],
    refine: bool = False,
    log: Log = lambda message: None,
) -> StereoCalibration:
    """Calibrate both cameras and the pair from detections in view pairs (None: not found)."""
    left = calibrate_camera(
        board, {v: p[0] for v, p in enumerate(pairs) if p[0] is not None}, image_size, "left", log
    )
    right = calibrate_camera(
        board, {v: p[1] for v, p in enumerate(pairs) if p[1] is not None}, image_size, "right", log
    )
    usable = {}
    for view, (dl, dr) in enumerate(pairs):
        if dl is None or dr is None or view in left.dropped or view in right.dropped:
            continue
        common = common_corners(board, dl, dr)
        if common is not None:
            usable[view] = common
    dropped: dict[int, tuple[float, float]] = {}
    _enough_pairs(usable)
    R, T = robust_relative_pose(usable, left, right)
    screening = consistency_errors(usable, left, right, R, T)
    median = float(np.median(list(screening.values()))) if screening else 0.0
    for view, error in sorted(screening.items()):
        if error > max(OUTLIER_FACTOR * median, OUTLIER_FLOOR):
            log(
                f"stereo: dropping view {view + 1}: {error:.3f} px from the pair's median relative pose "
                f"(median {median:.3f} px)"
            )
            dropped[view] = (error, error)
            del usable[view]
    while True:
        _enough_pairs(usable)
        views = sorted(usable)
        rms, R, T, per_view = _stereo(
            usable,
            views,
            left,
            right,
            image_size,
            cv2.CALIB_FIX_INTRINSIC | cv2.CALIB_USE_EXTRINSIC_GUESS,
            R=R,
            T=T,
        )
        errors = {v: (float(e[0]), float(e[1])) for v, e in zip(views, per_view)}
        worst = _outlier({v: max(e) for v, e in errors.items()})
        if worst is None:
            break
        log(f"stereo: dropping view {worst + 1}: {max(errors[worst]):.3f} px")
        dropped[worst] = errors[worst]
        del usable[worst]
    if refine:
        rms, R, T, per_view, left, right = _refine(usable, views, left, right, image_size, R, T)
        errors = {v: (float(e[0]), float(e[1])) for v, e in zip(views, per_view)}
    return StereoCalibration(left, right, R, np.ravel(T), float(rms), errors, dropped, image_size, refine)


def _enough_pairs(usable: dict) -> None:
    if len(usable) < MIN_VIEWS:
        raise JobError(
            f"stereo: only {len(usable)} view pairs with the board in both cameras, need {MIN_VIEWS}"
        )


def _board_pose(points, camera: CameraCalibration) -> tuple[np.ndarray, np.ndarray]:
    """Board -> camera rotation (3, 3) and translation (3,) by solvePnP with the camera's intrinsics."""
    ok, rvec, tvec = cv2.solvePnP(points[0], points[1], camera.K, camera.dist)
    if not ok:
        raise JobError("stereo: solvePnP failed on a board view")
    return cv2.Rodrigues(rvec)[0], tvec.ravel()


def _view_relative_poses(usable, left: CameraCalibration, right: CameraCalibration) -> dict:
    """Per view: (R, T) of the right camera relative to the left from the two board poses."""
    poses = {}
    for view, (objects, pixels_left, pixels_right) in usable.items():
        R_left, t_left = _board_pose((objects, pixels_left), left)
        R_right, t_right = _board_pose((objects, pixels_right), right)
        relative = R_right @ R_left.T
        poses[view] = (relative, t_right - relative @ t_left)
    return poses


def robust_relative_pose(
    usable, left: CameraCalibration, right: CameraCalibration
) -> tuple[np.ndarray, np.ndarray]:
    """The pair's relative pose as the element-wise median over views of each view's own estimate
    (rotation vectors and translations): a mismatched or misdetected pair cannot drag it."""
    poses = _view_relative_poses(usable, left, right)
    rvecs = np.array([cv2.Rodrigues(R)[0].ravel() for R, _ in poses.values()])
    translations = np.array([T for _, T in poses.values()])
    return cv2.Rodrigues(np.median(rvecs, axis=0))[0], np.median(translations, axis=0)


def consistency_errors(usable, left: CameraCalibration, right: CameraCalibration, R, T) -> dict[int, float]:
    """Per view: RMS (px) of the right view's corners predicted from the left view's board pose
    and the relative pose (R, T), against the detected ones."""
    errors = {}
    for view, (objects, pixels_left, pixels_right) in usable.items():
        R_left, t_left = _board_pose((objects, pixels_left), left)
        rvec = cv2.Rodrigues(R @ R_left)[0]
        predicted, _ = cv2.projectPoints(objects, rvec, R @ t_left + T, right.K, right.dist)
        errors[view] = float(np.sqrt(np.mean(np.sum((predicted.reshape(-1, 2) - pixels_right) ** 2, axis=1))))
    return errors


def _stereo(
    usable, views, left, right, image_size, flags, K1=None, d1=None, K2=None, d2=None, R=None, T=None
):
    objects = [usable[v][0] for v in views]
    try:
        result = cv2.stereoCalibrateExtended(
            objects,
            [usable[v][1] for v in views],
            [usable[v][2] for v in views],
            left.K if K1 is None else K1,
            left.dist if d1 is None else d1,
            right.K if K2 is None else K2,
            right.dist if d2 is None else d2,
            image_size,
            np.eye(3) if R is None else R.copy(),
            np.zeros((3, 1)) if T is None else T.reshape(3, 1).copy(),
            flags=flags,
            criteria=CRITERIA,
        )
    except cv2.error as exc:
        raise JobError(f"stereo: stereoCalibrate failed: {str(exc).strip().splitlines()[-1]}") from None
    rms, K1, d1, K2, d2, R, T = result[:7]
    per_view = np.asarray(result[-1], dtype=float).reshape(-1, 2)
    if flags & cv2.CALIB_FIX_INTRINSIC:
        return rms, R, T, per_view
    return rms, R, T, per_view, (K1, d1, K2, d2)


def _refine(usable, views, left, right, image_size, R, T):
    """All intrinsics, distortion and the relative pose refined together from the fixed-intrinsics result."""
    rms, R, T, per_view, (K1, d1, K2, d2) = _stereo(
        usable,
        views,
        left,
        right,
        image_size,
        cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_USE_EXTRINSIC_GUESS,
        R=R,
        T=T,
    )
    left = CameraCalibration(K1, np.ravel(d1)[:5], left.rms, left.view_errors, left.dropped)
    right = CameraCalibration(K2, np.ravel(d2)[:5], right.rms, right.view_errors, right.dropped)
    return rms, R, T, per_view, left, right
