"""Figures of merit for calibration results against a known truth (simulation, tests,
benchmarks): prediction error of a fitted geometry, the sim's open-loop error, lens-model
differences, the cameras as `stereo` leaves them (before `register`), and what a (geometry,
cameras) pair does for the vision loop."""

from __future__ import annotations

import cv2
import numpy as np

from host.geometry import Geometry
from host.kinematics import extensions_batch
from host.vision.cameras import StereoCameras


def prediction_rms(geometry: Geometry, truth: Geometry, poses: np.ndarray) -> float:
    """RMS (m) over poses (N, 6) and legs of predicted minus true extensions."""
    return float(np.sqrt(np.mean((extensions_batch(geometry, poses) - extensions_batch(truth, poses)) ** 2)))


def open_loop_error(planning: Geometry, truth: Geometry, duration: float = 20.0, seed: int = 0) -> np.ndarray:
    """Mean absolute TRUE - desired pose error (6,) (m, rad) of the simulated rig of geometry
    `truth` on the paper's trajectory of `duration` s, driven open-loop by a host planning
    with `planning` (firmware_sim nodes in lockstep, as `stewart-host sim`)."""
    from host.kinematics import forward_kinematics
    from host.loop.closed_loop import ClosedLoop, LoopSettings
    from host.loop.session import RigSession, RigTarget
    from host.trajectory import lead_in, paper_trajectory

    with RigSession(RigTarget(simulated=truth, seed=seed)) as session:
        manager = session.manager
        manager.enable()
        here = forward_kinematics(planning, planning.leg_length_at_zero + np.array(manager.extensions())).pose
        trajectory = lead_in(here, paper_trajectory(duration))
        loop = ClosedLoop(manager, planning, None, truth=session.rig.true_pose, settings=LoopSettings(closed_loop=False))
        result = loop.run(trajectory, record_from=trajectory.lead_time)
        manager.controlled_stop()
    return np.mean(np.abs(result.true_errors), axis=0)


def distortion_field_rms(K_true: np.ndarray, dist_true, dist, size: tuple[int, int], border: int = 20) -> float:
    """RMS (px) over the image (inside `border`) of the difference between the pixel
    displacements two distortion models cause, on the true camera's rays."""
    u, v = np.meshgrid(np.linspace(border, size[0] - 1 - border, 40), np.linspace(border, size[1] - 1 - border, 30))
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pixels, K_true, np.asarray(dist_true, float), criteria=(3, 100, 1e-14)).reshape(-1, 2)

    def field(coefficients):
        moved, _ = cv2.projectPoints(np.c_[rays, np.ones(len(rays))], np.zeros(3), np.zeros(3), np.eye(3),
                                     np.asarray(coefficients, float))
        return (moved.reshape(-1, 2) - rays) * K_true[0, 0]

    return float(np.sqrt(np.mean(np.sum((field(dist) - field(dist_true)) ** 2, axis=1))))


def in_left_camera_frame(cameras: StereoCameras) -> StereoCameras:
    """The cameras as `stewart-calib stereo` leaves them: the left camera is the reference frame."""
    from calibration.register import registered_cameras

    left = cameras.left
    return registered_cameras(cameras, left.R.T, -left.R.T @ left.t)


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (deg) of the rotation a b^T."""
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(np.asarray(a) @ np.asarray(b).T)[0])))


def vision_errors(geometry: Geometry, cameras: StereoCameras, truth: Geometry, true_cameras: StereoCameras,
                  poses: np.ndarray) -> tuple[float, np.ndarray]:
    """What a model (geometry, cameras) does for the loop at true poses (K, 6) of the rig
    (truth, true_cameras): each pose measured from its noise-free marker images alone with the
    model's cameras, then (RMS m of the extensions the model commands there minus those the
    true rig needs, RMS (6,) m/rad of the measured minus the true pose, both poses in the
    base-frame convention of calibration.baseframe)."""
    from calibration.baseframe import express
    from calibration.bundle import BundleSettings, fit_poses
    from calibration.synthetic import synthetic_bundle_dataset

    images = synthetic_bundle_dataset(truth, true_cameras, poses, 0, image_noise=1e-9, encoder_noise=1e-12)
    model = express(geometry, cameras)
    measured, _ = fit_poses(model[0], model[1], images, BundleSettings(encoder_noise=1.0))  # legs carry no weight
    _, _, true_poses = express(truth, true_cameras, poses)
    legs = float(np.sqrt(np.mean((extensions_batch(model[0], measured) - extensions_batch(truth, poses)) ** 2)))
    return legs, np.sqrt(np.mean((measured - true_poses) ** 2, axis=0))
