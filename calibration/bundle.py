"""Bundle adjustment of the whole rig: both cameras, where they are, and the platform's 42
kinematic parameters (optionally the marker layout's shape) in one fit to what the rig itself
measured at every collected pose: the markers' images (px) and the legs' encoders (m).

Unknowns (SI; solved for in units of 1 px for fx, fy, cx, cy, 1e-3 for k1, k2, k3, 1e-4 for
p1, p2, 1 mm and 1 mrad for the rest):
- per camera the intrinsics fx, fy, cx, cy, k1, k2, p1, p2, k3 (those named free; the default
  leaves p1, p2, k3 at their board-calibration values: the markers cover only about a fifth
  of each image, too little to tell higher-order distortion from the other parameters);
- the left camera relative to the base frame (x_cam = R X + t: a small rotation exp(w) R0 and
  t0 + dt), the right camera relative to the left one (the same, on R_rl, t_rl);
- the 42 geometry parameters of calibration.geometry_fit, less the 6 directions that only
  move the base frame (the gauge, below);
- with fit_markers, the markers' in-plane coordinates, less the 3 in-plane rigid motions
  (the markers define the platform frame: only the layout's shape is fitted);
- every pose (x, y, z, alpha, beta, theta), each its own 6 unknowns.

Residuals, each divided by its noise so that they are in standard deviations:
- reprojection: the predicted minus the observed marker image (u, v) per pose, camera and
  marker seen; predicted is what a centroid detector measures, the area centroid of the
  projected circle (host.vision.eccentricity), not the image of the circle's centre;
- legs: the extension inverse kinematics of the pose predicts with the candidate geometry
  minus the encoder's (calibration.geometry_fit.residuals).
scipy least_squares (trust region, exact solve); the Jacobian by forward differences over
groups of columns that share no residual (the problem's sparsity: every pose touches only
its own rows, so all poses cost 6 evaluations together), about 60 evaluations per Jacobian.

Gauge: moving the whole scene rigidly changes no residual; the geometry is therefore
constrained to a base-frame convention of calibration.baseframe (to first order in the fit:
only the directions of the parameters it depends on that leave it unchanged are free; exactly
afterwards, by re-expressing the result), so the fitted pair, the poses and their standard
deviations are in that frame.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

from calibration import baseframe
from calibration.dataset import VIEWS, BundleData, CalibrationData
from calibration.geometry_fit import (
    DEFAULT_HOLDOUT,
    Loss,
    check_plausible,
    fitted_tolerance,
    holdout_split,
    pack,
    parameter_names,
    robust_scale,
    unpack,
)
from calibration.geometry_fit import residuals as leg_residuals
from host.geometry import Geometry, geometry_from_dict
from host.kinematics import POSE_AXES, rotations
from host.vision.cameras import Camera, StereoCameras, cameras_from_dict
from host.vision.eccentricity import OUTLINE_POINTS, bias_offsets, circle_outlines
from stewart_common.errors import InputError, JobError

INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
DEFAULT_FREE_INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2")
#: The size of one optimisation unit of each intrinsic (px, px, px, px, -, -, -, -, -).
INTRINSIC_UNITS = np.array([1.0, 1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-4, 1e-4, 1e-3])
LENGTH_UNIT = 1e-3  # m
ANGLE_UNIT = 1e-3  # rad
DEFAULT_IMAGE_NOISE = 0.05  # px, per image coordinate of an averaged marker centroid
DEFAULT_ENCODER_NOISE = 1e-6  # m, per extension
#: The fewest poses accepted (enough to fit, and to hold some out).
MIN_POSES = 12
#: Largest condition number of the column-normalised, noise-weighted Jacobian at the start
#: (a healthy 40-pose set: 3e4; no rotation: 3e7, the finite differences' floor).
MAX_CONDITION = 1e6
#: An observed marker image this far (px) from where the starting model puts it is refused
#: (a marker named wrongly, a cameras file of another rig).
PLAUSIBLE_PIXELS = 20.0
#: Forward-difference step, in optimisation units.
DIFFERENCE_STEP = 1e-6
#: Weak directions reported by the identifiability report.
WEAKEST_REPORTED = 3
#: An outlier: a residual beyond this many robust scales (robust fits).
OUTLIER_SCALES = 3.0

Log = Callable[[str], None]


@dataclass(frozen=True)
class BundleSettings:
    """Options of the fit (noise in px and m)."""

    free_intrinsics: tuple[str, ...] = DEFAULT_FREE_INTRINSICS
    fit_markers: bool = False
    image_noise: float = DEFAULT_IMAGE_NOISE
    encoder_noise: float = DEFAULT_ENCODER_NOISE
    robust: bool = False
    holdout: float = DEFAULT_HOLDOUT
    seed: int = 0
    #: Evaluations of the residuals a fit may take; one that needs more is refused. The tests'
    #: fits converge in 4-36 (tests/test_calib_bundle.py, test_calib_selfcal.py).
    max_iterations: int = 100
    frame: str = baseframe.DEFAULT_CONVENTION  # the base-frame convention (calibration.baseframe)

    def check(self) -> None:
        """InputError naming the option that is wrong."""
        if self.frame not in baseframe.CONVENTIONS:
            raise InputError(
                f"--frame: unknown convention {self.frame!r} (choose from {', '.join(baseframe.CONVENTIONS)})"
            )
        unknown = [name for name in self.free_intrinsics if name not in INTRINSICS]
        if unknown:
            raise InputError(
                f"--intrinsics: unknown {', '.join(unknown)} (choose from {','.join(INTRINSICS)}, or none)"
            )
        for option, value in (("--image-noise", self.image_noise), ("--encoder-noise", self.encoder_noise)):
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"{option}: must be a finite number > 0, got {value}")
        if not 0.0 <= self.holdout < 0.5:
            raise InputError(f"--holdout: must be in [0, 0.5), got {self.holdout}")


def predicted_images(
    geometry: Geometry, cameras: StereoCameras, poses: np.ndarray, count: int = OUTLINE_POINTS
) -> np.ndarray:
    """(K, 2, N, 2) px: where a centroid detector finds each marker at each pose (K, 6) in each
    camera, the area centroid of the marker's projected outline (`count` vertices)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    origins = poses[:, :3] + (0.0, 0.0, geometry.home_height)
    centres, outlines, _ = circle_outlines(
        geometry.markers, geometry.marker_radius, rotations(poses[:, 3:]), origins, count
    )
    k, n = centres.shape[:2]
    images = np.empty((k, 2, n, 2))
    for view, camera in enumerate(cameras.views):
        offsets, centre_px, _, _ = bias_offsets(
            camera, centres.reshape(-1, 3), outlines.reshape(-1, count, 3)
        )
        images[:, view] = (centre_px + offsets).reshape(k, n, 2)
    return images


