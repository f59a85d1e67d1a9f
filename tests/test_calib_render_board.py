"""`stewart-calib render-board`: board views as a camera pair sees them, which `stewart-calib
stereo` calibrates back to that pair."""

from __future__ import annotations

import json

import pytest

from harness.processes import run_module
from host.packaged import paper_cameras
from host.vision.cameras import load_cameras


@pytest.mark.slow
def test_rendered_views_calibrate_back_to_the_cameras_up_to_the_printed_square(tmp_path):
    """A square printed 1 % larger than measured makes the calibrated baseline 1 % short."""
    made = run_module(
        "calibration",
        "render-board",
        "--cameras",
        str(paper_cameras()),
        "--board",
        "9x6",
        "--square",
        "0.1",
        "--printed-square",
        "0.101",
        "--views",
        "6",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert made.returncode == 0, made.stderr
    assert json.loads(made.stdout)["pairs"] == 6
    assert len(list(tmp_path.glob("left_*.png"))) == len(list(tmp_path.glob("right_*.png"))) == 6
    calibrated = run_module(
        "calibration",
        "stereo",
        "--left",
        str(tmp_path / "left_*.png"),
        "--right",
        str(tmp_path / "right_*.png"),
        "--board",
        "9x6",
        "--square",
        "0.1",
        "--out",
        str(tmp_path / "c.yaml"),
        "--json",
    )
    assert calibrated.returncode == 0, calibrated.stderr
    ratio = json.loads(calibrated.stdout)["baseline"] / load_cameras(paper_cameras()).baseline
    assert ratio == pytest.approx(0.1 / 0.101, rel=5e-4)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--views", "0"], "--views: must be >= 1"),
        (["--printed-square", "-1"], "--printed-square: must be > 0 m"),
        (["--blur", "-1"], "--blur: must be >= 0"),
        (["--board", "9x9"], "--board: a square pattern"),
    ],
)
def test_bad_options_are_one_line(tmp_path, args, message):
    base = {
        "--cameras": str(paper_cameras()),
        "--board": "9x6",
        "--square": "0.1",
        "--out": str(tmp_path / "v"),
    }
    for option, value in zip(args[::2], args[1::2]):
        base[option] = value
    result = run_module("calibration", "render-board", *[x for pair in base.items() for x in pair])
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and message in result.stderr, (
        result.stderr
    )
    assert not (tmp_path / "v").exists()


@pytest.mark.parametrize(
    "out, message",
    [
        ("t.sh", "--out: {tmp}/t.sh: exists and is not a folder"),
        ("/proc/x", "--out: /proc/x: cannot make the folder"),
    ],
)
def test_an_output_folder_that_cannot_be_made_is_one_line(tmp_path, out, message):
    (tmp_path / "t.sh").write_text("echo\n")
    out = out if out.startswith("/") else str(tmp_path / out)
    result = run_module(
        "calibration",
        "render-board",
        "--cameras",
        str(paper_cameras()),
        "--board",
        "9x6",
        "--square",
        "0.1",
        "--views",
        "1",
        "--out",
        out,
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert message.format(tmp=tmp_path) in result.stderr and (tmp_path / "t.sh").read_text() == "echo\n"
