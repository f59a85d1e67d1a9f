"""Fitting the platform's 42 kinematic parameters to calibration data (D.csv).

Parameters (m): base_joints (6 x xyz, base frame), platform_joints (6 x xyz, platform frame)
and leg_length_at_zero (6). Residual of leg i at data row k:

    r_ki = |R_k p_i + t_k - b_i| - l0_i - s_ki

(the extension that IK of the measured pose predicts with the candidate geometry minus the
recorded extension), minimised with scipy.optimize.least_squares.

Identifiability (the gauge question). The measured poses fix both frames: the base frame is
the one the cameras were registered to, the platform frame the one the markers define (their
platform-frame coordinates are taken as given and not fitted). With the frames fixed there is
no exact gauge freedom left, and leg i's residuals depend only on its own 7 parameters
(b_i, p_i, l0_i), so the 42-parameter problem is six independent 7-parameter ones; all 42 are
identifiable when, for every leg, the 7 columns [-u, R^T u, -1] (u the leg's unit vector) are
independent over the data. What makes them independent, and what breaks it:
- b_i and p_i are told apart only by rotation: with no rotation, R = I, only p_i - b_i is
  seen (3 directions lost per leg); with rotation about one axis only, one more is lost;
- l0_i and the component of b_i along the leg are told apart only by changes of the leg's
  direction u (translations and rotations that swing the leg).
So the fitted base joints are "base joints in the cameras' base frame": an error in the
cameras' registration moves them rigidly with it, which is what a controller that measures in
that frame needs. The data set is checked before fitting: the per-leg Jacobian (columns
scaled to unit norm) must have a condition number below MAX_CONDITION, else the set is
degenerate and the error names the least determined combination.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.optimize import least_squares

from calibration.dataset import CalibrationData
from host.geometry import Geometry, geometry_from_dict
from host.kinematics import POSE_AXES, leg_lengths_batch, rotations
from stewart_common.errors import InputError, JobError

PARAMETERS = 42
#: The fewest data rows accepted (7 parameters per leg, plus redundancy and a hold-out).
MIN_POSES = 12
#: Largest condition number of a leg's column-normalised identification Jacobian.
MAX_CONDITION = 1e5
#: Robust loss scale = this many robust standard deviations (MAD) of the plain fit's residuals.
ROBUST_SCALE_SIGMAS = 2.5
#: Default fraction of rows held out of the fit for validation.
DEFAULT_HOLDOUT = 0.2
#: How far (m) a row's leg length may lie outside the nominal [leg_length_min, leg_length_max]
#: and still be a plausible measurement of the rig (at least 50 mm, or 10 % of the range).
PLAUSIBLE_MARGIN = 0.05
#: Largest plausible tilt or turn of the platform (rad).
PLAUSIBLE_ANGLE = np.pi / 2


def parameter_names() -> list[str]:
    """Names of the 42 parameters in vector order."""
    names = [f"base_joints[{i + 1}].{c}" for i in range(6) for c in "xyz"]
    names += [f"platform_joints[{i + 1}].{c}" for i in range(6) for c in "xyz"]
    return names + [f"leg_length_at_zero[{i + 1}]" for i in range(6)]


def leg_columns(leg: int) -> np.ndarray:
    """Indices in the 42-vector of leg `leg`'s (0-based) 7 parameters: b_i xyz, p_i xyz, l0_i."""
    return np.r_[3 * leg : 3 * leg + 3, 18 + 3 * leg : 18 + 3 * leg + 3, 36 + leg]


def pack(geometry: Geometry) -> np.ndarray:
    """Geometry -> the 42-vector (m)."""
    return np.r_[geometry.base_joints.ravel(), geometry.platform_joints.ravel(), geometry.leg_length_at_zero]


def unpack(nominal: Geometry, vector: np.ndarray) -> Geometry:
    """The 42-vector -> a Geometry with the nominal's other fields (home height, limits, markers)."""
    vector = np.asarray(vector, dtype=float)
    return nominal.with_changes(
        base_joints=vector[:18].reshape(6, 3).copy(),
        platform_joints=vector[18:36].reshape(6, 3).copy(),
        leg_length_at_zero=vector[36:].copy(),
    )