def _intrinsics(camera: Camera) -> np.ndarray:
    dist = np.zeros(5)
    dist[: min(5, len(camera.dist))] = camera.dist[:5]
    return np.r_[camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2], dist]


def _camera(start: Camera, intrinsics: np.ndarray, R: np.ndarray, t: np.ndarray) -> Camera:
    K = start.K.copy()
    K[0, 0], K[1, 1], K[0, 2], K[1, 2] = intrinsics[:4]
    dist = np.array(start.dist, dtype=float) if len(start.dist) >= 5 else np.zeros(5)
    dist[:5] = intrinsics[4:]
    return Camera(start.name, K, dist, R, t, start.image_size)


def _rotated(vector: np.ndarray, R: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(vector, dtype=float))[0] @ R


def _null_space(constraints: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n, n - rank) of the vectors the constraint rows (r, n) do not see."""
    _, values, vt = np.linalg.svd(constraints)
    rank = int(np.sum(values > values[0] * 1e-10))
    return vt[rank:].T


def in_plane_motions(markers: np.ndarray) -> np.ndarray:
    """(3, 2N): the in-plane translations x, y and the rotation about the layout's centroid,
    as changes of the markers' flattened (x, y) coordinates."""
    xy = markers[:, :2] - markers[:, :2].mean(axis=0)
    n = len(markers)
    return np.vstack(
        [np.tile([1.0, 0.0], n), np.tile([0.0, 1.0], n), np.column_stack([-xy[:, 1], xy[:, 0]]).ravel()]
    )


