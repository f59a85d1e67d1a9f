"""Stereo camera calibration from board views: each camera alone (calibrateCamera), then the
pair with the intrinsics fixed (stereoCalibrate), then optionally everything jointly.

Views whose reprojection error is an outlier (above OUTLIER_FACTOR x the median view error
and above OUTLIER_FLOOR px) are dropped one at a time, worst first, and reported. Before the
stereo fit, each chessboard pair's right view is numbered from the end of the board that agrees
with the other pairs' geometry (number_consistently: a board can look the same turned 180
degrees), and each pair is checked against the median of the per-view relative poses, so a
mismatched pair (images from different moments) cannot spread its error over the others. A
result whose views still disagree (check_agreement), or whose views cannot decide the numbering
(the board in the same place in every pair), is refused. The left camera is the
reference frame (R = I, t = 0) until `stewart-calib register` places the pair in the platform's
base frame. Pixels, metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from calibration.boards import Board, Detection, turned
from stewart_common.errors import JobError

#: A view is an outlier when its RMS error exceeds this many times the median view's ...
OUTLIER_FACTOR = 3.0
#: ... and this many pixels (clean views are never dropped for being a little worse).
OUTLIER_FLOOR = 0.5
#: Fewest views a camera (and the pair) must keep.
MIN_VIEWS = 5
#: Fewest corners a view must share between the cameras to be used in the stereo step.
MIN_COMMON_CORNERS = 8
#: Largest stereo RMS over the worse camera's own: one relative pose fits consistent pairs about
#: as well as each camera alone (0.96-1.19 on rendered views, blurred and noisy ones included);
#: pairs numbered from opposite ends of the board give hundreds.
MAX_RMS_RATIO = 3.0
#: A stereo RMS over this many times the worse camera's is said on stderr and in the summary line:
#: the intrinsics fitted camera by camera fit the pair less well than they could (rendered: 1.7 for
#: 5-6 views of a 3x5-corner board with --no-refine, 1.0 refined).
RMS_RATIO_NOTED = 1.5
#: Most a kept pair's own relative pose (from its two board poses) may differ from the fitted one:
#: in rotation (rad) and in the right camera's place as a fraction of the pair's board distance.
#: Both are about the board poses' angular error: up to 0.015 on blurred, noisy rendered views;
#: a pair numbered from opposite ends is pi rad off.
MAX_POSE_DISAGREEMENT = 0.1
#: Least factor by which a relative pose turned more than MAX_POSE_DISAGREEMENT from the chosen one
#: must fit the pairs worse (median consistency error) for the board's numbering to be decided:
#: 480-3600 on rendered views; about 1 when the board stands in the same place in every pair.
MIN_NUMBERING_MARGIN = 10.0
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
    renumbered: tuple[int, ...] = ()  # views whose right corners were numbered from the board's other end
    unpaired: tuple[int, ...] = ()  # views with the board in a camera, left out for too few common corners

    @property
    def rms_ratio(self) -> float:
        """The stereo RMS over the worse camera's own: about 1 when one relative pose fits the pairs."""
        return self.rms_stereo / max(self.left.rms, self.right.rms)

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
    refine: bool = True,
    log: Log = lambda message: None,
) -> StereoCalibration:
    """Calibrate both cameras and the pair from detections in view pairs (None: not found); `refine`
    fits the intrinsics with the pair at the end (False holds each camera's own)."""
    left = calibrate_camera(
        board, {v: p[0] for v, p in enumerate(pairs) if p[0] is not None}, image_size, "left", log
    )
    right = calibrate_camera(
        board, {v: p[1] for v, p in enumerate(pairs) if p[1] is not None}, image_size, "right", log
    )
    usable, renumbered, unpaired = pair_views(board, pairs, left, right, log)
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
    result = StereoCalibration(
        left,
        right,
        R,
        np.ravel(T),
        float(rms),
        errors,
        dropped,
        image_size,
        refine,
        renumbered,
        unpaired,
    )
    check_agreement(board, result, usable)
    if result.rms_ratio > RMS_RATIO_NOTED:
        log(
            f"stereo: warning: stereo RMS {result.rms_ratio:.1f} x the worse camera's own: the intrinsics "
            "fitted camera by camera fit the pair less well (few views, or a small board?)"
            + ("" if refine else "; leave out --no-refine to fit them with the pair")
        )
    return result


