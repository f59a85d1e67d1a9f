"""Figures of merit for calibration results against a known truth (simulation, tests,
benchmarks, `stewart-calib evaluate`): prediction error of a fitted geometry, the sim's
open-loop error, lens-model differences, the cameras as `stereo` leaves them (before
`register`), what a (geometry, cameras) pair does for the vision loop, and the TRUE pose error
of a model or of a closed-loop run, absolute (in a base-frame convention of
calibration.baseframe, the truth expressed in it too) and relative (the motion from home)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calibration.register import registered_cameras
from host.geometry import Geometry
from host.kinematics import POSE_AXES, extensions_batch, pose_to_transform, transform_to_pose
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
        loop = ClosedLoop(
            manager,
            planning,
            None,
            truth=session.simulated_rig.true_pose,
            settings=LoopSettings(closed_loop=False),
        )
        result = loop.run(trajectory, record_from=trajectory.lead_time)
        manager.controlled_stop()
    return np.mean(np.abs(result.true_errors), axis=0)


def distortion_field_rms(
    K_true: np.ndarray, dist_true, dist, size: tuple[int, int], border: int = 20
) -> float:
    """RMS (px) over the image (inside `border`) of the difference between the pixel
    displacements two distortion models cause, on the true camera's rays."""
    u, v = np.meshgrid(
        np.linspace(border, size[0] - 1 - border, 40), np.linspace(border, size[1] - 1 - border, 30)
    )
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(
        pixels, K_true, np.asarray(dist_true, float), criteria=(3, 100, 1e-14)
    ).reshape(-1, 2)

    def field(coefficients):
        moved, _ = cv2.projectPoints(
            np.c_[rays, np.ones(len(rays))],
            np.zeros(3),
            np.zeros(3),
            np.eye(3),
            np.asarray(coefficients, float),
        )
        return (moved.reshape(-1, 2) - rays) * K_true[0, 0]

    return float(np.sqrt(np.mean(np.sum((field(dist) - field(dist_true)) ** 2, axis=1))))


def in_left_camera_frame(cameras: StereoCameras) -> StereoCameras:
    """The cameras as `stewart-calib stereo` leaves them: the left camera is the reference frame."""
    left = cameras.left
    return registered_cameras(cameras, left.R.T, -left.R.T @ left.t)


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (deg) of the rotation a b^T."""
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(np.asarray(a) @ np.asarray(b).T)[0])))


def measured_and_true(
    geometry: Geometry,
    cameras: StereoCameras,
    truth: Geometry,
    true_cameras: StereoCameras,
    poses: np.ndarray,
    frame: str = "zero-pose",
) -> tuple[np.ndarray, np.ndarray, Geometry]:
    """The true poses (K, 6) of the rig (truth, true_cameras) measured from their noise-free
    marker images alone with the model (geometry, cameras): (measured, true, the model's
    geometry), all in the base-frame convention `frame` (calibration.baseframe), m and rad."""
    from calibration.baseframe import express
    from calibration.bundle import BundleSettings, fit_poses
    from calibration.synthetic import synthetic_bundle_dataset

    images = synthetic_bundle_dataset(truth, true_cameras, poses, 0, image_noise=1e-9, encoder_noise=1e-12)
    model = express(geometry, cameras, convention=frame)
    measured, _ = fit_poses(
        model[0], model[1], images, BundleSettings(encoder_noise=1.0)
    )  # legs carry no weight
    _, _, true_poses = express(truth, true_cameras, poses, frame)
    return measured, true_poses, model[0]


def vision_errors(
    geometry: Geometry,
    cameras: StereoCameras,
    truth: Geometry,
    true_cameras: StereoCameras,
    poses: np.ndarray,
) -> tuple[float, np.ndarray]:
    """What a model (geometry, cameras) does for the loop at true poses (K, 6) of the rig
    (truth, true_cameras): each pose measured from its noise-free marker images alone with the
    model's cameras, then (RMS m of the extensions the model commands there minus those the
    true rig needs, RMS (6,) m/rad of the measured minus the true pose, both poses in the
    base-frame convention of calibration.baseframe)."""
    measured, true_poses, model = measured_and_true(geometry, cameras, truth, true_cameras, poses)
    legs = float(np.sqrt(np.mean((extensions_batch(model, measured) - extensions_batch(truth, poses)) ** 2)))
    return legs, np.sqrt(np.mean((measured - true_poses) ** 2, axis=0))


def motions_from(home: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(K, 6) each pose as the platform's motion from the pose `home` (6,): the platform frame
    at the pose seen from the platform frame at home, as a pose (m, rad); independent of the
    base frame the poses are in."""
    back = np.linalg.inv(pose_to_transform(home))
    return np.array(
        [
            transform_to_pose(back @ pose_to_transform(pose))
            for pose in np.asarray(poses, float).reshape(-1, 6)
        ]
    )