class BundleProblem:
    """The residuals and Jacobian of one fit: the physical parameters phi (intrinsics, camera
    placements, geometry, marker xy, poses; SI), of which the free ones are phi0 + E z, z in
    optimisation units. `free` names the blocks that are fitted: cameras, geometry, markers,
    poses."""

    def __init__(
        self,
        geometry: Geometry,
        cameras: StereoCameras,
        data: BundleData,
        settings: BundleSettings,
        free: tuple[str, ...],
        log: Log | None = None,
        stage: str = "",
        outline: int = OUTLINE_POINTS,
    ) -> None:
        self.geometry, self.cameras, self.data, self.settings = geometry, cameras, data, settings
        self.log, self.stage, self.iterations, self.outline = log, stage, 0, outline
        n_markers = len(geometry.markers)
        k = len(data)
        left_R, left_t = cameras.left.R, cameras.left.t
        self.relative = cameras.relative_pose()
        self.phi0 = np.r_[
            _intrinsics(cameras.left),
            _intrinsics(cameras.right),
            np.zeros(12),
            pack(geometry),
            geometry.markers[:, :2].ravel(),
            np.asarray(data.poses, float).ravel(),
        ]
        self.left0 = (left_R, left_t)
        self.slices = {
            "intrinsics": (0, 18),
            "extrinsics": (18, 30),
            "geometry": (30, 72),
            "markers": (72, 72 + 2 * n_markers),
            "poses": (72 + 2 * n_markers, 72 + 2 * n_markers + 6 * k),
        }
        self.names = (
            [f"{view}.{name}" for view in VIEWS for name in INTRINSICS]
            + [
                f"{who}.{kind}.{axis}"
                for who in ("left", "right_vs_left")
                for kind in ("rotation", "t")
                for axis in "xyz"
            ]
            + parameter_names()
            + [f"markers[{j + 1}].{axis}" for j in range(n_markers) for axis in "xy"]
            + [f"pose[{p + 1}].{axis}" for p in range(k) for axis in POSE_AXES]
        )
        self.units = np.r_[
            INTRINSIC_UNITS,
            INTRINSIC_UNITS,
            np.tile(np.r_[np.full(3, ANGLE_UNIT), np.full(3, LENGTH_UNIT)], 2),
            np.full(42 + 2 * n_markers, LENGTH_UNIT),
            np.tile(np.r_[np.full(3, LENGTH_UNIT), np.full(3, ANGLE_UNIT)], k),
        ]
        self.E = self._free_map(free)
        self.observed = np.isfinite(data.image_points)
        self.sparsity = self._sparsity()
        self._groups: list[np.ndarray] | None = None

    def _free_map(self, free: tuple[str, ...]) -> sparse.csc_matrix:
        """E (phi, z), sparse: the free directions, each column one optimisation unit of phi."""
        rows: list[np.ndarray] = []
        values: list[np.ndarray] = []

        def unit(index: int) -> None:
            rows.append(np.array([index]))
            values.append(self.units[index : index + 1])

        def combination(start: int, directions: np.ndarray) -> None:
            for direction in directions.T:
                rows.append(start + np.arange(len(direction)))
                values.append(direction * LENGTH_UNIT)

        if "cameras" in free:
            chosen = [INTRINSICS.index(name) for name in self.settings.free_intrinsics]
            for index in [view * 9 + i for view in range(2) for i in chosen] + list(
                range(*self.slices["extrinsics"])
            ):
                unit(index)
        if "geometry" in free:
            start = self.slices["geometry"][0]
            sensitivity = baseframe.frame_sensitivity(self.geometry, self.settings.frame)
            seen = np.flatnonzero(
                np.any(sensitivity != 0.0, axis=0)
            )  # the parameters the convention depends on
            directions = np.zeros((42, len(seen) - 6))
            directions[seen] = _null_space(sensitivity[:, seen])
            combination(start, directions)
            for index in np.setdiff1d(np.arange(42), seen):
                unit(start + index)
        if "markers" in free:
            combination(self.slices["markers"][0], _null_space(in_plane_motions(self.geometry.markers)))
        if "poses" in free:
            for index in range(*self.slices["poses"]):
                unit(index)
        columns = np.repeat(np.arange(len(rows)), [len(r) for r in rows])
        return sparse.csc_matrix(
            (np.concatenate(values), (np.concatenate(rows), columns)), shape=(len(self.phi0), len(rows))
        )

    def _sparsity(self) -> sparse.csc_matrix:
        """(rows, z) sparse bool: which residuals each free variable can change."""
        k, _, _n, _ = self.data.image_points.shape
        image = np.argwhere(self.observed)  # (rows, 4): pose, view, marker, axis
        count = len(image)
        poses, views, markers = image[:, 0], image[:, 1], image[:, 2]
        g, m0, p0 = self.slices["geometry"][0], self.slices["markers"][0], self.slices["poses"][0]
        pairs: list[tuple[np.ndarray, int | np.ndarray]] = [(np.arange(count), 18 + a) for a in range(6)]
        # (the left camera moves every image)
        pairs += [(np.arange(count), views * 9 + a) for a in range(9)]
        right = np.flatnonzero(views == 1)
        pairs += [(right, 24 + a) for a in range(6)]
        pairs += [(np.arange(count), m0 + 2 * markers + a) for a in range(2)]
        pairs += [(np.arange(count), p0 + 6 * poses + a) for a in range(6)]
        leg_pose, leg = np.divmod(np.arange(6 * k), 6)
        legs = count + np.arange(6 * k)
        pairs += [(legs, g + 3 * leg + a) for a in range(3)] + [
            (legs, g + 18 + 3 * leg + a) for a in range(3)
        ]
        pairs += [(legs, g + 36 + leg)] + [(legs, p0 + 6 * leg_pose + a) for a in range(6)]
        row_index = np.concatenate([r for r, _ in pairs])
        column_index = np.concatenate([np.broadcast_to(c, r.shape) for r, c in pairs])
        depends = sparse.csr_matrix(
            (np.ones(len(row_index)), (row_index, column_index)), shape=(count + 6 * k, len(self.phi0))
        )
        nonzero = (self.E != 0).astype(float)  # type: ignore[comparison-overlap, attr-defined]  # scipy-stubs: != on a sparse matrix is elementwise
        pattern = (depends @ nonzero).tocsc()
        pattern.data[:] = 1.0
        return pattern

    def _column_rows(self, column: int) -> np.ndarray:
        return self.sparsity.indices[self.sparsity.indptr[column] : self.sparsity.indptr[column + 1]]

    def scene(self, z: np.ndarray) -> tuple[Geometry, StereoCameras, np.ndarray]:
        """(geometry, cameras, poses (K, 6)) at the optimisation point z."""
        phi = self.phi0 + self.E @ z
        g, m, p = self.slices["geometry"][0], self.slices["markers"], self.slices["poses"]
        markers = self.geometry.markers.copy()
        markers[:, :2] = phi[m[0] : m[1]].reshape(-1, 2)
        geometry = unpack(self.geometry, phi[g : g + 42]).with_changes(markers=markers)
        left_R = _rotated(phi[18:21], self.left0[0])
        left_t = self.left0[1] + phi[21:24]
        rel_R = _rotated(phi[24:27], self.relative[0])
        rel_t = self.relative[1] + phi[27:30]
        left = _camera(self.cameras.left, phi[0:9], left_R, left_t)
        right = _camera(self.cameras.right, phi[9:18], rel_R @ left_R, rel_R @ left_t + rel_t)
        return geometry, StereoCameras(left, right, self.cameras.source), phi[p[0] : p[1]].reshape(-1, 6)

    def parts(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(image residuals (rows,) px of the observed points, leg residuals (K, 6) m)."""
        geometry, cameras, poses = self.scene(z)
        images = predicted_images(geometry, cameras, poses, self.outline) - self.data.image_points
        legs = leg_residuals(geometry, CalibrationData(self.data.extensions, poses, self.data.source))
        return images[self.observed], legs

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """All residuals in standard deviations: images / image noise, then legs / encoder noise."""
        images, legs = self.parts(z)
        return np.r_[images / self.settings.image_noise, legs.ravel() / self.settings.encoder_noise]

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """(rows, z) by forward differences, one residual evaluation per column group."""
        if self._groups is None:
            self._groups = _column_groups(self.sparsity)
        base = self.residuals(z)
        jac = np.zeros((len(base), len(z)))
        for group in self._groups:
            step = np.zeros(len(z))
            step[group] = DIFFERENCE_STEP
            change = (self.residuals(z + step) - base) / DIFFERENCE_STEP
            for column in group:
                rows = self._column_rows(column)
                jac[rows, column] = change[rows]
        self.iterations += 1
        if self.log is not None:
            count = int(self.observed.sum())
            rms = float(np.sqrt(np.mean(base[:count] ** 2))) * self.settings.image_noise
            self.log(f"{self.stage}: iteration {self.iterations}: reprojection RMS {rms:.4f} px")
        return jac

    def pose_blocks(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-pose Jacobian blocks of a problem in which every marker is seen and the poses are
        free (they are E's last columns): (K, 4N + 6, G) with respect to the G other free
        variables, (K, 4N + 6, 6) with respect to the pose's own; rows images then legs."""
        k, per = len(self.data), self.observed[0].size
        if not self.observed.all():
            raise ValueError("pose_blocks needs every marker seen in every pose")

        def split(values: np.ndarray) -> np.ndarray:
            return np.concatenate(
                [values[: k * per].reshape(k, per), values[k * per :].reshape(k, 6)], axis=1
            )

        base = split(self.residuals(z))
        first_pose = len(z) - 6 * k
        steps = [np.array([g]) for g in range(first_pose)] + [
            first_pose + 6 * np.arange(k) + a for a in range(6)
        ]
        blocks = []
        for columns in steps:
            step = np.zeros(len(z))
            step[columns] = DIFFERENCE_STEP
            blocks.append((split(self.residuals(z + step)) - base) / DIFFERENCE_STEP)
        stacked = np.stack(blocks, axis=2)
        return stacked[:, :, :first_pose], stacked[:, :, first_pose:]

    def physical_names(self, direction: np.ndarray, top: int = 3) -> list[tuple[str, float]]:
        """The physical parameters a direction in z mostly moves: [(name, weight)], weights in
        optimisation units, the largest 1 (at most `top`, those above 0.3)."""
        moved = (self.E @ direction) / self.units
        order = np.argsort(-np.abs(moved))
        largest = abs(moved[order[0]]) or 1.0
        return [
            (self.names[i], float(moved[i] / largest)) for i in order[:top] if abs(moved[i]) >= 0.3 * largest
        ]


def _column_groups(sparsity: sparse.csc_matrix) -> list[np.ndarray]:
    """Columns in groups whose residual rows do not overlap (greedy colouring)."""
    groups: list[list[int]] = []
    used: list[np.ndarray] = []
    for column in range(sparsity.shape[1]):
        rows = sparsity.indices[sparsity.indptr[column] : sparsity.indptr[column + 1]]
        for members, taken in zip(groups, used):
            if not taken[rows].any():
                members.append(column)
                taken[rows] = True
                break
        else:
            groups.append([column])
            taken = np.zeros(sparsity.shape[0], bool)
            taken[rows] = True
            used.append(taken)
    return [np.array(members) for members in groups]


@dataclass(frozen=True)
class Identifiability:
    """The column-normalised, noise-weighted Jacobian's condition number and its weakest
    directions: (singular value / largest, [(parameter, weight)])."""

    condition_number: float
    weakest: list = field(default_factory=list)


def identifiability(problem: BundleProblem, jac: np.ndarray) -> Identifiability:
    """Condition number and the WEAKEST_REPORTED least determined parameter combinations."""
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    _, values, vt = np.linalg.svd(jac / norms, full_matrices=False)
    condition = float(values[0] / values[-1]) if values[-1] > 0 else float("inf")
    weakest = []
    for index in range(len(values) - 1, max(len(values) - 1 - WEAKEST_REPORTED, -1), -1):
        weakest.append((float(values[index] / values[0]), problem.physical_names(vt[index] / norms)))
    return Identifiability(condition, weakest)


def describe(combination: list[tuple[str, float]]) -> str:
    """'a vs b' for a weak direction's parameters (signs: + moves with the first, - against)."""
    return " vs ".join(f"{name}" if weight > 0 else f"-{name}" for name, weight in combination) or "?"


def check_identifiable(problem: BundleProblem, jac: np.ndarray) -> Identifiability:
    """InputError when the data cannot determine the free parameters, naming the combination."""
    found = identifiability(problem, jac)
    if not found.condition_number <= MAX_CONDITION:
        raise InputError(
            f"{problem.data.source}: degenerate data: condition number {found.condition_number:.3g} > {MAX_CONDITION:g}, "
            f"{describe(found.weakest[0][1])} cannot be told apart; the poses need rotations about two or more axes, "
            "translations in every direction and markers spread over both images"
        )
    return found


def check_images_plausible(geometry: Geometry, cameras: StereoCameras, data: BundleData) -> None:
    """InputError naming the data row and column of a marker image more than PLAUSIBLE_PIXELS
    from where the starting model puts it at the row's measured pose."""
    distance = np.linalg.norm(predicted_images(geometry, cameras, data.poses) - data.image_points, axis=3)
    far = np.argwhere(np.nan_to_num(distance) > PLAUSIBLE_PIXELS)
    if len(far):
        row, view, marker = (int(i) for i in far[0])
        raise InputError(
            f"{data.source}: data row {row + 1}: m{marker + 1}_{VIEWS[view]}_u/v: "
            f"{distance[row, view, marker]:.1f} px from where {cameras.source} and the measured pose put "
            f"marker {marker + 1} (more than {PLAUSIBLE_PIXELS:g} px: markers swapped, or another rig's files?)"
        )


def _solve(problem: BundleProblem, loss: Loss, scale: float, start: np.ndarray):
    try:
        result = least_squares(
            problem.residuals,
            start,
            jac=problem.jacobian,
            method="trf",
            tr_solver="exact",
            loss=loss,
            f_scale=scale,
            x_scale="jac",
            xtol=1e-10,
            ftol=1e-9,
            gtol=1e-10,
            max_nfev=problem.settings.max_iterations,
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise JobError(f"{problem.data.source}: bundle fit failed: {exc}") from None
    if result.status == 0:  # stopped at max_nfev: a result that only looks like a fit
        raise JobError(
            f"{problem.data.source}: bundle fit failed: not converged in {problem.settings.max_iterations} "
            "evaluations (starting cameras or geometry far off, or markers named wrongly?)"
        )
    if result.status < 0 or not np.all(np.isfinite(result.x)):
        raise JobError(f"{problem.data.source}: bundle fit failed: {result.message}")
    return result


FULL = ("cameras", "geometry", "poses")


def _fit(
    geometry: Geometry,
    cameras: StereoCameras,
    data: BundleData,
    settings: BundleSettings,
    log: Log,
    stage: str,
):
    """(problem, plain or robust least_squares result, robust scale or 0) of the whole fit."""
    free = FULL + (("markers",) if settings.fit_markers else ())
    problem = BundleProblem(geometry, cameras, data, settings, free, log, stage)
    return (problem, *_plain_then_robust(problem, settings.robust))


def _plain_then_robust(problem: BundleProblem, robust: bool):
    """(least_squares result, robust scale or 0): the plain fit, and with `robust` the soft-L1
    fit started from it, its scale from the plain fit's residuals (robust_scale, in standard
    deviations of the given noise, at least 1)."""
    result = _solve(problem, "linear", 1.0, np.zeros(problem.E.shape[1]))
    if not robust:
        return result, 0.0
    scale = robust_scale(result.fun, 1.0)
    return _solve(problem, "soft_l1", scale, result.x), scale


def fit_poses(
    geometry: Geometry, cameras: StereoCameras, data: BundleData, settings: BundleSettings
) -> tuple[np.ndarray, np.ndarray]:
    """(poses (K, 6), image residuals (observed points,) px): each pose fitted to its own images
    and extensions with the cameras and geometry held."""
    poses, images, _ = _located(geometry, cameras, data, settings)
    return poses, images


def _located(
    geometry: Geometry,
    cameras: StereoCameras,
    data: BundleData,
    settings: BundleSettings,
    redundancy: bool = False,
) -> tuple[np.ndarray, np.ndarray, float | None]:
    """fit_poses, and with `redundancy` the image rows' degrees of freedom left by the poses'
    6 unknowns each (image_redundancy)."""
    problem = BundleProblem(geometry, cameras, data, settings, ("poses",))
    result, _ = _plain_then_robust(problem, settings.robust)
    images, _ = problem.parts(result.x)
    left = image_redundancy(problem.jacobian(result.x), len(images)) if redundancy else None
    return problem.scene(result.x)[2], images, left


def image_redundancy(jac: np.ndarray, images: int) -> float:
    """The degrees of freedom a least-squares fit leaves in its first `images` residual rows
    (the image points): the sum over them of 1 - h_ii, h_ii the leverages (the diagonal of the
    hat matrix J (J^T J)^-1 J^T of the noise-weighted Jacobian `jac`). When the noise is as
    weighted up to a common factor, the image residuals' expected sum of squares is the image
    noise variance times this, not times `images`: the fitted parameters absorb the rest."""
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    u, values, _ = np.linalg.svd(jac / norms, full_matrices=False)
    rank = int(np.sum(values > values[0] * 1e-10)) if len(values) and values[0] > 0 else 0
    return float(images - np.sum(np.square(u[:images, :rank])))


def _dof_corrected(rms: float | None, images: int, redundancy: float | None) -> float | None:
    """An image RMS scaled by sqrt(images / redundancy): the image noise it estimates."""
    if rms is None or redundancy is None or not redundancy > 0:
        return None
    return float(rms * np.sqrt(images / redundancy))


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else float("nan")


@dataclass(frozen=True)
class BundleFit:
    """Result of fit_bundle. RMS in px (images) and m (legs); std in SI units."""

    geometry: Geometry  # in the base-frame convention
    cameras: StereoCameras  # in the same frame
    poses: np.ndarray  # (K, 6) fitted poses, same frame
    rms_px_before: float  # starting model, each pose fitted alone
    rms_px_after: float
    rms_px_after_dof: (
        float | None
    )  # rms_px_after * sqrt(image points / their redundancy): the image noise estimate
    rms_leg_before: float  # m
    rms_leg_after: float  # m
    parameters: int  # free parameters, poses included
    parameter_counts: dict
    observations: int  # image points used
    identifiability: Identifiability
    std: dict  # named standard deviations (SI)
    sigma0: float  # a-posteriori standard deviation of unit weight (1: the noise was as given)
    holdout_poses: int
    holdout_rms_px_before: float | None
    holdout_rms_px_after: float | None
    holdout_rms_px_after_dof: float | None  # the same corrected for each held-out pose's own 6 unknowns
    outliers: list  # [(pose 1.., view, marker 1.., residual px)] beyond OUTLIER_SCALES robust scales
    loss: str
    seconds: float
    frame: str  # the base-frame convention of geometry, cameras, poses and std
    tolerance: float  # m, the fitted geometry file's (geometry_fit.fitted_tolerance)


def fit_bundle(
    nominal: Geometry,
    cameras: StereoCameras,
    data: BundleData,
    settings: BundleSettings = BundleSettings(),
    log: Log = lambda message: None,
) -> BundleFit:
    """Fit cameras, geometry (and optionally the marker layout) to `data`, starting from the
    nominal geometry and the cameras (both re-expressed in the base-frame convention first).
    InputError for bad settings or data that cannot determine the parameters, JobError when
    the fit fails."""
    started = time.perf_counter()
    settings.check()
    if len(data) < MIN_POSES:
        raise InputError(f"{data.source}: too few poses: {len(data)} rows, need at least {MIN_POSES}")
    check_plausible(nominal, data.legs())
    check_images_plausible(nominal, cameras, data)
    geometry, cameras, poses = baseframe.express(nominal, cameras, data.poses, settings.frame)
    data = BundleData(data.extensions, poses, data.image_points, data.source)
    start_poses, before_images = fit_poses(
        geometry, cameras, data, settings
    )  # the starting model, each pose alone
    data = BundleData(data.extensions, start_poses, data.image_points, data.source)
    free = FULL + (("markers",) if settings.fit_markers else ())
    start_problem = BundleProblem(geometry, cameras, data, settings, free)
    check_identifiable(start_problem, start_problem.jacobian(np.zeros(start_problem.E.shape[1])))
    log(
        f"bundle: {len(data)} poses, {int(start_problem.observed.sum())} image points, {start_problem.E.shape[1]} free parameters"
    )

    fit_rows, held_rows = holdout_split(len(data), settings.holdout, settings.seed)
    held_before = held_after = held_after_dof = None
    if len(held_rows):
        if len(fit_rows) < MIN_POSES:
            raise InputError(
                f"{data.source}: too few poses: {len(data)} rows leave {len(fit_rows)} to fit once "
                f"{len(held_rows)} are held out (--holdout {settings.holdout:g}); need {MIN_POSES}, or --holdout 0"
            )
        training = data.subset(fit_rows)
        problem, result, _ = _fit(
            geometry, cameras, training, settings, log, f"hold-out fit ({len(fit_rows)} poses)"
        )
        trained_geometry, trained_cameras, _ = problem.scene(result.x)
        held = data.subset(held_rows)
        held_before = _rms(fit_poses(geometry, cameras, held, settings)[1])
        _, held_images, held_redundancy = _located(
            trained_geometry, trained_cameras, held, settings, redundancy=True
        )
        held_after = _rms(held_images)
        held_after_dof = _dof_corrected(held_after, len(held_images), held_redundancy)
        log(f"bundle: {len(held_rows)} held-out poses: {held_before:.4f} px -> {held_after:.4f} px")

    problem, result, scale = _fit(geometry, cameras, data, settings, log, f"fit ({len(data)} poses)")
    _, start_legs = problem.parts(np.zeros(problem.E.shape[1]))
    images, legs = problem.parts(result.x)
    jac = problem.jacobian(result.x)
    found = identifiability(problem, jac)
    dof = max(len(result.fun) - len(result.x), 1)
    whitened = problem.residuals(result.x)
    sigma0 = float(np.sqrt(whitened @ whitened / dof))
    root = _covariance_root(problem, jac, sigma0)
    std = _standard_deviations(problem, root)
    fitted_geometry, fitted_cameras, fitted_poses = problem.scene(result.x)
    g = problem.slices["geometry"][0]
    tolerance = fitted_tolerance(fitted_geometry, fitted_poses, root[g : g + 42], _rms(legs))
    fitted_geometry, fitted_cameras, fitted_poses = baseframe.express(
        fitted_geometry.with_changes(tolerance=tolerance), fitted_cameras, fitted_poses, settings.frame
    )
    fitted_geometry, fitted_cameras = _validated(fitted_geometry, fitted_cameras, nominal, data)
    outliers: list[tuple[int, str, int, float]] = []
    if settings.robust:
        where = np.argwhere(problem.observed)
        beyond = np.abs(images) > OUTLIER_SCALES * scale * settings.image_noise
        marked = sorted({(int(k) + 1, VIEWS[int(v)], int(j) + 1) for k, v, j, _ in where[beyond]})
        outliers = [
            (
                k,
                v,
                j,
                float(
                    np.linalg.norm(
                        images[
                            (where[:, 0] == k - 1) & (where[:, 1] == VIEWS.index(v)) & (where[:, 2] == j - 1)
                        ]
                    )
                ),
            )
            for k, v, j in marked
        ]
    counts = _parameter_counts(problem)
    return BundleFit(
        geometry=fitted_geometry,
        cameras=fitted_cameras,
        poses=fitted_poses,
        rms_px_before=_rms(before_images),
        rms_px_after=_rms(images),
        rms_px_after_dof=_dof_corrected(_rms(images), len(images), image_redundancy(jac, len(images))),
        rms_leg_before=_rms(start_legs),
        rms_leg_after=_rms(legs),
        parameters=int(problem.E.shape[1]),
        parameter_counts=counts,
        observations=int(problem.observed.sum()),
        identifiability=found,
        std=std,
        sigma0=sigma0,
        holdout_poses=len(held_rows),
        holdout_rms_px_before=held_before,
        holdout_rms_px_after=held_after,
        holdout_rms_px_after_dof=held_after_dof,
        outliers=outliers,
        loss="soft_l1" if settings.robust else "linear",
        seconds=time.perf_counter() - started,
        frame=settings.frame,
        tolerance=tolerance,
    )


def _parameter_counts(problem: BundleProblem) -> dict:
    """Free parameters per block (from E's non-zero rows)."""
    counts = {}
    for block, key in (
        ("intrinsics", "intrinsics"),
        ("extrinsics", "camera_placement"),
        ("geometry", "geometry"),
        ("markers", "markers"),
        ("poses", "poses"),
    ):
        start, stop = problem.slices[block]
        counts[key] = int(np.count_nonzero(problem.E[start:stop].getnnz(axis=0)))
    counts["gauge_fixed"] = 6
    return counts


def _covariance_root(problem: BundleProblem, jac: np.ndarray, sigma0: float) -> np.ndarray:
    """R with R Rᵀ = E sigma0² (JᵀJ)⁻¹ Eᵀ, the physical parameters' covariance (SI), by the
    SVD of the column-normalised J, which keeps the precision that forming JᵀJ would lose."""
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    _, values, vt = np.linalg.svd(jac / norms, full_matrices=False)
    return problem.E @ (vt.T / norms[:, None] / values) * sigma0


def _standard_deviations(problem: BundleProblem, root: np.ndarray) -> dict:
    """Named standard deviations (SI) of the physical parameters, from their covariance root."""
    phi_std = np.sqrt(np.einsum("ij,ij->i", root, root))
    g = problem.slices["geometry"][0]
    m0, m1 = problem.slices["markers"]
    return {
        "intrinsics": {
            view: dict(zip(INTRINSICS, phi_std[9 * v : 9 * v + 9].tolist())) for v, view in enumerate(VIEWS)
        },
        "left_rotation": phi_std[18:21].tolist(),  # rad, about the left camera's axes
        "left_t": phi_std[21:24].tolist(),  # m, the base origin in the left camera's frame
        "right_vs_left_rotation": phi_std[24:27].tolist(),
        "right_vs_left_t": phi_std[27:30].tolist(),
        "base_joints": phi_std[g : g + 18].reshape(6, 3).tolist(),
        "platform_joints": phi_std[g + 18 : g + 36].reshape(6, 3).tolist(),
        "leg_length_at_zero": phi_std[g + 36 : g + 42].tolist(),
        "markers": phi_std[m0:m1].reshape(-1, 2).tolist(),
        "poses": phi_std[problem.slices["poses"][0] :].reshape(-1, 6).tolist(),
    }


def _validated(geometry: Geometry, cameras: StereoCameras, nominal: Geometry, data: BundleData):
    """The fitted pair through the file validators (what load_geometry / load_cameras accept)."""
    try:
        geometry = geometry_from_dict(geometry.to_dict(), f"{nominal.source} fitted to {data.source}")
        cameras = cameras_from_dict(cameras.to_dict(), f"{cameras.source} fitted to {data.source}")
    except InputError as exc:
        raise JobError(f"bundle fit failed: the result is not valid: {exc}") from None
    return geometry, cameras
