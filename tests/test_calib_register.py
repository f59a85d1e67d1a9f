"""stewart-calib register: recovers a known camera placement in the base frame."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.dataset import format_dataset
from calibration.evaluate import in_left_camera_frame, rotation_error_deg
from calibration.poses import plan_calibration_poses, registration_poses
from calibration.register import fit_registration
from harness.processes import run_module
from host.geometry import load_geometry
from host.kinematics import POSE_AXES, leg_lengths_batch
from host.sim.render import StereoRenderer
from host.vision.cameras import load_cameras, save_cameras
from stewart_common.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry(ROOT / "examples" / "paper-rig.yaml")
TRUTH = load_cameras(ROOT / "examples" / "paper-cameras.yaml")


@pytest.fixture(scope="module")
def rig_views(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("register")
    poses = plan_calibration_poses(GEOMETRY, 30, 4)[:12]
    renderer = StereoRenderer(GEOMETRY, TRUTH, seed=2)
    for k, pose in enumerate(poses):
        left, right = renderer.render(pose)
        cv2.imwrite(str(folder / f"left_{k:02d}.png"), left)
        cv2.imwrite(str(folder / f"right_{k:02d}.png"), right)
    (folder / "poses.csv").write_text(
        ",".join(POSE_AXES)
        + "\n"
        + "\n".join(",".join(repr(float(v)) for v in pose) for pose in poses)
        + "\n"
    )
    save_cameras(in_left_camera_frame(TRUTH), folder / "cameras.yaml")
    return folder


def test_cli_recovers_the_camera_placement_from_commanded_poses(rig_views, tmp_path):
    out = tmp_path / "registered.yaml"
    result = run_module(
        "calibration",
        "register",
        "--cameras",
        str(rig_views / "cameras.yaml"),
        "--geometry",
        "examples/paper-rig.yaml",
        "--poses",
        str(rig_views / "poses.csv"),
        "--left",
        str(rig_views / "left_*.png"),
        "--right",
        str(rig_views / "right_*.png"),
        "--out",
        str(out),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["residual"] < 0.2e-3 and summary["points"] >= 24
    assert summary["points"] + summary["dropped"] + summary["unmeasured"] == 12 * 3  # 12 poses, 3 markers
    placed = load_cameras(out)
    for camera, truth in zip(placed.views, TRUTH.views):
        assert np.linalg.norm(camera.centre - truth.centre) < 0.5e-3
        assert rotation_error_deg(camera.R, truth.R) < 0.01
        assert np.array_equal(camera.K, truth.K)
    assert np.allclose(summary["centres"], [c.centre for c in TRUTH.views], atol=0.5e-3)


def test_known_base_points_with_an_outlier(tmp_path):
    rng = np.random.default_rng(3)
    base = rng.uniform(-0.8, 0.8, (10, 3)) * [1, 1, 0.1]
    start = in_left_camera_frame(TRUTH)
    left = TRUTH.left
    # base -> left-camera frame = the left camera's own extrinsics
    seen = base @ left.R.T + left.t + rng.normal(0, 1e-4, base.shape)
    seen[4] += [0.02, 0, 0]  # one point mistaken
    table = np.column_stack([base, seen])
    points = tmp_path / "points.csv"
    points.write_text(
        "x,y,z,cx,cy,cz\n" + "\n".join(",".join(map(repr, row.tolist())) for row in table) + "\n"
    )
    save_cameras(start, tmp_path / "cameras.yaml")
    result = run_module(
        "calibration",
        "register",
        "--cameras",
        str(tmp_path / "cameras.yaml"),
        "--points",
        str(points),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["dropped"] == 1 and summary["points"] == 9 and summary["residual"] < 0.3e-3
    placed = load_cameras(tmp_path / "cameras.yaml")  # rewritten in place
    for camera, truth in zip(placed.views, TRUTH.views):
        assert np.linalg.norm(camera.centre - truth.centre) < 1e-3


def test_default_poses_outside_the_workspace_are_named():
    poses, outside = registration_poses(GEOMETRY)
    assert len(poses) == 13 and outside == []
    home = float(leg_lengths_batch(GEOMETRY, np.zeros((1, 6))).max())
    short = GEOMETRY.with_changes(leg_length_max=home + 0.03)  # the legs reach 30 mm above home's length
    poses, outside = registration_poses(short)
    assert outside == ["z +0.04"] and len(poses) == 12 and not np.any(poses[:, 2] > 0)


def test_collinear_points_are_rejected():
    base = np.column_stack([np.linspace(0, 1, 6), np.zeros(6), np.zeros(6)])
    with pytest.raises(InputError, match="collinear"):
        fit_registration(base, base + 1.0)


def test_cli_rejects_a_pose_count_that_does_not_match_the_images(rig_views, tmp_path):
    poses = tmp_path / "poses.csv"
    poses.write_text(format_dataset(np.zeros((3, 6)), np.zeros((3, 6))))
    result = run_module(
        "calibration",
        "register",
        "--cameras",
        str(rig_views / "cameras.yaml"),
        "--geometry",
        "examples/paper-rig.yaml",
        "--poses",
        str(poses),
        "--left",
        str(rig_views / "left_*.png"),
        "--right",
        str(rig_views / "right_*.png"),
        "--out",
        str(tmp_path / "c.yaml"),
    )
    assert result.returncode == 2 and "3 poses but 12 image pairs" in result.stderr
    assert not (tmp_path / "c.yaml").exists()


@pytest.mark.slow
def test_cli_drives_the_simulated_rig_and_recovers_the_placement(tmp_path):
    save_cameras(in_left_camera_frame(TRUTH), tmp_path / "cameras.yaml")
    result = run_module(
        "calibration",
        "register",
        "--cameras",
        str(tmp_path / "cameras.yaml"),
        "--geometry",
        "examples/paper-rig.yaml",
        "--sim",
        "examples/paper-rig.yaml",
        "--render-cameras",
        "examples/paper-cameras.yaml",
        "--settle",
        "0.3",
        "--measure",
        "0.1",
        "--json",
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["points"] == 39 and summary["residual"] < 0.1e-3
    assert "[13/13]" in result.stderr
    placed = load_cameras(tmp_path / "cameras.yaml")
    for camera, truth in zip(placed.views, TRUTH.views):
        assert np.linalg.norm(camera.centre - truth.centre) < 0.5e-3
        assert rotation_error_deg(camera.R, truth.R) < 0.01


def test_cli_needs_a_source_of_points(tmp_path):
    result = run_module(
        "calibration",
        "register",
        "--cameras",
        "examples/paper-cameras.yaml",
        "--out",
        str(tmp_path / "c.yaml"),
    )
    assert result.returncode == 2 and "give --points" in result.stderr and not (tmp_path / "c.yaml").exists()


@pytest.mark.slow
def test_register_across_processes_on_a_loopback_bus(remote_url, tmp_path):
    """firmware_sim in its own process on a python-can-remote bus (127.0.0.1), register driving it."""
    import signal
    import time

    from harness.processes import start_module

    save_cameras(in_left_camera_frame(TRUTH), tmp_path / "cameras.yaml")
    poses = tmp_path / "poses.csv"
    poses.write_text(
        "x,y,z,alpha,beta,theta\n0,0,0,0,0,0\n0.05,0,0,0,0,0\n0,0.05,0,0,0.05,0\n0,0,0.04,0.05,0,0\n"
        "-0.05,-0.03,0,0,0,0.05\n"
    )
    firmware = start_module("firmware_sim", "--interface", "remote", "--can", remote_url, "--lockstep")
    try:
        time.sleep(1.0)  # let it connect
        result = run_module(
            "calibration",
            "register",
            "--interface",
            "remote",
            "--can",
            remote_url,
            "--lockstep",
            "--camera",
            "sim:examples/paper-rig.yaml",
            "--render-cameras",
            "examples/paper-cameras.yaml",
            "--cameras",
            str(tmp_path / "cameras.yaml"),
            "--geometry",
            "examples/paper-rig.yaml",
            "--poses",
            str(poses),
            "--settle",
            "0.3",
            "--measure",
            "0.1",
            "--json",
        )
    finally:
        firmware.send_signal(signal.SIGINT)
        log = firmware.communicate(timeout=20)[1]
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["points"] == 15
    placed = load_cameras(tmp_path / "cameras.yaml")
    for camera, truth in zip(placed.views, TRUTH.views):
        assert np.linalg.norm(camera.centre - truth.centre) < 1e-3
    assert "DISABLED" in log  # the legs were disabled at the end


def test_points_that_are_not_one_rigid_motion_are_refused_and_nothing_is_written(tmp_path):
    """Four points scrambled between the frames: before, exit 0 with 'residual 3153.910 mm RMS'."""
    table = [[0, 0, 0, 3, -2, 5], [1, 0, 0, -4, 1, 2], [0, 1, 0, 2, 6, -3], [0, 0, 1, -1, -5, 4]]
    points = tmp_path / "points.csv"
    points.write_text("x,y,z,cx,cy,cz\n" + "\n".join(",".join(map(str, row)) for row in table) + "\n")
    result = run_module(
        "calibration",
        "register",
        "--cameras",
        "examples/paper-cameras.yaml",
        "--points",
        str(points),
        "--out",
        str(tmp_path / "r.yaml"),
    )
    assert result.returncode == 1 and result.stderr.count("\n") == 1, result.stderr
    assert f"{points}: residual" in result.stderr and "more than 10 mm" in result.stderr
    assert not (tmp_path / "r.yaml").exists()
