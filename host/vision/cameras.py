"""The stereo cameras: loading and validating the cameras file, projection, undistortion,
epipolar geometry.

OpenCV's model: x_cam = R · X_base + t, pixel = K · distort(x_cam / z),
distortion (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tx, ty]]]]), pixel centres at
integer coordinates. Lengths in metres, image coordinates in pixels.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from stewart_common.errors import InputError
from stewart_common.files import (
    as_array,
    read_yaml_mapping,
    require,
    to_plain,
    warn_misspelt_keys,
    write_yaml,
)

#: Distortion vector lengths OpenCV accepts.
DIST_LENGTHS = (4, 5, 8, 12, 14)
#: |R^T R - I| and |det R - 1| above this make R "not a rotation".
ROTATION_TOLERANCE = 1e-6
#: Undistortion iterates until the normalised step is below this (about 1e-9 px at f = 1000).
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)


@dataclass(frozen=True)
class Camera:
    """One calibrated camera. K (3, 3) px, dist (n,), R (3, 3) base -> camera, t (3,) m,
    image_size (width, height) px."""

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    image_size: tuple[int, int]
    rvec: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "rvec", cv2.Rodrigues(np.asarray(self.R, dtype=float))[0])

    @cached_property
    def centre(self) -> np.ndarray:
        """The optical centre in the base frame (m; computed once, read-only)."""
        return _read_only(-self.R.T @ self.t)

    @cached_property
    def focal(self) -> float:
        """Mean focal length (px)."""
        return 0.5 * (self.K[0, 0] + self.K[1, 1])

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) -> camera frame (N, 3), metres."""
        return np.asarray(points, dtype=float) @ self.R.T + self.t

    def project(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) -> distorted pixel coordinates (N, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        pixels, _ = cv2.projectPoints(points, self.rvec, self.t, self.K, self.dist)
        return pixels.reshape(-1, 2)

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) -> ideal normalised image coordinates (N, 2) (x/z, y/z)."""
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
        normalised = cv2.undistortPoints(pixels, self.K, self.dist, criteria=UNDISTORT_CRITERIA)
        return normalised.reshape(-1, 2)

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit viewing directions (N, 3) in the base frame through the given pixels."""
        normalised = self.undistort(pixels)
        directions = np.column_stack([normalised, np.ones(len(normalised))]) @ self.R
        return directions / np.linalg.norm(directions, axis=1, keepdims=True)

    def scaled(self, factor: float) -> Camera:
        """The same camera with an image `factor` times larger each way (same lens and pose)."""
        K = self.K.copy()
        K[:2, :2] *= factor
        K[:2, 2] = (K[:2, 2] + 0.5) * factor - 0.5  # pixel centres stay at integers
        size = (int(round(self.image_size[0] * factor)), int(round(self.image_size[1] * factor)))
        return Camera(self.name, K, self.dist, self.R, self.t, size)

    def to_dict(self) -> dict:
        """The camera's entry in the cameras file."""
        return {"name": self.name, "K": self.K, "dist": self.dist, "R": self.R, "t": self.t}