@dataclass(frozen=True)
class TrueErrors:
    """Mean absolute TRUE pose errors per axis (6,) (m, rad): `absolute`, the pose against
    the truth in the base-frame convention (None when the model is not in the base frame);
    `relative`, the motion from home against the true motion; over `samples` poses;
    `translation_3d`, the mean norm (m) of the absolute translation error, where known."""

    absolute: np.ndarray | None
    relative: np.ndarray
    samples: int
    translation_3d: float | None = None

    def to_json(self) -> dict:
        """{"absolute": {x..theta} or None, "relative": {x..theta}, "samples": n} (m, rad)."""
        return {"absolute": _keyed(self.absolute), "relative": _keyed(self.relative), "samples": self.samples}


def _keyed(values) -> dict | None:
    return None if values is None else dict(zip(POSE_AXES, np.asarray(values, float).tolist()))


def trajectory_poses(duration: float = 20.0, count: int = 41) -> np.ndarray:
    """(count, 6) poses along the paper's trajectory of `duration` s, evenly in time; the first is home."""
    from host.trajectory import paper_trajectory

    return paper_trajectory(duration).sample_many(np.linspace(0.0, duration, count))


def host_measured(
    geometry: Geometry,
    cameras: StereoCameras,
    truth: Geometry,
    true_cameras: StereoCameras,
    poses: np.ndarray,
    frame: str = "zero-pose",
) -> tuple[np.ndarray, np.ndarray]:
    """(measured, true) poses (K, 6), both in the base-frame convention `frame`: the rig
    (truth, true_cameras) rendered noise-free at `poses` (truth's frame) and measured as the
    host measures it, by host.vision's PoseMeter with the model (geometry, cameras). Not the
    bundle's own estimator (measured_and_true): with cameras that do not agree with each other
    (a board calibration's scale error) the two estimators settle differently, by up to
    0.7 mrad on the lab rig, and the loop follows the host's."""
    from calibration.baseframe import express
    from host.sim.render import RenderOptions, StereoRenderer
    from host.vision.meter import PoseMeter

    renderer = StereoRenderer(truth, true_cameras, seed=0, options=RenderOptions(noise=0.0))
    model_geometry, model_cameras, _ = express(geometry, cameras, convention=frame)
    meter = PoseMeter(model_geometry, model_cameras)
    measured = np.array([meter.measure(*renderer.render(pose)).pose for pose in np.asarray(poses, float)])
    return measured, express(truth, true_cameras, poses, frame)[2]


def model_errors(
    geometry: Geometry,
    cameras: StereoCameras,
    truth: Geometry,
    true_cameras: StereoCameras,
    poses: np.ndarray,
    frame: str = "zero-pose",
    registered: bool = True,
) -> TrueErrors:
    """The TRUE pose error of measuring the rig (truth, true_cameras) at `poses` (K, 6; the
    first home, truth's frame) with the model (geometry, cameras), as the host measures it
    from noise-free images (host_measured). `registered` False: the cameras are in the left
    camera's frame (`stewart-calib stereo`'s result), so they are placed on the true left
    camera first and only the relative error means anything."""
    if not registered:
        from calibration.baseframe import express

        left = express(truth, true_cameras, convention=frame)[1].left
        cameras = registered_cameras(cameras, left.R, left.t)
    measured, true_poses = host_measured(geometry, cameras, truth, true_cameras, poses, frame)
    relative = motions_from(measured[0], measured) - motions_from(true_poses[0], true_poses)
    absolute = np.mean(np.abs(measured - true_poses), axis=0) if registered else None
    return TrueErrors(absolute, np.mean(np.abs(relative), axis=0), len(poses))


#: Seconds of the home hold before a run's trajectory over which the true home pose is averaged.
HOME_WINDOW = 0.25


def run_errors(
    truth: Geometry,
    times: np.ndarray,
    desired: np.ndarray,
    true_poses: np.ndarray,
    start: float,
    frame: str = "zero-pose",
) -> TrueErrors:
    """The TRUE pose error of a simulated run from its telemetry: times (N,) s, desired and
    true poses (N, 6) in the truth's frame, the trajectory from `start` s (home held just
    before it). Absolute: the true pose expressed in the base-frame convention of the truth
    against the desired; relative: the true motion from the true pose at home (the mean over
    HOME_WINDOW s before `start`) against the desired motion from home."""
    from calibration.baseframe import express

    times, desired, true_poses = (
        np.asarray(times, float),
        np.asarray(desired, float),
        np.asarray(true_poses, float),
    )
    held = (times >= start - HOME_WINDOW - 1e-9) & (times < start - 1e-9)
    moving = times >= start - 1e-9
    if not held.any() or not moving.any():
        raise ValueError(f"the run has no home hold before {start:g} s or no trajectory after it")
    _, _, expressed = express(truth, None, true_poses[moving], frame)
    relative = motions_from(np.mean(true_poses[held], axis=0), true_poses[moving]) - desired[moving]
    absolute = expressed - desired[moving]
    return TrueErrors(
        np.mean(np.abs(absolute), axis=0),
        np.mean(np.abs(relative), axis=0),
        int(moving.sum()),
        float(np.mean(np.linalg.norm(absolute[:, :3], axis=1))),
    )
