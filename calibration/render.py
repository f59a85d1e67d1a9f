"""Synthetic camera views of a calibration board, for tests and demos.

Each pixel's viewing ray is found by undistorting the pixel (OpenCV's model, iterated to
convergence), intersected with the board plane and used to sample the printed board image;
pixels are supersampled and area-averaged (anti-aliasing), then blurred (optics) and given
Gaussian noise (sensor), with a gentle illumination gradient. Cameras are (K, dist, R, t)
with x_cam = R X + t (metres, pixels), as in the cameras file (docs/files.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.ndimage import map_coordinates

from calibration.boards import Board

UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-14)
#: Printed board resolution used as the texture (pixels per square).
TEXTURE_PIXELS_PER_SQUARE = 64
#: Grey level of whatever is behind the board.
BACKGROUND = 70
#: Spacing (px) of the exactly undistorted pixels that pixel_rays interpolates between.
RAY_GRID = 4


@dataclass(frozen=True)
class SimCamera:
    """A camera to render with: K (3, 3) px, dist (5,), R (3, 3), t (3,) m, size (w, h) px."""

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: tuple[int, int]

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points in the rig frame -> distorted pixels (N, 2)."""
        rvec = cv2.Rodrigues(np.asarray(self.R, dtype=float))[0]
        pixels, _ = cv2.projectPoints(
            np.asarray(points, dtype=float).reshape(-1, 1, 3),
            rvec,
            np.asarray(self.t, dtype=float),
            self.K,
            self.dist,
        )
        return pixels.reshape(-1, 2)


@dataclass(frozen=True)
class RenderNoise:
    """Image degradations: supersampling factor, blur sigma (px), noise sigma (grey levels)."""

    supersample: int = 3
    blur: float = 0.7
    noise: float = 2.0
    gradient: float = 0.15  # relative illumination change across the image


def pixel_rays(camera: SimCamera, supersample: int) -> np.ndarray:
    """(H*s, W*s, 3) undistorted normalised rays (x/z, y/z, 1) through the sub-pixel centres.

    Pixels are undistorted exactly (iterated to convergence) on a grid every RAY_GRID px and
    interpolated by cubic splines in between: the map is smooth, the interpolation error is far
    below 1e-3 px."""
    width, height = camera.size
    knots_u = np.arange(-2 * RAY_GRID, width + 3 * RAY_GRID, RAY_GRID, dtype=float)
    knots_v = np.arange(-2 * RAY_GRID, height + 3 * RAY_GRID, RAY_GRID, dtype=float)
    grid = np.stack(np.meshgrid(knots_u, knots_v), axis=-1).reshape(-1, 1, 2)
    exact = cv2.undistortPoints(grid, camera.K, camera.dist, criteria=UNDISTORT_CRITERIA)
    exact = exact.reshape(len(knots_v), len(knots_u), 2)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    us = (np.arange(width)[:, None] + offsets[None, :]).ravel()
    vs = (np.arange(height)[:, None] + offsets[None, :]).ravel()
    map_u, map_v = np.meshgrid((us - knots_u[0]) / RAY_GRID, (vs - knots_v[0]) / RAY_GRID)
    where = np.stack([map_v.ravel(), map_u.ravel()])
    normal = [
        map_coordinates(exact[..., k], where, order=3, mode="nearest").reshape(map_u.shape) for k in (0, 1)
    ]
    return np.stack([normal[0], normal[1], np.ones(map_u.shape)], axis=2)