@dataclass(frozen=True)
class StereoCameras:
    """The left and right cameras, both in the base frame."""

    left: Camera
    right: Camera
    source: str = field(default="<cameras>", compare=False)

    @property
    def views(self) -> tuple[Camera, Camera]:
        return (self.left, self.right)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) px, shared by both cameras."""
        return self.left.image_size

    @property
    def baseline(self) -> float:
        """Distance between the optical centres (m)."""
        return float(np.linalg.norm(self.left.centre - self.right.centre))

    def relative_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) taking left-camera coordinates to right-camera coordinates."""
        rotation = self.right.R @ self.left.R.T
        return rotation, self.right.t - rotation @ self.left.t

    def essential_matrix(self) -> np.ndarray:
        """E with x_right^T E x_left = 0 for normalised homogeneous image coordinates."""
        rotation, translation = self.relative_pose()
        return _cross_matrix(translation) @ rotation

    def fundamental_matrix(self) -> np.ndarray:
        """F with u_right^T F u_left = 0 for undistorted pixel coordinates."""
        return np.linalg.inv(self.right.K).T @ self.essential_matrix() @ np.linalg.inv(self.left.K)

    @cached_property
    def _essential(self) -> np.ndarray:
        return _read_only(self.essential_matrix())

    def epipolar_distances(self, left_normalised: np.ndarray, right_normalised: np.ndarray) -> np.ndarray:
        """(NL, NR) symmetric epipolar distances in pixels between every left and every right
        point, given in undistorted normalised coordinates (N, 2)."""
        essential = self._essential  # applied to (x, y, 1) without building the homogeneous points
        lines_right = (
            left_normalised @ essential[:, :2].T + essential[:, 2]
        )  # epipolar lines, right view (NL, 3)
        lines_left = right_normalised @ essential[:2] + essential[2]  # epipolar lines, left view (NR, 3)
        algebraic = lines_right[:, :2] @ right_normalised.T + lines_right[:, 2:]  # (NL, NR)
        to_right = np.abs(algebraic) / np.hypot(lines_right[:, 0], lines_right[:, 1])[:, None]
        to_left = np.abs(algebraic) / np.hypot(lines_left[:, 0], lines_left[:, 1])[None, :]
        return 0.5 * (to_right * self.right.focal + to_left * self.left.focal)

    @cached_property
    def _projection(self) -> tuple:
        """Both views' constants for project_rigid: R^T (2, 3, 3), t (2, 1, 3) m, focal
        lengths and principal points (2, 1, 2) px, distortion_terms of the coefficients (each
        (2, 1)) of the shortest of OpenCV's lengths that holds both views' non-zero ones (fewer
        terms to evaluate)."""
        views = self.views
        used = max(
            (int(np.flatnonzero(camera.dist)[-1]) + 1 for camera in views if camera.dist.any()), default=0
        )
        dist = np.zeros((min(n for n in DIST_LENGTHS if n >= used), 2, 1))
        for v, camera in enumerate(views):
            kept = camera.dist[: len(dist)]
            dist[: len(kept), v, 0] = kept
        constants = (
            np.array([camera.R.T for camera in views]),
            np.array([[camera.t] for camera in views]),
            np.array([[[camera.K[0, 0], camera.K[1, 1]]] for camera in views]),
            np.array([[[camera.K[0, 2], camera.K[1, 2]]] for camera in views]),
        )
        return (*(_read_only(array) for array in constants), distortion_terms(_read_only(dist)))

    def project_rigid(self, points: np.ndarray, rotation: np.ndarray, translation) -> np.ndarray:
        """Distorted pixels (2, P, 2) in each view of points (P, 3) of a body placed in the base
        frame by `rotation` (3, 3) and `translation` (3,) m: Camera.project for both views in
        one go, without the Jacobians cv2.projectPoints computes (most of its cost)."""
        rotations_t, t, focal, principal, terms = self._projection
        in_camera = (points @ rotation.T + translation) @ rotations_t + t  # (2, P, 3)
        ideal = in_camera[..., :2] / in_camera[..., 2:]
        distorted = distort(ideal.view(complex)[..., 0], terms)
        return distorted.view(float).reshape(ideal.shape) * focal + principal

    @cached_property
    def _rays(self) -> tuple[tuple[float, ...], ...]:
        """Constants of triangulate, as floats: each view's R row by row, the left centre minus
        the right one, half their sum (m)."""
        left, right = self.left, self.right
        return (
            tuple(left.R.ravel().tolist()),
            tuple(right.R.ravel().tolist()),
            tuple((left.centre - right.centre).tolist()),
            tuple((0.5 * (left.centre + right.centre)).tolist()),
        )

    def triangulate(self, left_normalised: np.ndarray, right_normalised: np.ndarray) -> np.ndarray:
        """Matched normalised points (N, 2) in each view -> base-frame points (N, 3), by the
        midpoint of the common perpendicular of the two rays (unbiased for small noise). On
        floats, point by point: for the few points of a stereo pair five times quicker than
        numpy, whose per-call overhead is most of the work at that size."""
        (
            (l00, l01, l02, l10, l11, l12, l20, l21, l22),
            (r00, r01, r02, r10, r11, r12, r20, r21, r22),
            (w0, w1, w2),
            (m0, m1, m2),
        ) = self._rays
        points = []
        for (x, y), (u, v) in zip(left_normalised.tolist(), right_normalised.tolist()):
            # the rays' directions (x, y, 1) @ R in the base frame
            p0, p1, p2 = x * l00 + y * l10 + l20, x * l01 + y * l11 + l21, x * l02 + y * l12 + l22
            q0, q1, q2 = u * r00 + v * r10 + r20, u * r01 + v * r11 + r21, u * r02 + v * r12 + r22
            a, b, c = p0 * p0 + p1 * p1 + p2 * p2, p0 * q0 + p1 * q1 + p2 * q2, q0 * q0 + q1 * q1 + q2 * q2
            d, e = p0 * w0 + p1 * w1 + p2 * w2, q0 * w0 + q1 * w1 + q2 * w2
            half = 0.5 / (a * c - b * b)
            s, t = (b * e - c * d) * half, (a * e - b * d) * half  # half the distances along the rays
            points.append((s * p0 + t * q0 + m0, s * p1 + t * q1 + m1, s * p2 + t * q2 + m2))
        return np.array(points).reshape(-1, 3)

    def scaled(self, factor: float) -> StereoCameras:
        """Both cameras with images `factor` times larger each way."""
        return StereoCameras(self.left.scaled(factor), self.right.scaled(factor), self.source)

    def to_dict(self) -> dict:
        """The cameras-file schema (docs/files.md)."""
        return {"image_size": list(self.image_size), "cameras": [self.left.to_dict(), self.right.to_dict()]}


