"""Calibration accuracy and speed: the 42-parameter fit from noisy poses, the bundle fit of
cameras and geometry from marker images and encoders, stereo calibration on rendered board
views, camera registration, and end to end in simulation (collect -> fit -> open-loop error of
the sim).

Goals: stereo RMS <= 0.3 px on clean rendered views, and for any board turned any way up
(one that looks the same turned 180 degrees included) within 1.5x the cameras' own with the
baseline within 0.2 %; from 40 poses with 0.05 mm /
0.1 mrad pose noise, predicted leg extensions within 0.05 mm RMS of the truth on fresh poses
(nominal: several mm); collect -> fit cuts the sim's open-loop error by >= 90 %."""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

from benchmarks.timing import print_table
from calibration.boards import Board, detect, parse_board
from calibration.bundle import BundleSettings, fit_bundle
from calibration.evaluate import (
    distortion_field_rms,
    in_left_camera_frame,
    open_loop_error,
    prediction_rms,
    rotation_error_deg,
    vision_errors,
)
from calibration.geometry_fit import fit_geometry
from calibration.poses import (
    PoseRange,
    candidate_poses,
    image_coverage,
    markers_visible,
    plan_calibration_poses,
)
from calibration.register import (
    fit_registration,
    marker_correspondences,
    measure_markers,
    registered_cameras,
)
from calibration.render import RenderNoise, default_stereo_pair, random_board_poses, render_stereo_views
from calibration.stereo import calibrate_stereo
from calibration.synthetic import synthetic_bundle_dataset, synthetic_dataset
from host.geometry import load_geometry, save_geometry
from host.kinematics import extensions, forward_kinematics
from host.sim.render import StereoRenderer
from host.sim.rig import perturbed_cameras, perturbed_geometry
from host.vision.cameras import load_cameras

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NOMINAL = load_geometry(EXAMPLES / "paper-rig.yaml")
CAMERAS = load_cameras(EXAMPLES / "paper-cameras.yaml")


def _mm(value: float) -> str:
    return f"{value * 1e3:.4f}"


def geometry_fit(quick: bool) -> None:
    seeds = range(3 if quick else 12)
    rows = []
    for count in (30, 40) if quick else (30, 40, 60):
        for planner in ("D-optimal", "random"):
            fitted, nominal, after, held, conditions, seconds = [], [], [], [], [], []
            for seed in seeds:
                truth = perturbed_geometry(NOMINAL, seed)
                if planner == "D-optimal":
                    poses = plan_calibration_poses(NOMINAL, count, seed)
                else:
                    poses = candidate_poses(NOMINAL, count, np.random.default_rng(seed))
                data = synthetic_dataset(truth, poses, seed)
                started = time.perf_counter()
                fit = fit_geometry(NOMINAL, data)
                seconds.append(time.perf_counter() - started)
                fresh = candidate_poses(NOMINAL, 500, np.random.default_rng([seed, 99]))
                fitted.append(prediction_rms(fit.geometry, truth, fresh))
                nominal.append(prediction_rms(NOMINAL, truth, fresh))
                after.append(fit.rms_after)
                held.append(fit.holdout_rms_after)
                conditions.append(fit.condition_number)
            rows.append(
                (
                    count,
                    planner,
                    _mm(np.median(fitted)),
                    _mm(np.max(fitted)),
                    _mm(np.median(nominal)),
                    _mm(np.median(after)),
                    _mm(np.median(held)),
                    f"{np.median(conditions):.0f}",
                    f"{np.median(seconds) * 1e3:.0f}",
                )
            )
    print_table(
        f"geometry fit, {len(seeds)} seeded rigs (+-2 mm errors), pose noise 0.05 mm / 0.1 mrad; goal: fresh-pose "
        "prediction <= 0.05 mm RMS at 40 poses",
        (
            "poses",
            "plan",
            "fresh fit [mm] median",
            "max",
            "fresh nominal [mm]",
            "rms_after [mm]",
            "held-out [mm]",
            "condition",
            "fit [ms]",
        ),
        rows,
    )


