"""Stewart platform kinematics, pure numpy, SI units (m, rad).

Pose = (x, y, z, alpha, beta, theta) of the platform frame relative to the home frame;
R = Rz(theta) @ Ry(beta) @ Rx(alpha) (the paper's eq. 5). A platform point p is at
R @ p + (x, y, z + home_height) in the base frame. Leg vectors follow eq. (7), extensions
eq. (8) with `leg_length_at_zero` as the reference length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv

from host.geometry import Geometry
from stewart_common.errors import JobError

POSE_AXES = ("x", "y", "z", "alpha", "beta", "theta")
#: Below this |cos(beta)| the Euler angles are at gimbal lock and theta is set to 0.
GIMBAL_LOCK_COS = 1e-9


class KinematicsError(JobError):
    """Forward kinematics did not converge, or the platform is at a singularity."""


def _rotation_floats(alpha: float, beta: float, theta: float) -> tuple[float, ...]:
    """Eq. (5) as nine plain floats, row by row (m00, m01, m02, m10, ..., m22)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    ct, st = math.cos(theta), math.sin(theta)
    ctsb, stsb = ct * sb, st * sb  # the products ct * sb * sa etc. start with, as Python groups them
    return (
        ct * cb,
        ctsb * sa - st * ca,
        st * sa + ctsb * ca,
        st * cb,
        ct * ca + stsb * sa,
        stsb * ca - ct * sa,
        -sb,
        cb * sa,
        cb * ca,
    )


def rotation(alpha: float, beta: float, theta: float) -> np.ndarray:
    """R = Rz(theta) Ry(beta) Rx(alpha), the paper's eq. (5)."""
    return np.array(_rotation_floats(alpha, beta, theta)).reshape(3, 3)


