"""Synthetic calibration data: noisy vision measurements of a seeded "true" rig (make the rig
with host.simulation.perturbed_geometry, the manufacturing errors of `stewart-host sim`).

Used by tests, benchmarks and demos; the maths is the same as on a real rig, only the
measurements come from a known truth.
"""

from __future__ import annotations

import numpy as np

from calibration.dataset import BundleData, CalibrationData
from host.geometry import Geometry
from host.kinematics import extensions_batch
from host.vision.cameras import StereoCameras

#: Noise of an averaged marker centroid (px) and of an encoder (m) in synthetic bundle data.
IMAGE_NOISE = 0.05
ENCODER_NOISE = 1e-6
#: Outline vertices of the synthetic images: finer than the fit's model, as a real image is.
SYNTHETIC_OUTLINE_POINTS = 256

#: Vision noise of a measured pose, standard deviation per translation axis (m) and per angle (rad).
POSE_POSITION_NOISE = 5e-5
POSE_ANGLE_NOISE = 1e-4


def measure_poses(
    poses: np.ndarray,
    seed: int,
    position_noise: float = POSE_POSITION_NOISE,
    angle_noise: float = POSE_ANGLE_NOISE,
) -> np.ndarray:
    """True poses (N, 6) plus seeded Gaussian vision noise (m on x, y, z; rad on the angles)."""
    poses = np.asarray(poses, dtype=float)
    rng = np.random.default_rng(seed)
    sigma = np.r_[np.full(3, position_noise), np.full(3, angle_noise)]
    return poses + rng.normal(0.0, 1.0, poses.shape) * sigma


def synthetic_dataset(
    true_geometry: Geometry,
    poses: np.ndarray,
    seed: int,
    position_noise: float = POSE_POSITION_NOISE,
    angle_noise: float = POSE_ANGLE_NOISE,
    extension_noise: float = 0.0,
) -> CalibrationData:
    """What `stewart-calib collect` would record on the rig `true_geometry` driven to `poses`:
    the extensions the legs report (exact IK of the true rig, plus optional encoder noise, m)
    and the pose vision measures (the true pose plus noise)."""
    poses = np.asarray(poses, dtype=float)
    ext = extensions_batch(true_geometry, poses)
    if extension_noise > 0:
        ext = ext + np.random.default_rng([seed, 1]).normal(0.0, extension_noise, ext.shape)
    measured = measure_poses(poses, seed, position_noise, angle_noise)
    return CalibrationData(ext, measured, f"<synthetic seed {seed}>")


def synthetic_bundle_dataset(
    true_geometry: Geometry,
    true_cameras: StereoCameras,
    poses: np.ndarray,
    seed: int,
    image_noise: float = IMAGE_NOISE,
    encoder_noise: float = ENCODER_NOISE,
) -> BundleData:
    """What `stewart-calib collect` records for `stewart-calib bundle` on the rig
    (true_geometry, true_cameras) driven to `poses` (K, 6): the encoders' extensions (+ noise,
    m), the markers' centroids in each image (the area centroid of the projected circle, +
    noise, px; NaN where a marker faces away or leaves the image) and the pose vision
    measures (the true pose plus noise, as in synthetic_dataset)."""
    from calibration.bundle import predicted_images
    from host.kinematics import rotations
    from host.vision.eccentricity import facing

    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    rng = np.random.default_rng([seed, 2])
    ext = extensions_batch(true_geometry, poses) + rng.normal(0.0, encoder_noise, (len(poses), 6))
    images = predicted_images(true_geometry, true_cameras, poses, SYNTHETIC_OUTLINE_POINTS)
    images = images + rng.normal(0.0, image_noise, images.shape)
    normals = rotations(poses[:, 3:])[:, :, 2]
    centres = np.einsum("kij,nj->kni", rotations(poses[:, 3:]), true_geometry.markers)
    centres = centres + poses[:, None, :3] + (0.0, 0.0, true_geometry.home_height)
    width, height = true_cameras.image_size
    for view, camera in enumerate(true_cameras.views):
        seen = np.array(
            [facing(camera, c, np.repeat(n[None], len(c), axis=0)) for c, n in zip(centres, normals)]
        )
        inside = np.all((images[:, view] >= 0) & (images[:, view] <= [width - 1, height - 1]), axis=2)
        images[:, view][~(seen & inside)] = np.nan
    return BundleData(ext, measure_poses(poses, seed), images, f"<synthetic bundle seed {seed}>")
