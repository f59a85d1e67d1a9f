"""stewart-calib stereo on rendered board views: recovers intrinsics, distortion and baseline.

Tolerances (12 clean pairs, 768x576, f = 800 px, 0.15 m baseline): focal lengths within
0.3 %, principal point within 3 px, the distortion field (pixel displacement it causes over
the image) within 0.3 px RMS of the truth, baseline within 0.5 mm, relative rotation within
0.1 degree, stereo RMS <= 0.3 px (the issue's goal).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calibration.boards import Board, detect, parse_board
from calibration.evaluate import distortion_field_rms, rotation_error_deg
from calibration.render import RenderNoise, default_stereo_pair, render_stereo_views
from calibration.stereo import calibrate_stereo
from harness.processes import run_module
from host.vision.cameras import load_cameras
from stewart_common.errors import InputError
from stewart_common.files import to_plain

ROOT = Path(__file__).resolve().parents[1]
CAMERAS = default_stereo_pair()
FAST = RenderNoise(supersample=2)


def assert_recovered(cameras_file: dict, focal=0.003, centre=3.0, field=0.3, baseline=0.5e-3, angle=0.1):
    for truth, entry in zip(CAMERAS, cameras_file["cameras"]):
        K = np.array(entry["K"])
        assert np.allclose(np.diag(K)[:2], np.diag(truth.K)[:2], rtol=focal)
        assert np.allclose(K[:2, 2], truth.K[:2, 2], atol=centre)
        assert distortion_field_rms(truth.K, truth.dist, entry["dist"], truth.size) < field
    right = cameras_file["cameras"][1]
    R, t = np.array(right["R"]), np.array(right["t"])
    assert abs(np.linalg.norm(t) - np.linalg.norm(CAMERAS[1].t)) < baseline
    assert np.linalg.norm(t - CAMERAS[1].t) < 2 * baseline
    assert rotation_error_deg(R, CAMERAS[1].R) < angle


@pytest.fixture(scope="module")
def chessboard_views(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("views")
    images, _ = render_stereo_views(Board(9, 6, 0.025), CAMERAS, 12, seed=3, noise=FAST)
    for k, (left, right) in enumerate(images):
        cv2.imwrite(str(folder / f"left_{k:02d}.png"), left)
        cv2.imwrite(str(folder / f"right_{k:02d}.png"), right)
    return folder


@pytest.mark.slow
def test_cli_recovers_the_rendered_cameras(chessboard_views, tmp_path):
    out = tmp_path / "cameras.yaml"
    result = run_module(
        "calibration",
        "stereo",
        "--left",
        str(chessboard_views / "left_*.png"),
        "--right",
        str(chessboard_views / "right_*.png"),
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--out",
        str(out),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert set(summary) >= {"rms_left", "rms_right", "rms_stereo", "baseline"}
    assert summary["rms_stereo"] <= 0.3 and summary["rms_left"] <= 0.3 and summary["rms_right"] <= 0.3
    assert abs(summary["baseline"] - np.linalg.norm(CAMERAS[1].t)) < 0.5e-3
    assert "[12/12]" in result.stderr and "view  left [px]" in result.stderr
    written = yaml.safe_load(out.read_text())
    assert written["image_size"] == [768, 576]
    assert [c["name"] for c in written["cameras"]] == ["left", "right"]
    assert np.allclose(written["cameras"][0]["R"], np.eye(3)) and np.allclose(written["cameras"][0]["t"], 0)
    assert_recovered(written)
    loaded = load_cameras(out)  # the vision pipeline's loader accepts it
    assert abs(loaded.baseline - summary["baseline"]) < 1e-9 and loaded.image_size == (768, 576)


def test_mismatched_pairs_are_reported_and_dropped(chessboard_views):
    """Two right images swapped: those views disagree with the others and are dropped."""
    board = Board(9, 6, 0.025)
    pairs = [
        (
            detect(board, cv2.imread(str(chessboard_views / f"left_{k:02d}.png"), cv2.IMREAD_GRAYSCALE)),
            detect(board, cv2.imread(str(chessboard_views / f"right_{k:02d}.png"), cv2.IMREAD_GRAYSCALE)),
        )
        for k in range(12)
    ]
    pairs[0], pairs[1] = (pairs[0][0], pairs[1][1]), (pairs[1][0], pairs[0][1])
    messages = []
    result = calibrate_stereo(board, pairs, CAMERAS[0].size, log=messages.append)
    assert sorted(result.dropped) == [0, 1] and len(result.view_errors) == 10
    assert sum("stereo: dropping view" in m for m in messages) == 2
    assert result.rms_stereo <= 0.3
    assert_recovered(to_plain(result.cameras_dict()))


def test_charuco_board_recovers_the_cameras():
    board = parse_board("10x7", 0.025, "DICT_5X5_100", 0.018)
    images, _ = render_stereo_views(board, CAMERAS, 12, seed=5, noise=FAST)
    pairs = [(detect(board, left), detect(board, right)) for left, right in images]
    result = calibrate_stereo(board, pairs, CAMERAS[0].size, refine=True)
    assert result.rms_stereo <= 0.3
    assert_recovered(to_plain(result.cameras_dict()), field=0.4, baseline=1e-3)


def test_chessboard_corners_keep_their_order_when_the_board_is_turned_over():
    board = Board(9, 6, 0.025)
    images, poses = render_stereo_views(board, CAMERAS[:1], 1, seed=8, noise=FAST)
    turn = np.eye(4)
    turn[:3, :3] = cv2.Rodrigues(np.array([0.0, 0.0, np.pi]))[0]
    turn[:3, 3] = [board.size[0], board.size[1], 0.0]  # half a turn about the board's centre
    from calibration.render import render_board

    turned = render_board(CAMERAS[0], board, poses[0] @ turn, np.random.default_rng(1), FAST)
    for image, pose in ((images[0][0], poses[0]), (turned, poses[0] @ turn)):
        found = detect(board, image)
        truth = CAMERAS[0].project(board.corners() @ pose[:3, :3].T + pose[:3, 3])
        assert np.max(np.linalg.norm(found.pixels - truth, axis=1)) < 0.5


@pytest.mark.parametrize(
    "args, message",
    [
        (["--left", "nothing_*.png", "--right", "nothing_*.png"], "--left: no files match"),
        (["--board", "9by6"], "--board: expected COLUMNSxROWS"),
        (["--board", "7x7"], "no defined orientation"),
        (["--charuco", "DICT_NOPE"], "--charuco: unknown ArUco dictionary"),
        (["--square", "-1"], "--square: must be > 0"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(chessboard_views, tmp_path, args, message):
    base = {
        "--left": str(chessboard_views / "left_*.png"),
        "--right": str(chessboard_views / "right_*.png"),
        "--board": "9x6",
        "--square": "0.025",
        "--out": str(tmp_path / "c.yaml"),
    }
    for key, value in zip(args[::2], args[1::2]):
        base[key] = value
    result = run_module("calibration", "stereo", *[item for pair in base.items() for item in pair])
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "c.yaml").exists()


def test_cli_fails_cleanly_when_the_board_is_never_seen(tmp_path):
    for k in range(3):
        blank = np.full((240, 320), 128, np.uint8)
        cv2.imwrite(str(tmp_path / f"l{k}.png"), blank)
        cv2.imwrite(str(tmp_path / f"r{k}.png"), blank)
    result = run_module(
        "calibration",
        "stereo",
        "--left",
        str(tmp_path / "l*.png"),
        "--right",
        str(tmp_path / "r*.png"),
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--out",
        str(tmp_path / "c.yaml"),
    )
    assert result.returncode == 1 and "usable board views" in result.stderr
    assert not (tmp_path / "c.yaml").exists()


def test_parse_board_rejects_a_marker_larger_than_the_square():
    with pytest.raises(InputError, match="--marker"):
        parse_board("10x7", 0.025, "DICT_5X5_100", 0.03)
