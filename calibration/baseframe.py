"""The base-frame convention of a calibration: where the base frame sits, defined by the base
joints alone, so that it can be rebuilt on the rig (by surveying the six joints) and applied
to any (geometry, cameras) pair, a fitted one or the truth of a simulation.

The convention (m, rad):
- origin: the centroid of the six base joints;
- z: the normal of their least-squares plane, pointing to the platform (to the side of the
  home pose's platform centre, (0, 0, home_height) in the current frame);
- x: from the origin towards the midpoint of base joints 1 and 2, projected into that plane;
  y = z x x.
The nominal examples/paper-rig.yaml is in it exactly (joints in z = 0, centroid at the origin,
joints 1 and 2 symmetric about +x), so a perfect rig's frame is the nominal one. The home frame
is this frame lifted by home_height along z; poses are relative to it as everywhere.

Why a convention is needed: moving the whole scene (base joints, cameras, every pose) rigidly
changes no residual of the bundle fit, so the data cannot say where the base frame is.
Poses, platform joints, leg zeros and the markers are in the platform frame or along the
legs and do not change with it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calibration.register import registered_cameras
from host.geometry import Geometry
from host.kinematics import pose_to_transform, transform_to_pose
from host.vision.cameras import StereoCameras

#: Central-difference step (m) for the convention's sensitivity to the base joints.
SENSITIVITY_STEP = 1e-6


def base_frame(base_joints: np.ndarray, home_height: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, o) of the convention's frame in the current base frame: X_current = R X_conv + o."""
    joints = np.asarray(base_joints, dtype=float)
    origin = joints.mean(axis=0)
    normal = np.linalg.svd(joints - origin)[2][2]
    if normal @ (np.array([0.0, 0.0, home_height]) - origin) < 0:
        normal = -normal
    towards = 0.5 * (joints[0] + joints[1]) - origin
    x = towards - (towards @ normal) * normal
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(normal, x), normal]), origin


def frame_offset(base_joints: np.ndarray, home_height: float) -> np.ndarray:
    """(6,) how far the current frame is from the convention's: rotation vector (rad) and
    origin (m) of base_frame; zeros for a geometry in the convention."""
    rotation, origin = base_frame(base_joints, home_height)
    return np.r_[Rotation.from_matrix(rotation).as_rotvec(), origin]  # (cv2.Rodrigues is 0 below 1e-5 rad)


def frame_sensitivity(geometry: Geometry) -> np.ndarray:
    """(6, 18) d frame_offset / d base_joints (row-major 6 x xyz), by central differences."""
    flat = geometry.base_joints.ravel()
    columns = []
    for j in range(flat.size):
        step = np.zeros_like(flat)
        step[j] = SENSITIVITY_STEP
        plus = frame_offset((flat + step).reshape(6, 3), geometry.home_height)
        minus = frame_offset((flat - step).reshape(6, 3), geometry.home_height)
        columns.append((plus - minus) / (2 * SENSITIVITY_STEP))
    return np.column_stack(columns)


def express(geometry: Geometry, cameras: StereoCameras | None = None, poses: np.ndarray | None = None):
    """(geometry, cameras, poses) re-expressed in the convention's base frame: base joints and
    cameras moved, poses (K, 6) relative to the new home frame; the physical rig, the
    platform-frame quantities and every image unchanged. cameras/poses None: returned None."""
    rotation, origin = base_frame(geometry.base_joints, geometry.home_height)
    moved = geometry.with_changes(base_joints=(geometry.base_joints - origin) @ rotation)
    placed = None if cameras is None else registered_cameras(cameras, rotation, origin)
    if poses is None:
        return moved, placed, None
    to_new = np.eye(4)
    to_new[:3, :3], to_new[:3, 3] = rotation.T, -rotation.T @ origin
    new_poses = np.array([transform_to_pose(to_new @ pose_to_transform(pose, geometry.home_height), geometry.home_height)
                          for pose in np.asarray(poses, dtype=float).reshape(-1, 6)])
    return moved, placed, new_poses
