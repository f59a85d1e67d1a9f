"""Planning the poses at which calibration data is collected.

Choice: a greedy D-optimal design. Random candidate poses are drawn in a box around home,
every one is checked with host.workspace.check_pose (leg limits narrowed by a safety
margin, joint cones, the Jacobian's condition number), and poses are then picked one at a
time to maximise det(J^T J) of the 42-parameter identification Jacobian (see
calibration.geometry_fit), i.e. the volume of information about the parameters. Why:
- D-optimality minimises the volume of the parameters' confidence ellipsoid and does not
  depend on the units of the parameters, so no arbitrary weighting of metres vs radians;
- base and platform joints are told apart only by rotations, and a leg's zero from its
  base joint only by changes of the leg's direction: the design pushes the poses towards
  the workspace's edges in translation and rotation at once, where those effects are
  largest, and a pose that repeats what is already known adds almost nothing, so the
  poses spread over the workspace instead of clustering;
- the leg-length margin keeps every pose clear of the end stops even on a rig whose true
  geometry is a few mm off the nominal one.
The chosen poses are finally ordered by a nearest-neighbour tour from home, so the rig
travels little between them.

For `stewart-calib bundle` (design "bundle") the information is that of the joint fit
(calibration.bundle): the 42 geometry parameters (less the base-frame gauge), the cameras'
free intrinsics and their placement, with each pose's own 6 unknowns eliminated (the Schur
complement of its 12 image and 6 leg residuals), so a pose is worth what it adds about the
shared parameters once it has been located. Lens parameters are told apart by where the
markers fall in the images, so this design also spreads the markers' images over as much of
each image as the workspace allows; on the paper's rig that is about a fifth of it
(image_coverage), and the distortion outside it is left to the board calibration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from calibration.geometry_fit import leg_jacobians
from host.geometry import Geometry
from host.kinematics import POSE_AXES, characteristic_length
from host.workspace import WorkspaceLimits, check_pose
from stewart_common.errors import InputError

#: The fewest poses a plan may have (the issue asks for at least 30; 42 parameters, 7 per leg).
MIN_PLANNED_POSES = 30
#: The most (5 times the default; planning 200 poses takes about 8 s, a minute with --design
#: bundle, and the time grows as the square of the count).
MAX_PLANNED_POSES = 200
#: Candidates drawn per planned pose.
CANDIDATES_PER_POSE = 40
#: Leg-length margin kept from the end stops, as a fraction of the stroke.
STROKE_MARGIN = 0.05


@dataclass(frozen=True)
class PoseRange:
    """Where calibration poses are drawn: x, y within ±translation (m, default 0.35 x the
    platform radius), z within ±lift (m, default a quarter of the stroke), each angle within
    ±tilt (rad); `limits` for check_pose, `accept(pose)` an extra test (e.g. markers_visible)."""

    translation: float | None = None
    lift: float | None = None
    tilt: float = 0.2
    limits: WorkspaceLimits = WorkspaceLimits()
    accept: Callable[[np.ndarray], bool] | None = None


def candidate_poses(
    geometry: Geometry, count: int, rng: np.random.Generator, where: PoseRange = PoseRange()
) -> np.ndarray:
    """Up to `count` random reachable poses (N, 6) in `where`; each passes check_pose with the
    leg limits narrowed by STROKE_MARGIN, and where.accept when given."""
    radius = characteristic_length(geometry)
    stroke = geometry.leg_length_max - geometry.leg_length_min
    translation = 0.35 * radius if where.translation is None else where.translation
    lift = 0.25 * stroke if where.lift is None else where.lift
    tilt, limits, accept = where.tilt, where.limits, where.accept
    safe = geometry.with_changes(
        leg_length_min=geometry.leg_length_min + STROKE_MARGIN * stroke,
        leg_length_max=geometry.leg_length_max - STROKE_MARGIN * stroke,
    )
    half = np.array([translation, translation, lift, tilt, tilt, tilt])
    drawn = rng.uniform(-1.0, 1.0, (count, 6)) * half
    kept = [pose for pose in drawn if not check_pose(safe, pose, limits) and (accept is None or accept(pose))]
    return np.array(kept).reshape(-1, 6)


def d_optimal_selection(geometry: Geometry, candidates: np.ndarray, count: int) -> np.ndarray:
    """Indices of `count` candidates picked greedily to maximise sum over legs of
    log det(J_leg^T J_leg) (determinant lemma: each pick adds log(1 + j^T A^-1 j) per leg)."""
    jac = leg_jacobians(geometry, candidates)  # (C, 6, 7)
    information_inverse = np.repeat(np.eye(7)[None] * 1e6, 6, axis=0)  # A = 1e-6 I to start
    chosen: list[int] = []
    available = np.ones(len(candidates), dtype=bool)
    for _ in range(count):
        leverage = np.einsum("cli,lij,clj->cl", jac, information_inverse, jac)
        gain = np.sum(np.log1p(leverage), axis=1)
        gain[~available] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        for leg in range(6):
            j = jac[best, leg]
            aj = information_inverse[leg] @ j
            information_inverse[leg] -= np.outer(aj, aj) / (1.0 + j @ aj)
    return np.array(chosen)


#: The pose designs: D-optimal for the 42 geometry parameters, or for the bundle fit.
DESIGNS = ("geometry", "bundle")
#: Outline vertices of the marker images in the bundle design's Jacobian (the eccentricity's
#: derivative is a small part of it; the fit itself uses the full outline).
DESIGN_OUTLINE_POINTS = 16
#: Information per optimisation unit (calibration.bundle) that every parameter starts with.
DESIGN_PRIOR = 1e-6


def d_optimal_bundle_selection(geometry: Geometry, cameras, candidates: np.ndarray, count: int) -> np.ndarray:
    """Indices of `count` candidates picked greedily to maximise log det of the bundle fit's
    information about its shared parameters (each pick adds log det(I + F A^-1 F^T), F the
    candidate's Jacobian with its own pose projected out)."""
    from calibration.bundle import FULL, BundleProblem, BundleSettings, predicted_images
    from calibration.dataset import BundleData
    from host.kinematics import extensions_batch

    data = BundleData(
        extensions_batch(geometry, candidates),
        candidates,
        predicted_images(geometry, cameras, candidates, DESIGN_OUTLINE_POINTS),
        "<pose design>",
    )
    problem = BundleProblem(geometry, cameras, data, BundleSettings(), FULL, outline=DESIGN_OUTLINE_POINTS)
    shared, own = problem.pose_blocks(np.zeros(problem.E.shape[1]))
    basis, _ = np.linalg.qr(own)
    reduced = shared - basis @ (basis.transpose(0, 2, 1) @ shared)  # (C, rows, G): the pose located
    inverse = np.eye(shared.shape[2]) / DESIGN_PRIOR
    identity = np.eye(reduced.shape[1])
    chosen: list[int] = []
    available = np.ones(len(candidates), dtype=bool)
    for _ in range(count):
        gain = np.linalg.slogdet(identity + reduced @ inverse @ reduced.transpose(0, 2, 1))[1]
        gain[~available] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        f = reduced[best]
        inverse = inverse - inverse @ f.T @ np.linalg.solve(identity + f @ inverse @ f.T, f @ inverse)
    return np.array(chosen)


def image_coverage(geometry: Geometry, cameras, poses: np.ndarray) -> tuple[float, float]:
    """Share of each image (left, right) inside the convex hull of the markers' images over
    `poses` (centres, px)."""
    import cv2

    from calibration.bundle import predicted_images

    images = predicted_images(geometry, cameras, poses, DESIGN_OUTLINE_POINTS)
    width, height = cameras.image_size
    shares = []
    for view in range(2):
        points = images[:, view].reshape(-1, 2).astype(np.float32)
        shares.append(float(cv2.contourArea(cv2.convexHull(points))) / (width * height))
    return shares[0], shares[1]


def nearest_neighbour_order(poses: np.ndarray, scale: float) -> np.ndarray:
    """Order poses into a short tour starting nearest home (angles weighted by `scale`, m/rad)."""
    weights = np.r_[np.ones(3), np.full(3, scale)]
    remaining = list(range(len(poses)))
    order = []
    current = np.zeros(6)
    while remaining:
        distances = [np.linalg.norm((poses[i] - current) * weights) for i in remaining]
        current = poses[remaining.pop(int(np.argmin(distances)))]
        order.append(current)
    return np.array(order).reshape(-1, 6)


def plan_calibration_poses(
    geometry: Geometry,
    count: int = 40,
    seed: int = 0,
    where: PoseRange = PoseRange(),
    design: str = "geometry",
    cameras=None,
) -> np.ndarray:
    """`count` (>= 30) well-conditioned calibration poses (count, 6), m and rad, relative to home,
    each inside the workspace and in `where` (see the module docstring for the choice);
    design "bundle" needs the cameras (host.vision.cameras.StereoCameras, base frame)."""
    if not MIN_PLANNED_POSES <= count <= MAX_PLANNED_POSES:
        raise InputError(
            f"--poses: need at least {MIN_PLANNED_POSES} and at most {MAX_PLANNED_POSES} calibration poses, got {count}"
        )
    if design not in DESIGNS or (design == "bundle" and cameras is None):
        raise ValueError(f"design must be one of {DESIGNS} (bundle with cameras), got {design!r}")
    rng = np.random.default_rng(seed)
    candidates = candidate_poses(geometry, CANDIDATES_PER_POSE * count, rng, where)
    if len(candidates) < 2 * count:
        raise InputError(
            f"{geometry.source}: only {len(candidates)} reachable candidate poses for {count} calibration poses; "
            "reduce the translation/tilt ranges, check the leg limits (and that the cameras see the platform)"
        )
    if design == "bundle":
        picked = candidates[d_optimal_bundle_selection(geometry, cameras, candidates, count)]
    else:
        picked = candidates[d_optimal_selection(geometry, candidates, count)]
    return nearest_neighbour_order(picked, characteristic_length(geometry))


def markers_visible(geometry: Geometry, cameras, margin: float = 20.0) -> Callable[[np.ndarray], bool]:
    """A pose test: every marker (centre and rim) at least `margin` px inside both images and
    facing both cameras (cameras: host.cameras.StereoCameras in the base frame)."""
    from host.reach import view_violations

    def visible(pose: np.ndarray) -> bool:
        return not view_violations(geometry, pose, cameras, margin)

    return visible


#: Registration poses: home and a step of this size (m, m, m, rad, rad, rad) along each axis.
REGISTRATION_STEP = (0.05, 0.05, 0.04, 0.05, 0.05, 0.05)


def registration_poses(geometry: Geometry, step=REGISTRATION_STEP) -> tuple[np.ndarray, list[str]]:
    """(N, 6) poses for `register` to drive through: home, then plus and minus `step` along each
    pose axis in turn (13 poses, those inside the workspace), and the names of those left out
    for being outside it ("x +0.05", SI). Moderate on purpose: the cameras are not registered yet, so
    nothing can check that the markers stay in view, and the markers' spread over these poses
    (their triangle moved by centimetres and tilted by a few degrees) already fixes the cameras'
    rotation and position."""
    poses = {"home": np.zeros(6)}
    for axis, size in enumerate(step):
        for sign in (1.0, -1.0):
            poses[f"{POSE_AXES[axis]} {sign * size:+g}"] = np.eye(6)[axis] * sign * size
    outside = [name for name, pose in poses.items() if check_pose(geometry, pose)]
    kept = [pose for name, pose in poses.items() if name not in outside]
    if len(kept) < 4:
        raise InputError(f"{geometry.source}: only {len(kept)} registration poses inside the workspace")
    return np.array(kept), outside