def pair_views(
    board: Board,
    pairs: list[tuple[Detection | None, Detection | None]],
    left: CameraCalibration,
    right: CameraCalibration,
    log: Log,
) -> tuple[dict, tuple[int, ...], tuple[int, ...]]:
    """The pairs the stereo step can use (view -> board points, left pixels, right pixels), each
    right view numbered from its left view's end of the board (number_consistently); the views
    so renumbered; and those with the board in a camera but not in both (fewer than
    MIN_COMMON_CORNERS corners in common), left out. Views a camera dropped are not used."""
    seen = {
        view: (dl, dr)
        for view, (dl, dr) in enumerate(pairs)
        if dl is not None and dr is not None and view not in left.dropped and view not in right.dropped
    }
    _enough_pairs(seen)
    seen, renumbered = number_consistently(board, seen, left, right)
    if renumbered:
        why = " (the board looks the same turned 180 degrees)" if board.symmetric else ""
        log(
            f"stereo: right view renumbered from the board's other end to agree with the other pairs{why}: "
            f"view {', '.join(str(view + 1) for view in renumbered)}"
        )
    usable = {}
    for view, (dl, dr) in seen.items():
        common = common_corners(board, dl, dr)
        if common is not None:
            usable[view] = common
    unpaired = tuple(
        view
        for view, detections in enumerate(pairs)
        if view not in usable
        and any(d is not None for d in detections)
        and view not in left.dropped
        and view not in right.dropped
    )
    if unpaired:
        log(
            f"stereo: left out of the stereo step, the board not seen by both cameras (fewer than "
            f"{MIN_COMMON_CORNERS} corners in common): view {', '.join(str(view + 1) for view in unpaired)}"
        )
    return usable, tuple(renumbered), unpaired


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


def _relative_pose(left_pose, right_pose) -> tuple[np.ndarray, np.ndarray]:
    """(R, T) of the right camera relative to the left from the board's pose in each camera."""
    (R_left, t_left), (R_right, t_right) = left_pose, right_pose
    relative = R_right @ R_left.T
    return relative, t_right - relative @ t_left


def _view_relative_poses(usable, left: CameraCalibration, right: CameraCalibration) -> dict:
    """Per view: (R, T) of the right camera relative to the left from the two board poses."""
    return {
        view: _relative_pose(
            _board_pose((objects, pixels_left), left), _board_pose((objects, pixels_right), right)
        )
        for view, (objects, pixels_left, pixels_right) in usable.items()
    }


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
    return {
        view: _consistency_error(
            _board_pose((objects, pixels_left), left), (objects, pixels_right), right, R, T
        )
        for view, (objects, pixels_left, pixels_right) in usable.items()
    }


def _consistency_error(left_pose, right_points, right: CameraCalibration, R, T) -> float:
    """RMS (px) of the right view's corners (board points, pixels) predicted from the board's
    pose in the left camera and the relative pose (R, T), against the detected ones."""
    R_left, t_left = left_pose
    objects, pixels = right_points
    rvec = cv2.Rodrigues(R @ R_left)[0]
    predicted, _ = cv2.projectPoints(objects, rvec, R @ t_left + T, right.K, right.dist)
    return float(np.sqrt(np.mean(np.sum((predicted.reshape(-1, 2) - pixels) ** 2, axis=1))))