def render_board(
    camera: SimCamera,
    board: Board,
    board_to_rig: np.ndarray,
    rng: np.random.Generator,
    noise: RenderNoise = RenderNoise(),
    rays: np.ndarray | None = None,
) -> np.ndarray:
    """A grey uint8 image of `board` placed by the 4x4 transform board -> rig frame."""
    rays = pixel_rays(camera, noise.supersample) if rays is None else rays
    texture, margin = board.image(TEXTURE_PIXELS_PER_SQUARE)
    to_camera = (
        np.asarray(camera.R) @ board_to_rig[:3, :3],
        np.asarray(camera.R) @ board_to_rig[:3, 3] + camera.t,
    )
    rotation, translation = to_camera
    homography = np.column_stack([rotation[:, 0], rotation[:, 1], translation])  # board (x, y, 1) -> ray
    board_points = rays @ np.linalg.inv(homography).T
    w = board_points[..., 2]
    facing = w > 0  # the ray meets the board in front of the camera
    scale = TEXTURE_PIXELS_PER_SQUARE / board.square
    with np.errstate(divide="ignore", invalid="ignore"):
        map_x = np.where(facing, board_points[..., 0] / w * scale + margin - 0.5, -1e6).astype(np.float32)
        map_y = np.where(facing, board_points[..., 1] / w * scale + margin - 0.5, -1e6).astype(np.float32)
    sampled = cv2.remap(
        texture.astype(np.float32),
        map_x,
        map_y,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=BACKGROUND,
    )
    width, height = camera.size
    image = cv2.resize(sampled, (width, height), interpolation=cv2.INTER_AREA)
    ramp = 1.0 - noise.gradient * (np.arange(width)[None, :] / width - 0.5)
    image = 20.0 + (image * 0.85) * ramp  # not quite black, not quite white, uneven light
    if noise.blur > 0:
        image = cv2.GaussianBlur(image, (0, 0), noise.blur)
    image = image + rng.normal(0.0, noise.noise, image.shape)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def board_outline(board: Board) -> np.ndarray:
    """(4, 3) corners of the printed board including one square of white margin (board frame)."""
    width, height = board.size
    s = board.square
    return np.array([[-s, -s, 0], [width + s, -s, 0], [width + s, height + s, 0], [-s, height + s, 0]])


def random_board_poses(
    cameras: list[SimCamera],
    board: Board,
    count: int,
    rng: np.random.Generator,
    distance: tuple[float, float] = (0.45, 0.8),
    tilt: float = 0.6,
    border: float = 12.0,
    turn: float = 0.4,
) -> list[np.ndarray]:
    """`count` 4x4 board -> rig transforms with the whole board (and margin) at least `border` px
    inside every camera's image, facing the cameras, centred `distance` m in front of the first
    camera, turned by the rotation vector (rx, ry, rz): tilted by rx, ry up to `tilt` rad and
    turned in its plane by rz up to `turn` rad (pi: any way up, upside down included)."""
    outline = board_outline(board)
    centre = np.r_[0.5 * np.array(board.size), 0.0]
    poses: list[np.ndarray] = []
    for _ in range(200 * count):
        if len(poses) == count:
            break
        rx, ry = rng.uniform(-tilt, tilt, 2)
        rz = rng.uniform(-turn, turn)
        rotation = cv2.Rodrigues(np.array([rx, ry, rz]))[0]
        depth = rng.uniform(*distance)
        lateral = rng.uniform(-0.25, 0.25, 2) * depth
        transform = np.eye(4)
        transform[:3, :3] = rotation
        transform[:3, 3] = np.r_[lateral, depth] - rotation @ centre
        if all(_inside(camera, transform, outline, border) for camera in cameras):
            poses.append(transform)
    if len(poses) < count:
        raise ValueError(f"could place only {len(poses)} of {count} board views in every camera")
    return poses


def _inside(camera: SimCamera, transform: np.ndarray, outline: np.ndarray, border: float) -> bool:
    points = outline @ transform[:3, :3].T + transform[:3, 3]
    in_camera = points @ np.asarray(camera.R).T + camera.t
    normal = np.asarray(camera.R) @ transform[:3, 2]
    if np.any(in_camera[:, 2] <= 0.1) or normal @ in_camera.mean(axis=0) <= 0:
        return False  # behind the camera, or seen from the back (board z points away from the camera)
    pixels = camera.project(points)
    width, height = camera.size
    return bool(np.all((pixels > border) & (pixels < [width - 1 - border, height - 1 - border])))


def default_stereo_pair(size: tuple[int, int] = (768, 576)) -> tuple[SimCamera, SimCamera]:
    """Two cameras 0.15 m apart, toed in 4 degrees, with different intrinsics and real-looking
    barrel distortion; the left camera is the rig frame."""
    left = SimCamera(
        np.array([[800.0, 0, 390.5], [0, 801.5, 284.0], [0, 0, 1]]),
        np.array([-0.25, 0.11, 0.0008, -0.0005, -0.02]),
        np.eye(3),
        np.zeros(3),
        size,
    )
    rotation = cv2.Rodrigues(np.array([0.01, -0.07, 0.005]))[0]
    centre = np.array([0.15, 0.004, -0.003])
    right = SimCamera(
        np.array([[812.0, 0, 378.0], [0, 812.8, 291.5], [0, 0, 1]]),
        np.array([-0.22, 0.09, -0.0006, 0.0004, -0.01]),
        rotation,
        -rotation @ centre,
        size,
    )
    return left, right