def _legs(geometry: Geometry, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3) rotations and (N, 6, 3) leg vectors for poses (N, 6)."""
    rot = rotations(poses[:, 3:])
    legs = np.einsum("nij,kj->nki", rot, geometry.platform_joints)
    legs += poses[:, None, :3] + (0.0, 0.0, geometry.home_height) - geometry.base_joints
    return rot, legs


def residuals(geometry: Geometry, data: CalibrationData) -> np.ndarray:
    """(N, 6) predicted minus recorded extensions (m)."""
    _, legs = _legs(geometry, data.poses)
    return np.linalg.norm(legs, axis=2) - geometry.leg_length_at_zero - data.extensions


def leg_jacobians(geometry: Geometry, poses: np.ndarray) -> np.ndarray:
    """(N, 6, 7) d r_ki / d(b_i xyz, p_i xyz, l0_i): [-u, R^T u, -1]."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    rot, legs = _legs(geometry, poses)
    units = legs / np.linalg.norm(legs, axis=2, keepdims=True)
    platform = np.einsum("nji,nkj->nki", rot, units)
    return np.concatenate((-units, platform, -np.ones(units.shape[:2] + (1,))), axis=2)


def full_jacobian(geometry: Geometry, poses: np.ndarray) -> np.ndarray:
    """(N*6, 42) Jacobian of the flattened residuals (row k*6 + i) with respect to pack()."""
    legs = leg_jacobians(geometry, poses)
    jac = np.zeros((len(legs), 6, PARAMETERS))
    for leg in range(6):
        jac[:, leg, leg_columns(leg)] = legs[:, leg, :]
    return jac.reshape(-1, PARAMETERS)


def identification_condition(geometry: Geometry, poses: np.ndarray) -> tuple[float, int, np.ndarray]:
    """Condition number of the column-normalised identification Jacobian, the leg (0-based)
    where it is worst, and that leg's least determined direction (7,) in its parameters."""
    legs = leg_jacobians(geometry, poses)
    worst = (0.0, 0, np.zeros(7))
    largest, smallest = 0.0, np.inf
    for leg in range(6):
        columns = legs[:, leg, :]
        scaled = columns / np.maximum(np.linalg.norm(columns, axis=0), 1e-300)
        _, values, vt = np.linalg.svd(scaled, full_matrices=False)
        largest = max(largest, values[0])
        if values[-1] < smallest:
            smallest = values[-1]
            worst = (0.0, leg, vt[-1])
    condition = largest / smallest if smallest > 0 else np.inf
    return float(condition), worst[1], worst[2]


def check_plausible(geometry: Geometry, data: CalibrationData) -> None:
    """InputError naming the data row and column when a row cannot be a measurement of this
    rig: an angle beyond ±PLAUSIBLE_ANGLE, or an extension or measured pose whose leg length
    is outside the nominal leg range widened by the margin (a unit slip, a corrupted row)."""
    low, high = geometry.leg_length_min, geometry.leg_length_max
    margin = max(PLAUSIBLE_MARGIN, 0.1 * (high - low))
    band = f"the nominal {low:g}..{high:g} m \u00b1 {margin:g} m"
    for row in range(len(data)):
        for axis in range(3, 6):
            angle = data.poses[row, axis]
            if abs(angle) > PLAUSIBLE_ANGLE:
                raise InputError(
                    f"{data.source}: data row {row + 1}: {POSE_AXES[axis]}: {angle:g} rad is beyond "
                    f"\u00b1{PLAUSIBLE_ANGLE:.4g} rad"
                )
    lengths = geometry.leg_length_at_zero + data.extensions
    pose_lengths = leg_lengths_batch(geometry, data.poses)
    for values, what in ((lengths, "extension"), (pose_lengths, "pose")):
        outside = (values < low - margin) | (values > high + margin)
        if outside.any():
            row, leg = (int(i) for i in np.argwhere(outside)[0])
            field = f"s{leg + 1}" if what == "extension" else "pose (x..theta)"
            raise InputError(
                f"{data.source}: data row {row + 1}: {field}: puts leg {leg + 1} at "
                f"{values[row, leg]:.4g} m, outside {band}"
            )


