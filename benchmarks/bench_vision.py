"""Vision: pose accuracy over random poses of the paper's workspace and time per stereo pair.

Accuracy: RMS translation and rotation error over random poses (x, y +-150 mm, z +-50 mm,
alpha, beta +-5 deg, theta +-10 deg) rendered by the simulated cameras of
examples/paper-cameras.yaml (768x576, 2.8 m, 100 mm markers, blur 0.8 px, noise 2 grey
levels), for both sub-pixel estimators, with and without the eccentricity correction,
least squares vs the paper's §3.3 method, beside a naive baseline (cv2.SimpleBlobDetector
centres, plain cv2.triangulatePoints, no bias correction). Speed: CPU time of this process on
one core (cv2.setNumThreads(1); CPU time rather than wall time because the machine may be
shared), full-frame detection and ROI tracking along a moving trajectory (about 2 mm and
0.3 mrad per frame), at 768x576 and 2048x1536. References: goal RMS <= 0.1 mm and <= 0.3 mrad, <= 2 ms tracked and
<= 5 ms full-frame at 768x576; the paper: 80 ms per pair, closed-loop errors 0.6-2.1 mm and
0.9-5.9 mrad (its Table 1).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np

from host.geometry import Geometry, load_geometry
from host.sim.render import RenderOptions, StereoRenderer
from host.vision.cameras import StereoCameras, load_cameras
from host.vision.meter import PoseMeter, VisionError
from host.vision.pose_fit import fit_lsq
from host.vision.stereo import candidate_pairs, identify

ROOT = Path(__file__).resolve().parents[1]
LIMITS = np.array([0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])


class NaiveMeter:
    """The baseline: SimpleBlobDetector centres, plain DLT triangulation, no bias correction
    (identity by the same layout search, pose by the same Kabsch)."""

    def __init__(self, geometry: Geometry, cameras: StereoCameras):
        self.geometry, self.cameras = geometry, cameras
        params = cv2.SimpleBlobDetector_Params()
        params.filterByColor, params.blobColor = True, 255
        params.minThreshold, params.maxThreshold, params.thresholdStep = 100.0, 200.0, 20.0
        params.filterByArea, params.minArea, params.maxArea = True, 300.0, 40000.0
        params.filterByCircularity = params.filterByInertia = params.filterByConvexity = False
        self.detector = cv2.SimpleBlobDetector_create(params)
        self.projections = [camera.K @ np.column_stack([camera.R, camera.t]) for camera in cameras.views]

    def measure(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        centres = [
            np.array([k.pt for k in self.detector.detect(image)]).reshape(-1, 2) for image in (left, right)
        ]
        normalised = [camera.undistort(c) for camera, c in zip(self.cameras.views, centres)]
        pairs, points = candidate_pairs(self.cameras, *normalised)
        assignment = identify(self.geometry.markers, pairs, points)
        if assignment is None:
            raise VisionError("baseline: no consistent markers")
        found = np.flatnonzero(assignment.left >= 0)
        undistorted = [
            cv2.undistortPoints(c[idx[found]].reshape(-1, 1, 2), camera.K, camera.dist, P=camera.K)
            .reshape(-1, 2)
            .T
            for c, idx, camera in zip(centres, (assignment.left, assignment.right), self.cameras.views)
        ]
        homogeneous = cv2.triangulatePoints(self.projections[0], self.projections[1], *undistorted)
        return fit_lsq(self.geometry, found, (homogeneous[:3] / homogeneous[3]).T)[0]


def _rms(errors: np.ndarray) -> tuple[float, float]:
    """(RMS 3D translation error mm, RMS rotation error mrad, per angle)."""
    return (
        float(np.sqrt(np.mean(np.sum(errors[:, :3] ** 2, axis=1)))) * 1e3,
        float(np.sqrt(np.mean(errors[:, 3:] ** 2))) * 1e3,
    )


def _per_axis(errors: np.ndarray) -> str:
    rms = np.sqrt(np.mean(errors**2, axis=0))
    return " ".join(f"{v * 1e3:6.3f}" for v in rms)


def accuracy(geometry: Geometry, cameras: StereoCameras, count: int) -> None:
    rng = np.random.default_rng(2026)
    poses = rng.uniform(-1.0, 1.0, (count, 6)) * LIMITS
    frames = [StereoRenderer(geometry, cameras, seed=i).render(p) for i, p in enumerate(poses)]
    print(
        f"\naccuracy over {count} random poses of the paper's workspace, 768x576, blur 0.8 px, noise 2 grey levels"
    )
    print(
        f"{'pipeline':44s} {'RMS 3D mm':>9s} {'RMS mrad':>9s}   per axis RMS x y z (mm) alpha beta theta (mrad)"
    )
    rows = [
        (est, bias, method)
        for est in ("ellipse", "centroid")
        for bias in (True, False)
        for method in ("lsq", "paper")
    ]
    for estimator, bias, method in rows:
        meter = PoseMeter(geometry, cameras, method, estimator=estimator, bias_correction=bias)
        errors = []
        for pose, (left, right) in zip(poses, frames):
            meter.reset()
            errors.append(meter.measure(left, right).pose - pose)
        errors = np.array(errors)
        name = f"{estimator}, {'bias corrected' if bias else 'no bias correction'}, {method}"
        print(f"{name:44s} {_rms(errors)[0]:9.4f} {_rms(errors)[1]:9.4f}   {_per_axis(errors)}")
    naive = NaiveMeter(geometry, cameras)
    errors = np.array([naive.measure(left, right) - pose for pose, (left, right) in zip(poses, frames)])
    print(
        f"{'naive: SimpleBlobDetector + DLT, no correction':44s} {_rms(errors)[0]:9.4f} {_rms(errors)[1]:9.4f}   {_per_axis(errors)}"
    )
    print(f"{'goal':44s} {0.1:9.4f} {0.3:9.4f}")
    print(f"{'the paper (closed-loop pose errors, Table 1)':44s} {'0.6-2.1':>9s} {'0.9-5.9':>9s}")


def layouts(cameras: StereoCameras, count: int) -> None:
    """The default pipeline on each shipped marker layout: a symmetric one (named from the prior,
    here home for every pose, as `measure` without --guess) measures as well as a scalene one."""
    rng = np.random.default_rng(11)
    poses = rng.uniform(-1.0, 1.0, (count, 6)) * LIMITS
    print(f"\nmarker layouts over {count} random poses (centroid, bias corrected, lsq; prior: home)")
    print(
        f"{'layout':44s} {'RMS 3D mm':>9s} {'RMS mrad':>9s}   per axis RMS x y z (mm) alpha beta theta (mrad)"
    )
    for name, file in (
        ("scalene triangle (paper-rig)", "paper-rig.yaml"),
        ("120-degree triangle (symmetric-rig)", "symmetric-rig.yaml"),
        ("four markers (four-marker-rig)", "four-marker-rig.yaml"),
    ):
        geometry = load_geometry(ROOT / "examples" / file)
        meter = PoseMeter(geometry, cameras)
        errors = []
        for i, pose in enumerate(poses):
            meter.reset()
            meter.prior = np.zeros(6)
            errors.append(meter.measure(*StereoRenderer(geometry, cameras, seed=i).render(pose)).pose - pose)
        errors = np.array(errors)
        print(f"{name:44s} {_rms(errors)[0]:9.4f} {_rms(errors)[1]:9.4f}   {_per_axis(errors)}")


def estimators(geometry: Geometry, cameras: StereoCameras, count: int) -> None:
    """Which sub-pixel estimator is most accurate, as the images get worse (and at 2048x1536)."""
    rng = np.random.default_rng(7)
    poses = rng.uniform(-1.0, 1.0, (count, 6)) * LIMITS
    print(f"\nsub-pixel estimators (bias corrected, lsq) over {count} random poses: RMS 3D mm / RMS mrad")
    print(f"{'images':38s} {'centroid':>17s} {'ellipse':>17s}")
    cases = [
        (cameras, RenderOptions(noise=0.0), "768x576, no noise"),
        (cameras, RenderOptions(), "768x576, noise 2, blur 0.8 (default)"),
        (cameras, RenderOptions(noise=5.0, blur=1.5), "768x576, noise 5, blur 1.5"),
        (cameras, RenderOptions(exposure=1.6), "768x576, saturated (exposure 1.6)"),
        (cameras.scaled(2048 / 768), RenderOptions(supersample=3), "2048x1536, noise 2, blur 0.8"),
    ]
    for scaled, options, name in cases:
        frames = [
            StereoRenderer(geometry, scaled, seed=i, options=options).render(p) for i, p in enumerate(poses)
        ]
        cells = []
        for estimator in ("centroid", "ellipse"):
            meter = PoseMeter(geometry, scaled, estimator=estimator)
            errors = []
            for pose, (left, right) in zip(poses, frames):
                meter.reset()
                errors.append(meter.measure(left, right).pose - pose)
            translation, rotation = _rms(np.array(errors))
            cells.append(f"{translation:7.4f} / {rotation:7.4f}")
        print(f"{name:38s} {cells[0]:>17s} {cells[1]:>17s}")


def _trajectory(count: int) -> np.ndarray:
    """A smooth path through the workspace, about 2 mm and 0.3 mrad per frame at most."""
    t = np.arange(count)[:, None] / 300.0
    return (
        LIMITS
        * 0.8
        * np.sin(2 * np.pi * (t * [1.0, 1.3, 0.7, 1.1, 0.9, 1.2] + [0.0, 0.2, 0.4, 0.1, 0.3, 0.5]))
    )


def _time_per_call(function, items, repeat: int) -> float:
    """Best over `repeat` runs of the mean CPU time per call, ms."""
    best = math.inf
    for _ in range(repeat):
        started = time.process_time()
        for item in items:
            function(*item)
        best = min(best, (time.process_time() - started) / len(items))
    return best * 1e3


def speed(geometry: Geometry, cameras: StereoCameras, count: int, repeat: int) -> None:
    print(
        f"\nCPU time per stereo pair, one core (best of {repeat} runs over {count} frames"
        " of a moving trajectory)"
    )
    print(
        f"{'resolution':10s} {'pipeline':30s} {'full-frame ms':>14s} {'tracked ms':>11s} {'tracked':>8s} {'render ms':>10s}"
    )
    for factor in (1.0, 2048 / 768):
        scaled = cameras if factor == 1.0 else cameras.scaled(factor)
        renderer = StereoRenderer(
            geometry, scaled, options=RenderOptions(supersample=6 if factor == 1.0 else 3)
        )
        poses = _trajectory(count)
        started = time.process_time()
        frames = [renderer.render(p) for p in poses]
        render_ms = (time.process_time() - started) / count * 1e3
        size = f"{scaled.image_size[0]}x{scaled.image_size[1]}"
        for estimator in ("ellipse", "centroid"):
            meter = PoseMeter(geometry, scaled, estimator=estimator)

            def full(left, right, meter=meter):
                meter.reset()
                meter.measure(left, right)

            full_ms = _time_per_call(full, frames, repeat)
            meter.reset()
            meter.measure(*frames[0])
            tracked_ms = _time_per_call(meter.measure, frames[1:], repeat)
            meter.reset()
            meter.measure(*frames[0])
            share = np.mean([meter.measure(*frame).tracked for frame in frames[1:]]) * 100
            print(
                f"{size:10s} {'ours, ' + estimator + ', lsq':30s} {full_ms:14.2f} {tracked_ms:11.2f} {share:7.0f}% {render_ms:10.2f}"
            )
        naive = NaiveMeter(geometry, scaled)
        naive_ms = _time_per_call(naive.measure, frames, repeat)
        print(f"{size:10s} {'naive SimpleBlobDetector + DLT':30s} {naive_ms:14.2f} {'-':>11s}")
    print(f"{'768x576':10s} {'goal':30s} {5.0:14.2f} {2.0:11.2f} {'':8s} {'5':>10s}")
    print(f"{'768x576':10s} {'the paper (acquisition + all)':30s} {80.0:14.2f}")


def run(quick: bool) -> None:
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        geometry = load_geometry(ROOT / "examples" / "paper-rig.yaml")
        cameras = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
        accuracy(geometry, cameras, 20 if quick else 100)
        layouts(cameras, 20 if quick else 100)
        estimators(geometry, cameras, 8 if quick else 30)
        speed(geometry, cameras, 20 if quick else 60, 1 if quick else 3)
    finally:
        cv2.setNumThreads(threads)