def bundle_fit(quick: bool) -> None:
    """The bundle fit on seeded rigs (+-2 mm joints, board-calibration camera errors), 40
    poses, 0.05 px image and 1 um encoder noise: its figures, its time, and what it does for
    the loop on 100 fresh poses (measured from the images alone) against the board-calibrated
    cameras with the nominal geometry."""
    seeds = range(1 if quick else 3)
    where = PoseRange(accept=markers_visible(NOMINAL, CAMERAS))
    rows = []
    for design in ("geometry",) if quick else ("geometry", "bundle"):
        for seed in seeds:
            truth, true_cameras = perturbed_geometry(NOMINAL, seed), perturbed_cameras(CAMERAS, seed)
            poses = plan_calibration_poses(NOMINAL, 40, seed, where, design, CAMERAS)
            data = synthetic_bundle_dataset(truth, true_cameras, poses, seed)
            started = time.perf_counter()
            fit = fit_bundle(NOMINAL, CAMERAS, data, BundleSettings(seed=seed))
            seconds = time.perf_counter() - started
            fresh = candidate_poses(NOMINAL, 100, np.random.default_rng([seed, 5]), where)
            legs_before, pose_before = vision_errors(NOMINAL, CAMERAS, truth, true_cameras, fresh)
            legs_after, pose_after = vision_errors(fit.geometry, fit.cameras, truth, true_cameras, fresh)
            pose_std = np.median(np.array(fit.std["poses"]), axis=0)
            rows.append(
                (
                    design,
                    seed,
                    f"{seconds:.1f}",
                    f"{fit.rms_px_before:.3f}",
                    f"{fit.rms_px_after:.4f}",
                    f"{fit.holdout_rms_px_after:.4f}",
                    f"{fit.identifiability.condition_number:.2g}",
                    f"{min(image_coverage(NOMINAL, CAMERAS, poses)) * 100:.0f}",
                    f"{legs_before * 1e3:.3f} -> {legs_after * 1e3:.3f}",
                    f"{np.max(pose_before[:3]) * 1e3:.2f} -> {np.max(pose_after[:3]) * 1e3:.2f}",
                    f"{np.max(pose_before[3:]) * 1e3:.2f} -> {np.max(pose_after[3:]) * 1e3:.2f}",
                    f"{np.max(pose_std[:3]) * 1e3:.2f} / {np.max(pose_std[3:]) * 1e3:.2f}",
                )
            )
    print_table(
        "bundle fit, 40 poses, seeded rigs (+-2 mm joints; cameras: pp 0.5 px, 0.2 mrad, focal 0.1 %, baseline 0.1 mm), "
        "noise 0.05 px / 1 um; loop figures on 100 fresh poses measured from the images alone, board-calibrated "
        "cameras + nominal geometry -> fitted; goal: fit < 60 s",
        (
            "design",
            "seed",
            "fit [s]",
            "rms before [px]",
            "rms after [px]",
            "held-out [px]",
            "condition",
            "coverage [%]",
            "legs [mm RMS]",
            "pose xyz [mm RMS, worst axis]",
            "angles [mrad]",
            "pose std in frame [mm / mrad]",
        ),
        rows,
    )


def stereo(quick: bool) -> None:
    cameras = default_stereo_pair()
    clean, harsh = RenderNoise(), RenderNoise(blur=2.5, noise=10.0, gradient=0.6)
    upright, any_way_up = random_board_poses, partial(random_board_poses, turn=math.pi)
    symmetric = Board(4, 6, 0.03)  # 5x7 squares, all four corner squares white: the same turned 180 degrees
    boards = [("chessboard 9x6", Board(9, 6, 0.025), Board(9, 6, 0.025), clean, upright)]
    if not quick:
        boards += [
            ("chessboard 9x6, blur 2.5 px, noise 10", Board(9, 6, 0.025), Board(9, 6, 0.025), harsh, upright),
            ("ChArUco 10x7", parse_board("10x7", 0.025, "DICT_5X5_100", 0.018), None, clean, upright),
            ("chessboard 4x6 (symmetric), any way up", symmetric, None, clean, any_way_up),
            ("the same, spelt 6x4", symmetric, Board(6, 4, 0.03), clean, any_way_up),
            ("the same, blur 2.5 px, noise 10", symmetric, None, harsh, any_way_up),
        ]
    rows = []
    for name, drawn, board, noise, place in boards:
        board = board or drawn
        images, _ = render_stereo_views(drawn, cameras, 8 if quick else 15, seed=11, noise=noise, place=place)
        started = time.perf_counter()
        pairs = [(detect(board, left), detect(board, right)) for left, right in images]
        detection = (time.perf_counter() - started) / (2 * len(images))
        result = calibrate_stereo(board, pairs, cameras[0].size, refine=True)
        truth_baseline = float(np.linalg.norm(cameras[1].t))
        focal = max(
            abs(c.K[0, 0] / t.K[0, 0] - 1) for c, t in ((result.left, cameras[0]), (result.right, cameras[1]))
        )
        field = max(
            distortion_field_rms(t.K, t.dist, c.dist, t.size)
            for c, t in ((result.left, cameras[0]), (result.right, cameras[1]))
        )
        rows.append(
            (
                name,
                len(result.view_errors),
                f"{result.left.rms:.3f}",
                f"{result.right.rms:.3f}",
                f"{result.rms_stereo:.3f}",
                f"{(result.baseline - truth_baseline) * 1e3:+.3f}",
                f"{focal * 100:.3f}",
                f"{field:.3f}",
                f"{rotation_error_deg(result.R, cameras[1].R):.4f}",
                len(result.renumbered),
                f"{detection * 1e3:.0f}",
            )
        )
    print_table(
        "stereo calibration on rendered views (768x576, f 800 px, 0.15 m baseline, blur 0.7 px, noise 2 grey levels); "
        "goals: stereo RMS <= 0.3 px; any board any way up: stereo RMS within 1.5x the cameras', "
        "baseline within 0.2 % (0.3 mm)",
        (
            "board",
            "pairs",
            "rms L [px]",
            "rms R [px]",
            "stereo [px]",
            "baseline err [mm]",
            "focal err [%]",
            "dist field [px]",
            "R err [deg]",
            "renumbered",
            "detect [ms/img]",
        ),
        rows,
    )