def number_consistently(
    board: Board, seen: dict, left: CameraCalibration, right: CameraCalibration
) -> tuple[dict, list[int]]:
    """The pairs (view -> left, right detection) with every right view numbered from the end of
    the board its left view is numbered from, and the views whose right view was renumbered.

    A chessboard's corner grid is the same turned 180 degrees; only the squares' colours tell
    its ends apart, and a board whose corner squares share a colour (Board.symmetric) cannot be
    told apart at all. So the geometry decides. Each pair, its right view numbered either way,
    gives a relative pose of the cameras: a consistently numbered pair the true one, the other
    numbering one turned half a turn about that pair's own board normal, which other pairs share
    only if they show the board in the same place. Of all those candidates, the one that the
    pairs agree with best (the smallest median over pairs of the consistency error, each pair
    numbered its better way) is the cameras', and each right view keeps the numbering that
    agrees with it: every good pair agrees with the true one. JobError when a candidate turned
    away from the best fits nearly as well (MIN_NUMBERING_MARGIN): the views cannot decide, as
    when the board stands in the same place in every pair. ChArUco corners carry their ids."""
    if board.charuco:
        return seen, []
    left_poses = {view: _board_pose(board_points(board, dl), left) for view, (dl, _) in seen.items()}
    numberings = {view: (dr, turned(board, dr)) for view, (_, dr) in seen.items()}
    points = {view: [board_points(board, dr) for dr in both] for view, both in numberings.items()}

    def errors(R, T) -> dict[int, list[float]]:
        return {
            view: [_consistency_error(left_poses[view], p, right, R, T) for p in points[view]]
            for view in seen
        }

    candidates = [
        _relative_pose(left_poses[view], _board_pose(p, right)) for view in seen for p in points[view]
    ]
    scores = [float(np.median([min(e) for e in errors(*pose).values()])) for pose in candidates]
    best = int(np.argmin(scores))
    turns = [_angle(R @ candidates[best][0].T) for R, _ in candidates]
    rival = min(
        ((score, turn) for score, turn in zip(scores, turns) if turn > MAX_POSE_DISAGREEMENT), default=None
    )
    if rival is not None and rival[0] <= MIN_NUMBERING_MARGIN * scores[best]:
        raise JobError(
            f"stereo: refused, nothing written: no relative pose of the cameras fits the pairs clearly best, "
            f"so neither which end of the board is which: one turned {np.degrees(rival[1]):.0f} degrees from "
            f"the best fits them to {rival[0]:.3f} px against {scores[best]:.3f} px; likely the board in about "
            "the same place in every pair (move and tilt it between pairs), or half the pairs' left and right "
            "images not taken at the same moment"
        )
    chosen = {view: int(np.argmin(e)) for view, e in errors(*candidates[best]).items()}
    numbered = {view: (seen[view][0], numberings[view][chosen[view]]) for view in seen}
    return numbered, sorted(view for view, k in chosen.items() if k == 1)


def _angle(rotation: np.ndarray) -> float:
    """The angle (rad) of a rotation matrix."""
    return float(np.linalg.norm(cv2.Rodrigues(rotation)[0]))


def check_agreement(board: Board, result: StereoCalibration, usable) -> None:
    """JobError when the kept pairs do not agree on one relative pose of the cameras: the stereo
    RMS far above the cameras' own (MAX_RMS_RATIO), or a pair whose own board poses put the right
    camera far from the fitted pose (MAX_POSE_DISAGREEMENT). A fit that averages disagreeing
    pairs is wrong for all of them."""
    problems = []
    if result.rms_ratio > MAX_RMS_RATIO:
        problems.append(
            f"stereo RMS {result.rms_stereo:.3f} px against {result.left.rms:.3f}/{result.right.rms:.3f} px "
            "for each camera alone"
        )
    baselines: dict[int, float] = {}
    offsets: dict[int, float] = {}
    angles: dict[int, float] = {}
    disagreement: dict[int, float] = {}
    for view in result.view_errors:
        objects, pixels_left, pixels_right = usable[view]
        left_pose = _board_pose((objects, pixels_left), result.left)
        R, T = _relative_pose(left_pose, _board_pose((objects, pixels_right), result.right))
        baselines[view], offsets[view] = float(np.linalg.norm(T)), float(np.linalg.norm(T - result.T))
        angles[view] = _angle(R @ result.R.T)
        disagreement[view] = max(angles[view], offsets[view] / float(np.linalg.norm(left_pose[1])))
    worst = max(disagreement, key=lambda view: disagreement[view])
    if disagreement[worst] > MAX_POSE_DISAGREEMENT:
        problems.append(
            f"view {worst + 1} puts the right camera {offsets[worst] * 1e3:.0f} mm and "
            f"{np.degrees(angles[worst]):.1f} degrees from the fitted pose"
        )
    if problems:
        symmetric = (
            "a board that looks the same turned 180 degrees numbered from opposite ends, "
            if board.symmetric
            else ""
        )
        raise JobError(
            f"stereo: refused, nothing written: {'; '.join(problems)}; the pairs' own baselines "
            f"{min(baselines.values()) * 1e3:.1f} to {max(baselines.values()) * 1e3:.1f} mm, fitted "
            f"{result.baseline * 1e3:.1f} mm: likely {symmetric}left and right images not taken at the same "
            "moment, or the cameras moved between pairs"
        )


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