def render_stereo_views(
    board: Board,
    cameras: tuple[SimCamera, ...],
    count: int,
    seed: int,
    noise: RenderNoise = RenderNoise(),
    place=random_board_poses,
) -> tuple[list[tuple[np.ndarray, ...]], list[np.ndarray]]:
    """`count` rendered image tuples (left, right: one per camera) of the board at random poses seen by all
    cameras, and those poses (4x4 board -> rig); `place(cameras, board, count, rng)` draws
    them (default: in front of the first camera, random_board_poses)."""
    rng = np.random.default_rng(seed)
    poses = place(list(cameras), board, count, rng)
    rays = [pixel_rays(camera, noise.supersample) for camera in cameras]
    images = [
        tuple(render_board(c, board, pose, rng, noise, r) for c, r in zip(cameras, rays)) for pose in poses
    ]
    return images, poses


def sim_cameras(cameras) -> tuple[SimCamera, SimCamera]:
    """The pair of a cameras file (host.vision.cameras.StereoCameras) as SimCameras."""
    left, right = (SimCamera(c.K, c.dist, c.R, c.t, c.image_size) for c in cameras.views)
    return left, right


def meeting_point(centres, axes) -> np.ndarray | None:
    """(3,) m: the midpoint of the shortest segment between two lines (points `centres`, unit
    directions `axes`), where two converging cameras' optical axes pass closest; None for
    (nearly) parallel lines."""
    w0 = np.asarray(centres[0], float) - centres[1]
    b = axes[0] @ axes[1]
    denominator = 1.0 - b * b
    if denominator < 1e-9:
        return None
    s = (b * (axes[1] @ w0) - (axes[0] @ w0)) / denominator
    u = ((axes[1] @ w0) - b * (axes[0] @ w0)) / denominator
    return 0.5 * (centres[0] + s * axes[0] + centres[1] + u * axes[1])


def facing_board_poses(
    cameras: list[SimCamera],
    board: Board,
    count: int,
    rng: np.random.Generator,
    spread: float = 0.3,
    tilt: float = 0.5,
    border: float = 12.0,
) -> list[np.ndarray]:
    """`count` 4x4 board -> rig transforms around where the cameras look (meeting_point:
    the platform's distance, for the rig's cameras), each within ±`spread` m of it along every
    axis, facing the cameras' mean position, tilted up to `tilt` rad and turned up to 0.4 rad
    in its plane, the whole board (and margin) at least `border` px inside every image."""
    outline = board_outline(board)
    centre = np.r_[0.5 * np.array(board.size), 0.0]
    centres = [-np.asarray(c.R).T @ c.t for c in cameras]
    target = meeting_point(centres, [np.asarray(c.R)[2] for c in cameras])
    if target is None:
        raise ValueError("the cameras' optical axes are parallel: they look at no common point")
    towards = np.mean(centres, axis=0) - target
    z = -towards / np.linalg.norm(towards)  # board z points away from the cameras
    x = np.cross(np.asarray(cameras[0].R)[1], z)
    x /= np.linalg.norm(x)
    facing = np.column_stack([x, np.cross(z, x), z])
    poses: list[np.ndarray] = []
    for _ in range(200 * count):
        if len(poses) == count:
            break
        turn = cv2.Rodrigues(np.r_[rng.uniform(-tilt, tilt, 2), rng.uniform(-0.4, 0.4)])[0]
        transform = np.eye(4)
        transform[:3, :3] = facing @ turn
        transform[:3, 3] = target + rng.uniform(-spread, spread, 3) - transform[:3, :3] @ centre
        if all(_inside(camera, transform, outline, border) for camera in cameras):
            poses.append(transform)
    if len(poses) < count:
        raise ValueError(f"could place only {len(poses)} of {count} board views in every camera")
    return poses
