"""stewart-calib stereo on rendered board views: recovers intrinsics, distortion and baseline.

Tolerances (12 clean pairs, 768x576, f = 800 px, 0.15 m baseline): focal lengths within
0.3 %, principal point within 3 px, the distortion field (pixel displacement it causes over
the image) within 0.3 px RMS of the truth, baseline within 0.5 mm, relative rotation within
0.1 degree, stereo RMS <= 0.3 px (the issue's goal). Boards turned any way up, those that look
the same turned 180 degrees included, calibrate with the stereo RMS within 1.5x the cameras'
own and the baseline within 0.2 % of the truth (issue 25), or are refused.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from functools import partial
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from calibration.boards import Board, Detection, detect, parse_board, turned
from calibration.cli import main
from calibration.evaluate import distortion_field_rms, rotation_error_deg
from calibration.render import (
    RenderNoise,
    default_stereo_pair,
    random_board_poses,
    render_stereo_views,
)
from calibration.stereo import calibrate_stereo, check_agreement, common_corners, number_consistently
from harness.processes import run_module
from host.vision.cameras import load_cameras
from stewart_common.errors import InputError, JobError
from stewart_common.files import to_plain

ROOT = Path(__file__).resolve().parents[1]
CAMERAS = default_stereo_pair()
FAST = RenderNoise(supersample=2)
#: Board poses turned any way up in the board's plane (upside down included).
ANY_WAY_UP = partial(random_board_poses, turn=np.pi)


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


def write_pairs(folder: Path, images, first: int = 0) -> Path:
    for k, (left, right) in enumerate(images, start=first):
        cv2.imwrite(str(folder / f"left_{k:02d}.png"), left)
        cv2.imwrite(str(folder / f"right_{k:02d}.png"), right)
    return folder


def run_stereo(folder: Path, board: str, square: str, out: Path, *extra: str):
    return run_module(
        "calibration",
        "stereo",
        "--left",
        str(folder / "left_*.png"),
        "--right",
        str(folder / "right_*.png"),
        "--board",
        board,
        "--square",
        square,
        "--out",
        str(out),
        *extra,
    )


def detect_images(board: Board, images) -> list[tuple[Detection | None, Detection | None]]:
    return [(detect(board, left), detect(board, right)) for left, right in images]


def detect_pairs(folder: Path, board: Board) -> list[tuple[Detection | None, Detection | None]]:
    paths = sorted(folder.glob("left_*.png")), sorted(folder.glob("right_*.png"))
    read = [tuple(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) for path in pair) for pair in zip(*paths)]
    return detect_images(board, read)


def assert_goal(result) -> None:
    """Issue 25's goal on rendered views: stereo RMS within 1.5x the cameras' own, baseline within 0.2 %."""
    assert result.rms_stereo <= 1.5 * max(result.left.rms, result.right.rms), result.rms_stereo
    truth = np.linalg.norm(CAMERAS[1].t)
    assert abs(result.baseline - truth) <= 0.002 * truth, result.baseline


def in_plane_turns_deg(poses) -> np.ndarray:
    """How far each board is turned in its plane as the left camera sees it (degrees, -180..180)."""
    return np.degrees([np.arctan2(pose[1, 0], pose[0, 0]) for pose in poses])


@pytest.fixture(scope="module")
def chessboard_views(tmp_path_factory) -> Path:
    images, _ = render_stereo_views(Board(9, 6, 0.025), CAMERAS, 12, seed=3, noise=FAST)
    return write_pairs(tmp_path_factory.mktemp("views"), images)


@pytest.fixture(scope="module")
def symmetric_views(tmp_path_factory):
    """12 pairs of a 5x7-square chessboard (4x6 inner corners: its four corner squares are white,
    it looks the same turned 180 degrees) turned any way up, written as PNGs, and their poses."""
    images, poses = render_stereo_views(Board(4, 6, 0.03), CAMERAS, 12, seed=0, noise=FAST, place=ANY_WAY_UP)
    return write_pairs(tmp_path_factory.mktemp("symmetric"), images), poses


@pytest.mark.slow
def test_cli_recovers_the_rendered_cameras(chessboard_views, tmp_path):
    out = tmp_path / "cameras.yaml"
    result = run_stereo(chessboard_views, "9x6", "0.025", out, "--json")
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


@pytest.mark.slow
def test_mismatched_pairs_are_reported_and_dropped(chessboard_views):
    """Two right images swapped: those views disagree with the others and are dropped."""
    board = Board(9, 6, 0.025)
    pairs = detect_pairs(chessboard_views, board)
    pairs[0], pairs[1] = (pairs[0][0], pairs[1][1]), (pairs[1][0], pairs[0][1])
    messages = []
    result = calibrate_stereo(board, pairs, CAMERAS[0].size, log=messages.append)
    assert sorted(result.dropped) == [0, 1] and len(result.view_errors) == 10
    assert sum("stereo: dropping view" in m for m in messages) == 2
    assert result.rms_stereo <= 0.3
    assert_recovered(to_plain(result.cameras_dict()))


@pytest.mark.slow
def test_pairs_without_the_board_in_both_cameras_are_reported(chessboard_views):
    """A pair whose right camera missed the board, and one whose views share 5 corners: each
    camera still uses its view, the stereo step leaves the pair out and says so."""
    board = Board(9, 6, 0.025)
    pairs = detect_pairs(chessboard_views, board)
    pairs[0] = (pairs[0][0], None)
    corners = [0, 8, 22, 45, 53]  # the four outer corners and one inside
    pairs[1] = (pairs[1][0], Detection(pairs[1][1].ids[corners], pairs[1][1].pixels[corners]))
    messages = []
    result = calibrate_stereo(board, pairs, CAMERAS[0].size, log=messages.append)
    assert result.unpaired == (0, 1) and sorted(result.view_errors) == list(range(2, 12))
    assert 0 in result.left.view_errors and 0 not in result.right.view_errors
    assert any(
        m.startswith("stereo: left out of the stereo step") and m.endswith("view 1, 2") for m in messages
    )


@pytest.mark.slow
def test_an_image_only_the_classic_detector_read_is_reported(chessboard_views, tmp_path, monkeypatch, capsys):
    """findChessboardCornersSB missing the board in the first image: findChessboardCorners finds
    it, and the progress line, the summary and the JSON say which image it was."""
    precise = cv2.findChessboardCornersSB
    calls = []

    def missing_the_first(*args, **kwargs):
        calls.append(args)
        return (False, None) if len(calls) == 1 else precise(*args, **kwargs)

    monkeypatch.setattr(cv2, "findChessboardCornersSB", missing_the_first)
    left = str(chessboard_views / "left_*.png")
    right = str(chessboard_views / "right_*.png")
    out = str(tmp_path / "c.yaml")
    options = ["--left", left, "--right", right, "--board", "9x6", "--square", "0.025", "--out", out]
    assert main(["stereo", *options, "--json"]) == 0
    printed, err = capsys.readouterr()
    assert json.loads(printed)["classic_detector"] == [str(chessboard_views / "left_00.png")]
    assert "left_00.png: 54 corners (classic detector: the SB one missed it)" in err


def test_charuco_board_recovers_the_cameras():
    board = parse_board("10x7", 0.025, "DICT_5X5_100", 0.018)
    images, _ = render_stereo_views(board, CAMERAS, 12, seed=5, noise=FAST)
    result = calibrate_stereo(board, detect_images(board, images), CAMERAS[0].size, refine=True)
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


@pytest.fixture(scope="module")
def symmetric_pairs(symmetric_views):
    return detect_pairs(symmetric_views[0], Board(4, 6, 0.03))


@pytest.mark.slow
def test_a_board_that_looks_the_same_turned_calibrates_any_way_up_in_both_spellings(
    symmetric_views, tmp_path
):
    """The issue's board (5x7 squares, 4x6 inner corners) turned beyond 90 degrees and upside
    down: OpenCV numbers some right views from the other end than their left views; those are
    renumbered and reported, and 4x6 and 6x4 give the same cameras."""
    folder, poses = symmetric_views
    turns = np.abs(in_plane_turns_deg(poses))
    assert np.any((turns > 90) & (turns < 150)) and np.any(turns > 150)  # beyond 90 degrees, and upside down
    written = {}
    for spelling in ("4x6", "6x4"):
        out = tmp_path / f"{spelling}.yaml"
        result = run_stereo(folder, spelling, "0.03", out, "--json")
        assert result.returncode == 0, result.stderr
        summary = json.loads(result.stdout)
        assert summary["views"] == 12 and summary["dropped"] == []
        assert summary["renumbered"], "OpenCV numbered every pair alike: the test does not test the numbering"
        assert all("right_" in path for path in summary["renumbered"])
        assert "renumbered from the board's other end" in result.stderr
        assert summary["rms_stereo"] <= 1.5 * max(summary["rms_left"], summary["rms_right"])
        truth = np.linalg.norm(CAMERAS[1].t)
        assert abs(summary["baseline"] - truth) <= 0.002 * truth
        written[spelling] = yaml.safe_load(out.read_text())
        assert rotation_error_deg(np.array(written[spelling]["cameras"][1]["R"]), CAMERAS[1].R) < 0.1
    (_, left_a), (_, left_b) = (w["cameras"] for w in written.values())
    assert abs(np.linalg.norm(left_a["t"]) - np.linalg.norm(left_b["t"])) < 1e-6
    assert rotation_error_deg(np.array(left_a["R"]), np.array(left_b["R"])) < 1e-4


def test_right_views_numbered_from_the_other_end_are_renumbered(symmetric_pairs):
    """Half the right views turned round (the issue's failure: 41.7 px and a baseline five times too
    long) give exactly the calibration of the pairs as found, those views renumbered."""
    board = Board(4, 6, 0.03)
    found = calibrate_stereo(board, symmetric_pairs, CAMERAS[0].size)
    flipped = set(range(0, 12, 2))
    pairs = [
        (dl, turned(board, dr) if view in flipped else dr) for view, (dl, dr) in enumerate(symmetric_pairs)
    ]
    messages = []
    result = calibrate_stereo(board, pairs, CAMERAS[0].size, log=messages.append)
    assert set(result.renumbered) == flipped ^ set(found.renumbered)
    assert any("looks the same turned 180 degrees" in m for m in messages)
    assert np.allclose(result.T, found.T, rtol=0, atol=1e-6) and np.allclose(result.R, found.R, atol=1e-6)
    assert_goal(result)


@pytest.fixture(scope="module")
def asymmetric_images():
    """12 pairs of an 8x5-square chessboard (7x4 inner corners: corner squares of both colours)."""
    images, _ = render_stereo_views(Board(7, 4, 0.03), CAMERAS, 12, seed=2, noise=FAST, place=ANY_WAY_UP)
    return images


@pytest.mark.slow
@pytest.mark.parametrize("spelling", ["7x4", "4x7"])
def test_a_board_whose_ends_differ_calibrates_any_way_up_in_both_spellings(asymmetric_images, spelling):
    board = parse_board(spelling, 0.03)
    result = calibrate_stereo(board, detect_images(board, asymmetric_images), CAMERAS[0].size)
    assert (
        result.renumbered == () and len(result.view_errors) == 12
    )  # the squares' colours number every view alike
    assert_goal(result)


@pytest.mark.slow
def test_an_odd_by_odd_charuco_board_calibrates_any_way_up():
    board = parse_board("5x7", 0.04, "DICT_5X5_100", 0.03)
    images, poses = render_stereo_views(board, CAMERAS, 12, seed=1, noise=FAST, place=ANY_WAY_UP)
    assert np.any(np.abs(in_plane_turns_deg(poses)) > 150)
    result = calibrate_stereo(board, detect_images(board, images), CAMERAS[0].size)
    assert result.renumbered == () and len(result.view_errors) == 12
    assert_goal(result)


@pytest.mark.slow
def test_pairs_that_disagree_about_the_cameras_are_refused_and_nothing_is_written(tmp_path):
    """The right camera moved 20 mm after six of the twelve pairs: no relative pose fits them all."""
    board = Board(9, 6, 0.025)
    left, right = CAMERAS
    moved = replace(right, t=right.t - right.R @ np.array([0.02, 0.0, 0.0]))
    for first, cameras in ((0, CAMERAS), (6, (left, moved))):
        images, _ = render_stereo_views(board, cameras, 6, seed=4 + first, noise=FAST)
        write_pairs(tmp_path, images, first)
    result = run_stereo(tmp_path, "9x6", "0.025", tmp_path / "c.yaml")
    assert result.returncode == 1, result.stderr
    error = result.stderr.strip().splitlines()[-1]
    assert error.startswith("stewart-calib stereo: error: stereo: refused, nothing written: stereo RMS"), (
        error
    )
    assert "not taken at the same moment, or the cameras moved between pairs" in error
    assert "Traceback" not in result.stderr and not (tmp_path / "c.yaml").exists()


def test_check_agreement_refuses_a_fit_the_pairs_disagree_with(symmetric_pairs):
    """Each gate alone: a stereo RMS far above the cameras', and a baseline the pairs' own board
    poses do not support; for a board that looks the same turned, the message names it."""
    board = Board(4, 6, 0.03)
    result = calibrate_stereo(board, symmetric_pairs, CAMERAS[0].size)
    seen = dict(enumerate(symmetric_pairs))
    numbered, _ = number_consistently(board, seen, result.left, result.right)
    usable = {view: common_corners(board, *numbered[view]) for view in result.view_errors}
    check_agreement(board, result, usable)
    cause = "likely a board that looks the same turned 180 degrees numbered from opposite ends"
    worse = 3.5 * max(result.left.rms, result.right.rms)
    with pytest.raises(JobError, match=f"stereo RMS {worse:.3f} px against .*: {cause}"):
        check_agreement(board, replace(result, rms_stereo=worse), usable)
    moved = r"view \d+ puts the right camera 1[45]\d mm and 0\.\d degrees from the fitted pose; "
    baselines = r"the pairs' own baselines 1[45]\d\.\d to 1[45]\d\.\d mm, fitted 300\.\d mm: "
    with pytest.raises(JobError, match="^stereo: refused, nothing written: " + moved + baselines + cause):
        check_agreement(board, replace(result, T=2 * result.T), usable)
    turned_10_degrees = cv2.Rodrigues(np.array([0.0, np.radians(10), 0.0]))[0] @ result.R
    with pytest.raises(
        JobError, match=r"puts the right camera \d+ mm and 1\d\.\d degrees from the fitted pose"
    ):
        check_agreement(board, replace(result, R=turned_10_degrees), usable)


@pytest.mark.parametrize(
    "board, symmetric", [((4, 6), True), ((6, 4), True), ((9, 6), False), ((7, 4), False)]
)
def test_a_chessboard_is_symmetric_when_its_corner_squares_share_a_colour(board, symmetric):
    board = Board(*board, 0.03)
    image, _ = board.image(4, margin_squares=0)
    assert board.symmetric is symmetric
    assert (len({image[1, 1], image[1, -2], image[-2, 1], image[-2, -2]}) == 1) is symmetric
    assert not parse_board("5x7", 0.04, "DICT_5X5_100").symmetric  # ChArUco corners carry their ids


@given(st.integers(3, 12), st.integers(3, 12), st.floats(0.005, 0.2))
def test_turned_numbering_is_the_board_turned_half_a_turn_about_its_centre(columns, rows, square):
    board = Board(columns, rows, square)
    corners = board.corners()
    detection = Detection(np.arange(len(corners)), corners[:, :2])
    width, height = board.size
    turned_corners = turned(board, detection).pixels
    assert np.allclose(turned_corners, np.array([width, height]) - corners[:, :2])
    assert np.array_equal(turned(board, turned(board, detection)).pixels, detection.pixels)
    some = Detection(detection.ids[::3], detection.pixels[::3])  # a partial view turns the same way
    assert np.allclose(
        corners[turned(board, some).ids, :2], np.array([width, height]) - turned(board, some).pixels
    )


def test_pairs_that_cannot_tell_the_ends_of_the_board_apart_are_refused(symmetric_pairs):
    """The board in the same place in every pair (one pair seen six times, 0.05 px of noise): the
    right camera turned half a turn about the board's normal explains every pair as well, so
    which end is which, and the baseline, are undecided; refused rather than a guess."""
    board = Board(4, 6, 0.03)
    result = calibrate_stereo(board, symmetric_pairs, CAMERAS[0].size)
    rng = np.random.default_rng(0)
    left, right = symmetric_pairs[0]
    seen = {
        view: tuple(Detection(d.ids, d.pixels + rng.normal(0, 0.05, d.pixels.shape)) for d in (left, right))
        for view in range(6)
    }
    with pytest.raises(
        JobError, match=r"no relative pose of the cameras fits the pairs clearly best, .* turned 180 degrees"
    ):
        number_consistently(board, seen, result.left, result.right)
    numbered, renumbered = number_consistently(
        board, dict(enumerate(symmetric_pairs)), result.left, result.right
    )
    assert len(numbered) == 12 and renumbered == sorted(result.renumbered)


@pytest.mark.slow
def test_the_default_refines_and_no_refine_says_what_it_costs(tmp_path, capsys):
    """Five pairs of a small board (3x5 corners, 15 a view). By default the intrinsics are fitted
    with the pair and the issue's goal holds with no warning. With --no-refine the intrinsics
    fitted camera by camera fit the pair at 1.7x their own RMS, the baseline still within 0.2 %;
    the summary line and a warning say so."""
    board = Board(3, 5, 0.03)
    images, _ = render_stereo_views(board, CAMERAS, 5, seed=5, noise=FAST, place=ANY_WAY_UP)
    folder = write_pairs(tmp_path, images)
    options = ["--left", str(folder / "left_*.png"), "--right", str(folder / "right_*.png")]
    options += ["--board", "3x5", "--square", "0.03", "--json"]

    def baseline(path):
        return np.linalg.norm(yaml.safe_load(path.read_text())["cameras"][1]["t"])

    assert main(["stereo", *options, "--out", str(tmp_path / "refined.yaml")]) == 0
    printed, err = capsys.readouterr()
    summary = json.loads(printed.splitlines()[-1])
    assert summary["rms_stereo"] <= 1.5 * max(summary["rms_left"], summary["rms_right"]), summary
    true_baseline = np.linalg.norm(CAMERAS[1].t)
    assert abs(baseline(tmp_path / "refined.yaml") - true_baseline) <= 0.002 * true_baseline
    assert "warning" not in err

    held = tmp_path / "held.yaml"
    assert main(["stereo", *options[:-1], "--no-refine", "--out", str(held)]) == 0
    printed, err = capsys.readouterr()
    assert re.search(r"over 5 of 5 pairs \(.*stereo 1\.\d x the cameras' RMS\); baseline", printed), printed
    assert abs(baseline(held) - true_baseline) <= 0.002 * true_baseline
    assert re.search(r"stereo: warning: stereo RMS 1\.\d x .*; leave out --no-refine to fit them", err)


def mismatched_first(pairs, count: int) -> list:
    """The pairs with the right images of the first `count` swapped round (not taken with their left)."""
    swapped = list(pairs)
    swapped[:count] = [(pairs[v][0], pairs[(v + 1) % count][1]) for v in range(count)]
    return swapped


def test_five_mismatched_pairs_of_twelve_are_dropped_and_the_rest_calibrate(symmetric_pairs):
    result = calibrate_stereo(Board(4, 6, 0.03), mismatched_first(symmetric_pairs, 5), CAMERAS[0].size)
    assert sorted(result.dropped) == [0, 1, 2, 3, 4]
    assert_goal(result)


def test_half_the_pairs_mismatched_leave_no_pose_clearly_best_and_are_refused(symmetric_pairs):
    with pytest.raises(JobError, match="no relative pose of the cameras fits the pairs clearly best"):
        calibrate_stereo(Board(4, 6, 0.03), mismatched_first(symmetric_pairs, 6), CAMERAS[0].size)