def register(quick: bool) -> None:
    rows = []
    start = in_left_camera_frame(CAMERAS)
    poses = plan_calibration_poses(NOMINAL, 30, 5)[: 10 if quick else 20]
    for label, truth in (
        ("rig = nominal", NOMINAL),
        ("rig +-2 mm off nominal", perturbed_geometry(NOMINAL, 2)),
    ):
        renderer = StereoRenderer(truth, CAMERAS, seed=3)
        reached = []
        for pose in poses:  # where the rig really goes when commanded `pose` with the nominal geometry
            lengths = truth.leg_length_at_zero + extensions(NOMINAL, pose)
            reached.append(forward_kinematics(truth, lengths, pose).pose)
        measured = measure_markers(NOMINAL, start, [renderer.render(p) for p in reached])
        registration = fit_registration(*marker_correspondences(NOMINAL, poses, measured))
        placed = registered_cameras(start, registration.R, registration.t)
        centre = max(np.linalg.norm(c.centre - t.centre) for c, t in zip(placed.views, CAMERAS.views))
        angle = max(rotation_error_deg(c.R, t.R) for c, t in zip(placed.views, CAMERAS.views))
        rows.append(
            (
                label,
                len(poses),
                int(registration.kept.sum()),
                _mm(registration.residual),
                _mm(centre),
                f"{angle:.4f}",
            )
        )
    print_table(
        "register: paper cameras from marker measurements at commanded poses (rendered, measured by host.vision)",
        ("rig", "poses", "points", "residual [mm]", "centre err [mm]", "rotation err [deg]"),
        rows,
    )


def end_to_end(quick: bool) -> None:
    if quick:
        print(
            "end to end (collect 40 poses in simulation -> fit -> open-loop error): not in --quick (about 2 min)"
        )
        return
    from calibration.cli import main

    truth = perturbed_geometry(NOMINAL, 1)
    with tempfile.TemporaryDirectory() as folder:
        true_file, data, fitted_file = (
            Path(folder) / "true.yaml",
            Path(folder) / "D.csv",
            Path(folder) / "fitted.yaml",
        )
        save_geometry(truth, true_file)
        started = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            main(
                [
                    "collect",
                    "--sim",
                    "--true-geometry",
                    str(true_file),
                    "--geometry",
                    str(EXAMPLES / "paper-rig.yaml"),
                    "--cameras",
                    str(EXAMPLES / "paper-cameras.yaml"),
                    "--out",
                    str(data),
                    "--poses",
                    "40",
                ]
            )
            collect_time = time.perf_counter() - started
            main(
                [
                    "geometry",
                    "--nominal",
                    str(EXAMPLES / "paper-rig.yaml"),
                    "--data",
                    str(data),
                    "--out",
                    str(fitted_file),
                ]
            )
        fitted = load_geometry(fitted_file)
        before, after = open_loop_error(NOMINAL, truth), open_loop_error(fitted, truth)
    rows = []
    for axis, b, a in zip(("x", "y", "z", "alpha", "beta", "theta"), before, after):
        scale, unit = (1e3, "mm") if axis in "xyz" else (math.degrees(1), "deg")
        rows.append((f"{axis} [{unit}]", f"{b * scale:.4f}", f"{a * scale:.4f}", f"{100 * (1 - a / b):.1f}"))
    print_table(
        f"end to end in simulation: collect 40 poses ({collect_time:.0f} s wall) -> fit -> open-loop mean |error| on the "
        "paper's 20 s trajectory; goal: >= 90 % lower",
        ("axis", "nominal geometry", "fitted geometry", "improvement [%]"),
        rows,
    )


def run(quick: bool) -> None:
    geometry_fit(quick)
    print()
    bundle_fit(quick)
    print()
    stereo(quick)
    print()
    register(quick)
    print()
    end_to_end(quick)
