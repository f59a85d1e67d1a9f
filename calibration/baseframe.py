"""The base-frame conventions of a calibration: where the base frame sits, defined so that a
person can rebuild it on the rig and apply it to any (geometry, cameras) pair, a fitted one
or the truth of a simulation (m, rad).

- `zero-pose` (the default): the platform frame (the one its markers define) where every leg
  reads extension 0 is the home frame; the base frame is that frame lowered by home_height
  along its own z. On the rig: drive all six legs to 0 and measure the markers. The data
  determine it as well as they determine any pose near home.
- `base-joints`: origin at the centroid of the six base joints; z the normal of their
  least-squares plane, pointing to the platform (to the side of the home pose's platform
  centre, (0, 0, home_height) in the current frame); x from the origin towards the midpoint of
  base joints 1 and 2, projected into that plane; y = z x x. On the rig: survey the six
  joints. The data see a base joint only through its leg, where its height trades against the
  leg's zero, so this frame is as uncertain as those heights (docs/calibration.md).

The nominal examples/paper-rig.yaml is in both exactly (joints in z = 0, centroid at the
origin, joints 1 and 2 symmetric about +x, every extension 0 at home), so a perfect rig's
frame is the nominal one. Poses are relative to the home frame (base lifted by home_height).

Why a convention is needed: moving the whole scene (base joints, cameras, every pose) rigidly
changes no residual of the bundle fit, so the data cannot say where the base frame is.
Platform joints, leg zeros and the markers are in the platform frame or along the legs and do
not change with it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calibration.geometry_fit import pack, unpack
from calibration.register import registered_cameras
from host.geometry import Geometry
from host.kinematics import forward_kinematics, pose_to_transform, transform_to_pose
from host.vision.cameras import StereoCameras

#: Central-difference step (m) for the convention's sensitivity to the geometry.
SENSITIVITY_STEP = 1e-6


CONVENTIONS = ("zero-pose", "base-joints")
DEFAULT_CONVENTION = "zero-pose"


def base_frame(geometry: Geometry, convention: str = DEFAULT_CONVENTION) -> tuple[np.ndarray, np.ndarray]:
    """(R, o) of the convention's base frame in the geometry's current one: X_current = R X_conv + o."""
    if convention == "zero-pose":
        at_zero = forward_kinematics(geometry, geometry.leg_length_at_zero).pose
        transform = pose_to_transform(at_zero, geometry.home_height)
        rotation = transform[:3, :3]
        return rotation, transform[:3, 3] - geometry.home_height * rotation[:, 2]
    if convention != "base-joints":
        raise ValueError(f"unknown base-frame convention {convention!r} (one of {', '.join(CONVENTIONS)})")
    joints = np.asarray(geometry.base_joints, dtype=float)
    origin = joints.mean(axis=0)
    normal = np.linalg.svd(joints - origin)[2][2]
    if normal @ (np.array([0.0, 0.0, geometry.home_height]) - origin) < 0:
        normal = -normal
    towards = 0.5 * (joints[0] + joints[1]) - origin
    x = towards - (towards @ normal) * normal
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(normal, x), normal]), origin


def frame_offset(geometry: Geometry, convention: str = DEFAULT_CONVENTION) -> np.ndarray:
    """(6,) how far the current frame is from the convention's: rotation vector (rad) and
    origin (m) of base_frame; zeros for a geometry in the convention."""
    rotation, origin = base_frame(geometry, convention)
    return np.r_[Rotation.from_matrix(rotation).as_rotvec(), origin]  # (cv2.Rodrigues is 0 below 1e-5 rad)


def frame_sensitivity(geometry: Geometry, convention: str = DEFAULT_CONVENTION) -> np.ndarray:
    """(6, 42) d frame_offset / d the 42 geometry parameters (calibration.geometry_fit.pack
    order), by central differences; the columns of parameters the convention ignores are 0."""
    flat = pack(geometry)
    columns = []
    for j in range(flat.size):
        step = np.zeros_like(flat)
        step[j] = SENSITIVITY_STEP
        plus = frame_offset(unpack(geometry, flat + step), convention)
        minus = frame_offset(unpack(geometry, flat - step), convention)
        columns.append((plus - minus) / (2 * SENSITIVITY_STEP))
    return np.column_stack(columns)


def express(
    geometry: Geometry,
    cameras: StereoCameras | None = None,
    poses: np.ndarray | None = None,
    convention: str = DEFAULT_CONVENTION,
):
    """(geometry, cameras, poses) re-expressed in the convention's base frame: base joints and
    cameras moved, poses (K, 6) relative to the new home frame; the physical rig, the
    platform-frame quantities and every image unchanged. cameras/poses None: returned None."""
    rotation, origin = base_frame(geometry, convention)
    moved = geometry.with_changes(base_joints=(geometry.base_joints - origin) @ rotation)
    placed = None if cameras is None else registered_cameras(cameras, rotation, origin)
    if poses is None:
        return moved, placed, None
    to_new = np.eye(4)
    to_new[:3, :3], to_new[:3, 3] = rotation.T, -rotation.T @ origin
    new_poses = np.array(
        [
            transform_to_pose(to_new @ pose_to_transform(pose, geometry.home_height), geometry.home_height)
            for pose in np.asarray(poses, dtype=float).reshape(-1, 6)
        ]
    )
    return moved, placed, new_poses