def distortion_terms(dist) -> tuple:
    """distort's form of a distortion vector (k1, k2, p1, p2, ...), each coefficient
    broadcasting against z: k1, k2, the tangential pair as q = p2 + i p1 and 2 conj(q), then the
    rest; a tuple, built once per cameras rather than per projection (unpacking an array and
    forming q cost a third of distort)."""
    k1, k2, p1, p2, *more = dist
    tangential = p2 + 1j * p1
    return (k1, k2, tangential, 2.0 * tangential.conjugate(), *more)


def distort(z: np.ndarray, terms: tuple) -> np.ndarray:
    """OpenCV's lens distortion of ideal normalised coordinates z = x/z + i y/z (complex):
    radial (k1, k2, k3; k4, k5, k6 dividing), tangential (p1, p2), thin prism (s1..s4), sensor
    tilt (tau_x, tau_y), for a distortion vector of 4, 5, 8, 12 or 14 coefficients given as
    its distortion_terms. Returns the distorted normalised coordinates, complex.

    With q = p2 + i p1 the tangential term is q r^2 + 2 z Re(conj(q) z), OpenCV's
    (2 p1 x y + p2 (r^2 + 2 x^2), p1 (r^2 + 2 y^2) + 2 p2 x y)."""
    k1, k2, tangential, twice_conjugate, *more = terms
    r2 = (z * z.conjugate()).real
    quadratic = k2 + r2 * more[0] if more else k2
    radial = 1.0 + r2 * (k1 + r2 * quadratic)
    if len(more) >= 4:
        radial = radial / (1.0 + r2 * (more[1] + r2 * (more[2] + r2 * more[3])))
    distorted = z * (radial + (twice_conjugate * z).real) + tangential * r2
    if len(more) >= 8:
        s1, s2, s3, s4 = more[4:8]
        distorted = distorted + r2 * ((s1 + 1j * s3) + r2 * (s2 + 1j * s4))
    if len(more) == 10:
        distorted = _tilt(distorted, more[8], more[9])
    return distorted


def _tilt(z: np.ndarray, tau_x, tau_y) -> np.ndarray:
    """OpenCV's tilted-sensor projection (computeTiltProjectionMatrix) of distorted
    normalised coordinates z (complex), angles in radians broadcasting against them."""
    cx, sx, cy, sy = np.cos(tau_x), np.sin(tau_x), np.cos(tau_y), np.sin(tau_y)
    # rot = Ry(tau_y) Rx(tau_x); tilt = [[r22, 0, -r02], [0, r22, -r12], [0, 0, 1]] rot
    r00, r01, r02 = cy, sy * sx, -sy * cx
    r11, r12 = cx, sx
    r20, r21, r22 = sy, -cy * sx, cy * cx
    x, y = z.real, z.imag
    hx = (r22 * r00 - r02 * r20) * x + (r22 * r01 - r02 * r21) * y
    hy = -r12 * r20 * x + (r22 * r11 - r12 * r21) * y
    return (hx + 1j * hy) / (r20 * x + r21 * y + r22)


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