def check_identifiable(geometry: Geometry, data: CalibrationData) -> float:
    """InputError when the pose set cannot determine all 42 parameters; else the condition number."""
    if len(data) < MIN_POSES:
        raise InputError(f"{data.source}: too few poses: {len(data)} rows, need at least {MIN_POSES}")
    condition, leg, direction = identification_condition(geometry, data.poses)
    if not condition <= MAX_CONDITION:
        local = [
            "base_joints",
            "base_joints",
            "base_joints",
            "platform_joints",
            "platform_joints",
            "platform_joints",
            "leg_length_at_zero",
        ]
        axes = "xyzxyz "
        top = np.argsort(-np.abs(direction))[:2]
        combination = " vs ".join(f"{local[j]}[{leg + 1}]{('.' + axes[j]) if j < 6 else ''}" for j in top)
        raise InputError(
            f"{data.source}: degenerate pose set: condition number {condition:.3g} > {MAX_CONDITION:g}, "
            f"{combination} cannot be told apart; the poses need rotations about two or more axes and "
            "translations in every direction"
        )
    return condition


#: The least-squares losses the fits use: plain, then soft L1 to down-weight outliers.
Loss = Literal["linear", "soft_l1"]


@dataclass(frozen=True)
class GeometryFit:
    """Result of fit_geometry. RMS values are of leg-extension residuals (m)."""

    geometry: Geometry
    rms_before: float  # nominal geometry, all rows
    rms_after: float  # fitted geometry, all rows
    std: np.ndarray  # (42,) standard deviation of each parameter (m), from the Jacobian
    tolerance: float  # m, the geometry file's: see fitted_tolerance
    condition_number: float  # of the column-normalised identification Jacobian
    rows: int  # rows used in the final fit
    holdout_rows: int  # rows held out in the validation fit (0: no validation)
    holdout_rms_before: float | None  # nominal geometry on the held-out rows
    holdout_rms_after: float | None  # geometry fitted without them, on the held-out rows
    outliers: int  # residuals beyond 3 robust scales (robust fits), else 0
    loss: str


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _solve(nominal: Geometry, data: CalibrationData, loss: Loss, scale: float, start: np.ndarray):
    def fun(vector):
        return residuals(unpack(nominal, vector), data).ravel()

    def jac(vector):
        return full_jacobian(unpack(nominal, vector), data.poses)

    try:
        result = least_squares(
            fun,
            start,
            jac=jac,
            method="trf",
            loss=loss,
            f_scale=scale,
            x_scale="jac",
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
            max_nfev=200,
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise JobError(f"{data.source}: geometry fit failed: {exc}") from None
    if result.status <= 0 or not np.all(np.isfinite(result.x)):
        raise JobError(f"{data.source}: geometry fit failed: {result.message}")
    return result


def robust_scale(residuals: np.ndarray, floor: float) -> float:
    """Soft-L1 loss scale: ROBUST_SCALE_SIGMAS robust standard deviations (1.4826 x the median
    absolute deviation) of a plain fit's residuals, at least `floor` (their units)."""
    spread = residuals - np.median(residuals)
    return max(ROBUST_SCALE_SIGMAS * 1.4826 * float(np.median(np.abs(spread))), floor)


def _fit_vector(nominal: Geometry, data: CalibrationData, robust: bool) -> tuple[np.ndarray, float, int]:
    """Best 42-vector, the robust scale used (m; 0 for a plain fit) and the outlier count."""
    plain = _solve(nominal, data, "linear", 1.0, pack(nominal))
    if not robust:
        return plain.x, 0.0, 0
    scale = robust_scale(plain.fun, 1e-7)
    result = _solve(nominal, data, "soft_l1", scale, plain.x)
    return result.x, scale, int(np.sum(np.abs(result.fun) > 3 * scale))


def covariance_root(geometry: Geometry, data: CalibrationData) -> np.ndarray:
    """(42, r) R with R Rᵀ = s² (JᵀJ)⁺, the parameters' covariance (m²), s² = SSR / (rows*6 -
    42); from J's singular value decomposition."""
    jac = full_jacobian(geometry, data.poses)
    res = residuals(geometry, data).ravel()
    variance = float(res @ res) / max(res.size - PARAMETERS, 1)
    _, values, vt = np.linalg.svd(jac, full_matrices=False)
    kept = values > values[0] * 1e-15
    return vt[kept].T / values[kept] * np.sqrt(variance)


def parameter_std(root: np.ndarray) -> np.ndarray:
    """Standard deviations (m) of the parameters of covariance root `root` (covariance_root)."""
    return np.sqrt(np.einsum("ij,ij->i", root, root))


def fitted_tolerance(geometry: Geometry, poses: np.ndarray, root: np.ndarray, residual: float) -> float:
    """The tolerance (m) a fitted geometry file states (docs/calibration.md): sqrt(σ² + ρ²),
    σ the largest standard deviation of a leg length the fitted geometry predicts at the fit's
    poses (from the 42 parameters' covariance root `root`, correlations and all) and ρ the
    fit's leg residual RMS (m: what its model leaves). A box of ±t on every parameter moves
    leg i at pose k by up to t times the l1 norm of its Jacobian row, [-u, Rᵀu, -1], which is
    at least 3: so the box holds every leg length's error at three of those deviations, and
    the correction's limits (host.loop.correction_limits) what it can need. The parameters
    themselves are less well known than that (a base joint along its leg trades with its leg
    zero), but their combinations the legs see are what the loop corrects."""
    legs = full_jacobian(geometry, poses) @ root
    sigma = float(np.sqrt(np.einsum("ij,ij->i", legs, legs).max()))
    return float(np.hypot(sigma, residual))


def holdout_split(rows: int, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded split of row indices into (fit, held out); at least one held-out row if fraction > 0."""
    order = np.random.default_rng(seed).permutation(rows)
    count = int(round(rows * fraction))
    count = max(count, 1) if fraction > 0 else 0
    return np.sort(order[count:]), np.sort(order[:count])


def fit_geometry(
    nominal: Geometry,
    data: CalibrationData,
    robust: bool = False,
    holdout: float = DEFAULT_HOLDOUT,
    seed: int = 0,
) -> GeometryFit:
    """Fit the 42 parameters to `data`, starting from `nominal`.

    Validation: a fit on the rows left after holding out `holdout` of them (seeded) is scored
    on the held-out rows; the returned geometry is then fitted on all rows. InputError for a
    data set that cannot determine the parameters, JobError when the fit fails.
    """
    if not 0.0 <= holdout < 0.5:
        raise InputError(f"--holdout: must be in [0, 0.5), got {holdout}")
    check_plausible(nominal, data)
    condition = check_identifiable(nominal, data)
    fit_rows, held_rows = holdout_split(len(data), holdout, seed)
    if len(held_rows) and len(fit_rows) < MIN_POSES:
        raise InputError(
            f"{data.source}: too few poses: {len(data)} rows leave {len(fit_rows)} to fit once "
            f"{len(held_rows)} are held out (--holdout {holdout:g}); need {MIN_POSES} to fit, or --holdout 0"
        )
    holdout_before = holdout_after = None
    if len(held_rows):
        training = data.subset(fit_rows)
        check_identifiable(nominal, training)
        vector, _, _ = _fit_vector(nominal, training, robust)
        held = data.subset(held_rows)
        holdout_before = _rms(residuals(nominal, held))
        holdout_after = _rms(residuals(unpack(nominal, vector), held))
    vector, _, outliers = _fit_vector(nominal, data, robust)
    fitted = unpack(nominal, vector)
    root = covariance_root(fitted, data)
    rms_after = _rms(residuals(fitted, data))
    tolerance = fitted_tolerance(fitted, data.poses, root, rms_after)
    fitted = fitted.with_changes(tolerance=tolerance)
    try:
        fitted = geometry_from_dict(fitted.to_dict(), f"{nominal.source} fitted to {data.source}")
    except InputError as exc:
        raise JobError(f"geometry fit failed: the fitted geometry is not valid: {exc}") from None
    return GeometryFit(
        geometry=fitted,
        rms_before=_rms(residuals(nominal, data)),
        rms_after=rms_after,
        std=parameter_std(root),
        tolerance=tolerance,
        condition_number=condition,
        rows=len(data),
        holdout_rows=len(held_rows),
        holdout_rms_before=holdout_before,
        holdout_rms_after=holdout_after,
        outliers=outliers,
        loss="soft_l1" if robust else "linear",
    )