def _fill_rotations(angles: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Eq. (5) for many poses, entries row by row: angles (3, N) rows alpha, beta, theta ->
    out (9, N) rows m00, m01, ..., m22. Row-wise so every operation runs on contiguous rows."""
    ca, cb, ct = np.cos(angles)
    sa, sb, st = np.sin(angles)
    sbsa, sbca = sb * sa, sb * ca
    np.multiply(ct, cb, out=out[0])
    np.subtract(ct * sbsa, st * ca, out=out[1])
    np.add(st * sa, ct * sbca, out=out[2])
    np.multiply(st, cb, out=out[3])
    np.add(ct * ca, st * sbsa, out=out[4])
    np.subtract(st * sbca, ct * sa, out=out[5])
    np.negative(sb, out=out[6])
    np.multiply(cb, sa, out=out[7])
    np.multiply(cb, ca, out=out[8])
    return out


def rotations(angles: np.ndarray) -> np.ndarray:
    """Vectorised rotation(): (N, 3) angles (alpha, beta, theta) -> (N, 3, 3)."""
    angles = np.asarray(angles, dtype=float)
    entries = _fill_rotations(angles.T, np.empty((9, len(angles))))
    return np.ascontiguousarray(entries.T).reshape(-1, 3, 3)


def _euler(m: tuple[float, ...]) -> tuple[float, float, float]:
    """euler_from_rotation for a rotation given as nine floats, row by row."""
    m00, m01, _, m10, m11, _, m20, m21, m22 = m
    cos_beta = math.hypot(m00, m10)
    beta = math.atan2(-m20, cos_beta)
    if cos_beta > GIMBAL_LOCK_COS:
        return math.atan2(m21, m22), beta, math.atan2(m10, m00)
    sign = 1.0 if beta > 0 else -1.0
    return math.atan2(sign * m01, m11), beta, 0.0


def euler_from_rotation(matrix: np.ndarray) -> tuple[float, float, float]:
    """(alpha, beta, theta) with R = Rz(theta) Ry(beta) Rx(alpha); beta in [-pi/2, pi/2].

    At gimbal lock (beta = ±pi/2) only alpha ∓ theta is defined: theta is set to 0.
    """
    return _euler(tuple(np.asarray(matrix, dtype=float).reshape(9).tolist()))


def pose_to_transform(pose, home_height: float = 0.0) -> np.ndarray:
    """4x4 homogeneous transform platform -> base frame (home_height=0: platform -> home)."""
    x, y, z, alpha, beta, theta = pose
    transform = np.eye(4)
    transform[:3, :3] = rotation(alpha, beta, theta)
    transform[:3, 3] = (x, y, z + home_height)
    return transform


def transform_to_pose(transform: np.ndarray, home_height: float = 0.0) -> np.ndarray:
    """Inverse of pose_to_transform: 4x4 platform -> base transform to a pose (6,)."""
    t = np.asarray(transform, dtype=float)
    return np.array([t[0, 3], t[1, 3], t[2, 3] - home_height, *euler_from_rotation(t[:3, :3])])


def platform_points_in_base(geometry: Geometry, pose, points: np.ndarray) -> np.ndarray:
    """Platform-frame points (N, 3) -> base frame, for one pose."""
    x, y, z, alpha, beta, theta = pose
    return points @ rotation(alpha, beta, theta).T + (x, y, z + geometry.home_height)


def leg_vectors(geometry: Geometry, pose) -> np.ndarray:
    """(6, 3) vectors from each base joint to its platform joint, base frame (eq. 7)."""
    return platform_points_in_base(geometry, pose, geometry.platform_joints) - geometry.base_joints


def _lengths(rows, m: tuple[float, ...], x: float, y: float, z: float) -> list[float]:
    """Leg lengths (m) as plain floats: `rows` is Geometry.joint_rows, `m` a rotation as nine
    floats, (x, y, z) the translation from the home frame."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    out = []
    for px, py, pz, bx, by, bz in rows:
        lx = m00 * px + m01 * py + m02 * pz + x - bx
        ly = m10 * px + m11 * py + m12 * pz + y - by
        lz = m20 * px + m21 * py + m22 * pz + z - bz
        out.append(math.sqrt(lx * lx + ly * ly + lz * lz))
    return out


def leg_lengths(geometry: Geometry, pose) -> np.ndarray:
    """(6,) leg lengths in metres for one pose. Plain float maths: for six legs it beats
    numpy's per-call cost several times over."""
    x, y, z, alpha, beta, theta = np.asarray(pose, dtype=float).tolist()
    return np.array(_lengths(geometry.joint_rows, _rotation_floats(alpha, beta, theta), x, y, z))


#: Poses per block in leg_lengths_batch: a block's temporaries (about 0.7 MB) stay in cache.
_BATCH_BLOCK = 4096


def leg_lengths_batch(geometry: Geometry, poses: np.ndarray) -> np.ndarray:
    """(N, 6) poses -> (N, 6) leg lengths (m), vectorised in cache-sized blocks, pose index
    last so that every operation runs on contiguous rows."""
    poses = np.asarray(poses, dtype=float)
    platform = geometry.platform_joints
    base = (geometry.base_joints - (0.0, 0.0, geometry.home_height)).T[:, :, None]  # (3, 6, 1), home frame
    out = np.empty((len(poses), 6))
    for start in range(0, len(poses), _BATCH_BLOCK):
        block = poses[start : start + _BATCH_BLOCK].T  # (6, n)
        count = block.shape[1]
        matrices = _fill_rotations(block[3:], np.empty((9, count))).reshape(3, 3, count)
        legs = np.matmul(platform, matrices)  # (3, 6, n): legs[i, k] = (R p_k)_i
        legs += block[:3, None, :]
        legs -= base
        legs *= legs
        out[start : start + count] = np.sqrt(legs[0] + legs[1] + legs[2]).T
    return out


def extensions(geometry: Geometry, pose) -> np.ndarray:
    """(6,) actuator extensions s_i = leg length - leg_length_at_zero (eq. 8), metres."""
    return leg_lengths(geometry, pose) - geometry.leg_length_at_zero


def extensions_batch(geometry: Geometry, poses: np.ndarray) -> np.ndarray:
    """(N, 6) poses -> (N, 6) extensions."""
    return leg_lengths_batch(geometry, poses) - geometry.leg_length_at_zero


def _newton_system(
    rows, m: tuple[float, ...], x: float, y: float, z: float, goal: Sequence[float]
) -> tuple[list[float], list[float], list[float]]:
    """FK's Newton system at one pose, plain floats (this is FK's inner loop): the leg-length
    errors L_i - goal_i (m), and J s = e with each row scaled by L_i, as a flat row-major
    list of 36 and a right-hand side of 6. J is d(lengths)/d(translation, small rotation
    vector in the base frame): with q_i = R p_i and l_i the leg vector, a rotation by a small
    w moves q_i by w x q_i, so L_i J_i = (l_i, q_i x l_i), free of Euler-angle singularities.
    Arguments as for _lengths."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    errors: list[float] = []
    scaled: list[float] = []
    rhs: list[float] = []
    for (px, py, pz, bx, by, bz), wanted in zip(rows, goal):
        qx = m00 * px + m01 * py + m02 * pz
        qy = m10 * px + m11 * py + m12 * pz
        qz = m20 * px + m21 * py + m22 * pz
        lx, ly, lz = qx + x - bx, qy + y - by, qz + z - bz
        length = math.sqrt(lx * lx + ly * ly + lz * lz)
        error = length - wanted
        errors.append(error)
        scaled += (lx, ly, lz, qy * lz - qz * ly, qz * lx - qx * lz, qx * ly - qy * lx)
        rhs.append(error * length)
    return errors, scaled, rhs


def jacobian(geometry: Geometry, pose) -> np.ndarray:
    """6x6 d(leg lengths)/d(pose) (m per m, m per rad of each Euler angle), analytic, in float
    maths: the twist Jacobian's rotation part (q_i x u_i, see _newton_system) dotted with the
    angular velocity a unit rate of each angle gives (base frame): R's first column for
    alpha, Rz(theta)'s y axis for beta, z for theta."""
    x, y, z, alpha, beta, theta = np.asarray(pose, dtype=float).tolist()
    m = _rotation_floats(alpha, beta, theta)
    lengths, scaled, _ = _newton_system(geometry.joint_rows, m, x, y, z, (0.0,) * 6)
    m00, m10, m20 = m[0], m[3], m[6]
    ct, st = math.cos(theta), math.sin(theta)
    rows: list[float] = []
    for leg in range(6):
        lx, ly, lz, cx, cy, cz = scaled[6 * leg : 6 * leg + 6]
        rows += (lx, ly, lz, cx * m00 + cy * m10 + cz * m20, cy * ct - cx * st, cz)
    return np.array(rows).reshape(6, 6) / np.array(lengths)[:, None]


def leg_directions(geometry: Geometry, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) poses -> (q, u): q_i = R p_i, the platform joints turned (N, 6, 3, m), and u_i
    the legs' unit vectors base joint -> platform joint (N, 6, 3), base frame."""
    poses = np.asarray(poses, dtype=float)
    moved = np.einsum("nij,kj->nki", rotations(poses[:, 3:]), geometry.platform_joints)
    legs = moved + (poses[:, None, :3] - (geometry.base_joints - (0.0, 0.0, geometry.home_height)))
    return moved, legs / np.sqrt(np.einsum("nki,nki->nk", legs, legs))[:, :, None]


def twist_jacobians(geometry: Geometry, poses: np.ndarray) -> np.ndarray:
    """(N, 6) poses -> (N, 6, 6) d(leg lengths)/d(translation, small rotation vector), base
    frame: the Jacobian of the mechanism itself, without the Euler-angle parametrisation
    (m per m, m per rad). Row i is (u_i, q_i x u_i) (see leg_directions)."""
    moved, units = leg_directions(geometry, poses)
    return np.concatenate((units, np.cross(moved, units)), axis=2)


def twist_jacobian(geometry: Geometry, pose) -> np.ndarray:
    """twist_jacobians for one pose, (6, 6), in float maths (FK's Newton system against
    zero lengths: its errors are the lengths themselves)."""
    x, y, z, alpha, beta, theta = np.asarray(pose, dtype=float).tolist()
    lengths, scaled, _ = _newton_system(
        geometry.joint_rows, _rotation_floats(alpha, beta, theta), x, y, z, (0.0,) * 6
    )
    return np.array(scaled).reshape(6, 6) / np.array(lengths)[:, None]


def characteristic_length(geometry: Geometry) -> float:
    """Mean platform-joint radius (m): the scale that makes rotation columns comparable."""
    return geometry.platform_radius


def _rotation_scale(geometry: Geometry) -> np.ndarray:
    scale = 1.0 / geometry.platform_radius
    return np.array((1.0, 1.0, 1.0, scale, scale, scale))


def condition_number(geometry: Geometry, pose) -> float:
    """Condition number of the twist Jacobian with rotation columns scaled by
    characteristic_length, so it depends neither on metres vs radians nor on Euler angles."""
    singular = np.linalg.svd(twist_jacobian(geometry, pose) * _rotation_scale(geometry), compute_uv=False)
    return float(singular[0] / singular[-1]) if singular[-1] > 0 else math.inf


def condition_numbers(geometry: Geometry, poses: np.ndarray) -> np.ndarray:
    """condition_number for (N, 6) poses -> (N,), vectorised."""
    return np.linalg.cond(twist_jacobians(geometry, poses) * _rotation_scale(geometry))


@dataclass(frozen=True)
class ForwardSolution:
    pose: np.ndarray  # (6,)
    iterations: int
    residual: float  # max |leg length error|, metres


def _rotated(m: tuple[float, ...], wx: float, wy: float, wz: float) -> tuple[float, ...]:
    """exp([w]x) @ m for a rotation m as nine floats and a rotation vector w (rad), by
    Rodrigues' formula; nine floats again."""
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle < 1e-300:
        return m
    kx, ky, kz = wx / angle, wy / angle, wz / angle
    s, c = math.sin(angle), math.cos(angle)
    v = 1.0 - c
    d00, d01, d02 = c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s
    d10, d11, d12 = ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s
    d20, d21, d22 = kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    return (
        d00 * m00 + d01 * m10 + d02 * m20,
        d00 * m01 + d01 * m11 + d02 * m21,
        d00 * m02 + d01 * m12 + d02 * m22,
        d10 * m00 + d11 * m10 + d12 * m20,
        d10 * m01 + d11 * m11 + d12 * m21,
        d10 * m02 + d11 * m12 + d12 * m22,
        d20 * m00 + d21 * m10 + d22 * m20,
        d20 * m01 + d21 * m11 + d22 * m21,
        d20 * m02 + d21 * m12 + d22 * m22,
    )


#: After a Newton step no larger than this (m, rad) the residual is of the order of its
#: square, within the default tolerance for 94% of 1 mm / 1 mrad warm starts: the next
#: check computes the lengths alone, and the Jacobian only if another step is needed.
_SMALL_STEP = 1e-5


def forward_kinematics(
    geometry: Geometry,
    lengths,
    guess=None,
    tolerance: float = 1e-12,
    max_iterations: int = 30,
) -> ForwardSolution:
    """The pose whose leg lengths are `lengths` (m), by Newton-Raphson from `guess` (default:
    home), with the analytic Jacobian. Iterates on the rotation matrix (small-rotation
    updates), so it works at any orientation, gimbal lock included; converges to the
    assembly mode nearest the guess. Raises KinematicsError when it does not reach
    `tolerance` (max leg-length error, m) or meets a singular Jacobian.

    Plain float maths but for the 6x6 solve (LAPACK dgesv, called directly: numpy's solve
    costs twice as much for six unknowns)."""
    target = np.asarray(lengths, dtype=float)
    goal = target.tolist()
    if target.shape != (6,) or not (math.isfinite(sum(goal)) and min(goal) > 0.0):
        raise KinematicsError(f"forward kinematics needs six positive, finite leg lengths, got {target}")
    start = (0.0,) * 6 if guess is None else np.asarray(guess, dtype=float).tolist()
    if len(start) != 6 or not math.isfinite(sum(start)):
        raise KinematicsError(
            f"forward kinematics needs a guess of six finite numbers {','.join(POSE_AXES)}, got {guess}"
        )
    x, y, z, alpha, beta, theta = start
    m = _rotation_floats(alpha, beta, theta)
    rows = geometry.joint_rows
    residual, small_step = math.inf, False
    # every pose visited is finite (finite start, finite steps), so no error is NaN
    for iteration in range(max_iterations + 1):
        scaled = None
        if small_step:
            errors = [length - wanted for length, wanted in zip(_lengths(rows, m, x, y, z), goal)]
        else:
            errors, scaled, rhs = _newton_system(rows, m, x, y, z, goal)
        residual = max(map(abs, errors))
        if residual <= tolerance:
            return ForwardSolution(np.array((x, y, z, *_euler(m))), iteration, residual)
        if iteration == max_iterations:
            break
        if scaled is None:
            errors, scaled, rhs = _newton_system(rows, m, x, y, z, goal)
        _, _, step, info = dgesv(np.fromiter(scaled, float, 36).reshape(6, 6), rhs)
        sx, sy, sz, wx, wy, wz = step.tolist()
        size = sx * sx + sy * sy + sz * sz + wx * wx + wy * wy + wz * wz
        if info > 0 or not math.isfinite(size):
            raise KinematicsError("forward kinematics: singular Jacobian (platform at a singularity)")
        x, y, z = x - sx, y - sy, z - sz
        m = _rotated(m, -wx, -wy, -wz)
        small_step = size <= _SMALL_STEP * _SMALL_STEP
    raise KinematicsError(
        f"forward kinematics did not converge in {max_iterations} iterations "
        f"(leg length residual {residual:.3g} m); try a guess closer to the platform's pose"
    )