#: The keys of an entry of `cameras:` (Camera.to_dict's).
CAMERA_KEYS = ("name", "K", "dist", "R", "t")


def _field(data: dict, key: str, where: str, source: str):
    if data.get(key) is None:
        raise InputError(f"{source}: {where}.{key}: missing")
    return data[key]


def camera_from_dict(data, index: int, image_size: tuple[int, int], source: str) -> Camera:
    """Validate one entry of `cameras:`; errors name `cameras[i].<field>`."""
    where = f"cameras[{index}]"
    if not isinstance(data, dict):
        raise InputError(f"{source}: {where}: expected a mapping with name, K, dist, R, t")
    warn_misspelt_keys(data, CAMERA_KEYS, source, f"{where}.")
    name = data.get("name", ("left", "right")[index])
    if not isinstance(name, str) or not name:
        raise InputError(f"{source}: {where}.name: expected a non-empty string, got {name!r}")
    K = as_array(_field(data, "K", where, source), f"{where}.K", source, (3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{source}: {where}.K: focal lengths K[0][0], K[1][1] must be > 0")
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(f"{source}: {where}.K: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    dist = as_array(_field(data, "dist", where, source), f"{where}.dist", source, (None,))
    if len(dist) not in DIST_LENGTHS:
        raise InputError(f"{source}: {where}.dist: expected 4, 5, 8, 12 or 14 coefficients, got {len(dist)}")
    R = as_array(_field(data, "R", where, source), f"{where}.R", source, (3, 3))
    orthogonality = np.max(np.abs(R.T @ R - np.eye(3)))
    if orthogonality > ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1.0) > ROTATION_TOLERANCE:
        raise InputError(
            f"{source}: {where}.R: not a rotation matrix (|R^T R - I| = {orthogonality:.2g}, det = {np.linalg.det(R):.6g})"
        )
    t = as_array(_field(data, "t", where, source), f"{where}.t", source, (3,))
    return Camera(name, K, dist, R, t, image_size)


def cameras_from_dict(data: dict, source: str = "<cameras>") -> StereoCameras:
    """Validate a parsed cameras mapping (docs/files.md); InputError naming file and field."""
    warn_misspelt_keys(data, ("image_size", "cameras"), source)  # more keys are allowed, as in geometry files
    size = as_array(require(data, "image_size", source), "image_size", source, (2,))
    if np.any(size < 1) or np.any(size != np.round(size)):
        raise InputError(
            f"{source}: image_size: expected two positive integers [width, height], got {to_plain(size)}"
        )
    image_size = (int(size[0]), int(size[1]))
    entries = require(data, "cameras", source)
    if not isinstance(entries, list) or len(entries) != 2:
        count = len(entries) if isinstance(entries, list) else type(entries).__name__
        raise InputError(f"{source}: cameras: expected a list of two cameras (left, right), got {count}")
    left, right = (camera_from_dict(entry, i, image_size, source) for i, entry in enumerate(entries))
    stereo = StereoCameras(left, right, source)
    if stereo.baseline < 1e-6:
        raise InputError(f"{source}: cameras: the two cameras are at the same place (baseline 0)")
    return stereo


def load_cameras(path: str | os.PathLike) -> StereoCameras:
    """Read and validate a cameras YAML file."""
    return cameras_from_dict(read_yaml_mapping(path), source=str(path))


def save_cameras(cameras: StereoCameras, path: str | os.PathLike, header: str = "") -> None:
    """Write a cameras file (the schema load_cameras reads), atomically."""
    write_yaml(path, cameras.to_dict(), header=header)


def look_at(
    name: str, K: np.ndarray, dist, position, target, image_size: tuple[int, int], up=(0.0, 0.0, 1.0)
) -> Camera:
    """A camera at `position` (m, base frame) looking at `target`, image rows going down
    towards `up`'s opposite. For examples, simulations and tests."""
    position, target = np.asarray(position, dtype=float), np.asarray(target, dtype=float)
    forward = target - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=float))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = np.vstack([right, down, forward])
    return Camera(
        name, np.asarray(K, dtype=float), np.asarray(dist, dtype=float), R, -R @ position, image_size
    )
