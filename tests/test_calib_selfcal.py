"""The self-calibration chain on the lab world, small: bundle started from the lab's
board-calibrated cameras on marker images of the true rig (16 poses), the self-calibrated model
against the board-calibrated one, then the closed loop with the self-calibrated files, judged by
the TRUE pose error (calibration/evaluate.py, `stewart-calib evaluate`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calibration.bundle import BundleSettings, fit_bundle
from calibration.cli import main as calib
from calibration.evaluate import model_errors, motions_from, trajectory_poses
from calibration.poses import PoseRange, markers_visible, plan_calibration_poses
from calibration.selfcal import closed_loop
from calibration.synthetic import synthetic_bundle_dataset
from host.geometry import load_geometry, save_geometry
from host.kinematics import POSE_AXES
from host.packaged import paper_rig
from host.sim.world import load_world, truth_of
from host.vision.cameras import load_cameras, save_cameras

NOMINAL = load_geometry(paper_rig())
WORLD = load_world("lab")
BOARD = load_cameras(WORLD.host_cameras)


def test_motions_from_home_do_not_depend_on_the_base_frame():
    home, poses = np.array([0.001, -0.002, 0.0005, 0.001, -0.0005, 0.002]), trajectory_poses(count=5)
    moved = np.array(
        [0.01, 0.02, -0.01, 0.003, 0.002, -0.001]
    )  # the same rigid motion of every pose's base frame
    from host.kinematics import pose_to_transform, transform_to_pose

    shift = pose_to_transform(moved)
    motions = motions_from(home, poses)
    shifted = motions_from(
        transform_to_pose(shift @ pose_to_transform(home)),
        [transform_to_pose(shift @ pose_to_transform(p)) for p in poses],
    )
    assert np.allclose(motions, shifted, atol=1e-12)
    assert np.allclose(motions_from(np.zeros(6), poses), poses, atol=1e-12)


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """The lab rig of seed 0, bundle from the board-calibrated cameras on 16 poses, and the
    closed loop with the self-calibrated files (the trajectory in 7 s, the fastest the legs follow)."""
    folder = tmp_path_factory.mktemp("selfcal")
    truth = truth_of(WORLD, NOMINAL, seed=0)
    save_geometry(truth.geometry, folder / "true.yaml")
    save_cameras(truth.cameras, folder / "true-cameras.yaml")
    plan = plan_calibration_poses(
        NOMINAL, 30, 0, PoseRange(accept=markers_visible(NOMINAL, BOARD)), "bundle", BOARD
    )
    poses = plan[:16]  # the greedy design's first 16 (30 is its least)
    fit = fit_bundle(
        NOMINAL,
        BOARD,
        synthetic_bundle_dataset(truth.geometry, truth.cameras, poses, 0),
        BundleSettings(holdout=0.0),
    )
    save_geometry(fit.geometry, folder / "fitted.yaml")
    save_cameras(fit.cameras, folder / "fitted-cameras.yaml")
    run = closed_loop(
        "lab",
        folder / "true.yaml",
        folder / "fitted-cameras.yaml",
        folder / "fitted.yaml",
        folder / "runs",
        0,
        7.0,
        lambda message: None,
    )
    return folder, truth, fit, run


@pytest.mark.slow
def test_the_self_calibrated_model_measures_the_truth_better_than_the_board_calibration(chain):
    _, truth, fit, _ = chain
    poses = trajectory_poses(count=11)
    board = model_errors(NOMINAL, BOARD, truth.geometry, truth.cameras, poses)
    fitted = model_errors(fit.geometry, fit.cameras, truth.geometry, truth.cameras, poses)
    assert fit.rms_px_after < 0.06
    assert np.all(fitted.absolute[:3] < 0.05e-3) and np.all(fitted.absolute[3:] < 0.1e-3), fitted
    assert np.all(fitted.relative[:3] < 0.02e-3) and np.all(fitted.relative[3:] < 0.05e-3), fitted
    assert np.max(fitted.relative[:3]) < np.max(board.relative[:3]) / 2  # the board's scale error
    assert np.max(fitted.absolute[:3]) < np.max(board.absolute[:3]) / 2


@pytest.mark.slow  # the module fixture it shares is a whole simulated run
def test_the_closed_loop_with_the_self_calibrated_files_meets_the_goals(chain):
    _, _, _, run = chain
    assert np.all(run.absolute[:3] < 0.2e-3) and np.all(run.absolute[3:] < 0.4e-3), run
    assert np.all(run.relative[:3] < 0.1e-3) and np.all(run.relative[3:] < 0.2e-3), run


@pytest.mark.slow  # the module fixture it shares is a whole simulated run
def test_evaluate_prints_the_same_figures_as_json(chain, capsys):
    folder, _, _, run = chain
    assert (
        calib(
            [
                "evaluate",
                "--true-geometry",
                str(folder / "true.yaml"),
                "--run",
                str(folder / "runs"),
                "--json",
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert np.allclose(list(printed["relative"].values()), run.relative)
    assert (
        calib(
            [
                "evaluate",
                "--true-geometry",
                str(folder / "true.yaml"),
                "--true-cameras",
                str(folder / "true-cameras.yaml"),
                "--cameras",
                str(folder / "fitted-cameras.yaml"),
                "--geometry",
                str(folder / "fitted.yaml"),
                "--json",
            ]
        )
        == 0
    )
    assert set(json.loads(capsys.readouterr().out)) == {"absolute", "relative", "samples"}


def test_evaluate_refuses_a_folder_without_a_run_in_one_line(tmp_path, capsys):
    save_geometry(NOMINAL, tmp_path / "true.yaml")
    assert calib(["evaluate", "--true-geometry", str(tmp_path / "true.yaml"), "--run", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "summary.json: file not found" in error and error.count("\n") == 1


def test_evaluate_names_the_run_it_took_and_the_rows_it_left_out(tmp_path, capsys):
    """--run given the folder of runs: the newest is taken and named; a closed_loop.csv cut off
    mid-row loses that row with a warning, not without a word."""
    from host.telemetry.csvlog import AXIS_UNITS

    save_geometry(NOMINAL, tmp_path / "true.yaml")
    columns = [
        f"{group}_{axis}_{unit}" for group in ("desired", "true") for axis, unit in zip(POSE_AXES, AXIS_UNITS)
    ]
    times = np.arange(0.0, 2.0, 0.01)
    desired = np.outer(np.clip(times - 1.0, 0.0, None), [0.01, 0, 0, 0, 0, 0.001])
    rows = [",".join(repr(float(v)) for v in [t, *d, *(d + 1e-5)]) for t, d in zip(times, desired)]
    for name in ("run-1", "run-2"):
        run = tmp_path / "runs" / name
        run.mkdir(parents=True)
        (run / "summary.json").write_text(json.dumps({"preroll_s": 1.0}))
        (run / "closed_loop.csv").write_text(
            ",".join(["t_s", *columns]) + "\n" + "\n".join(rows) + "\n1.99,0.0\n"
        )
    status = calib(
        [
            "evaluate",
            "--true-geometry",
            str(tmp_path / "true.yaml"),
            "--run",
            str(tmp_path / "runs"),
            "--json",
        ]
    )
    assert status == 0
    out, err = capsys.readouterr()
    assert f"evaluating {tmp_path / 'runs' / 'run-2'}, the newest of 2 runs" in err
    assert f"closed_loop.csv: line {len(rows) + 2}: incomplete row left out" in err
    assert json.loads(out)["samples"] == int(np.sum(times >= 1.0 - 1e-9))
