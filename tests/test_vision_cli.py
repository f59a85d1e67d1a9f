"""`stewart-host measure` through a subprocess: the documented JSON contract and exit codes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.geometry import load_geometry
from host.kinematics import platform_points_in_base
from host.sim.render import StereoRenderer
from host.vision.cameras import load_cameras

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY_FILE = ROOT / "examples" / "paper-rig.yaml"
CAMERAS_FILE = ROOT / "examples" / "paper-cameras.yaml"
POSE = np.array([-0.08, 0.11, 0.02, -0.03, 0.06, -0.12])


def _run(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "host", "measure", *map(str, args)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    directory = tmp_path_factory.mktemp("pair")
    left, right = StereoRenderer(load_geometry(GEOMETRY_FILE), load_cameras(CAMERAS_FILE)).render(POSE)
    cv2.imwrite(str(directory / "L.png"), left)
    cv2.imwrite(str(directory / "R.png"), right)
    cv2.imwrite(str(directory / "blank.png"), np.full_like(left, 30))
    (directory / "junk.png").write_bytes(b"\x89PNG but not really")
    (directory / "adir").mkdir()
    return directory


def _measure(pair, left="L.png", right="R.png", *extra, geometry=GEOMETRY_FILE, cameras=CAMERAS_FILE):
    return _run(
        "--geometry", geometry, "--cameras", cameras, "--left", pair / left, "--right", pair / right, *extra
    )


@pytest.mark.slow
@pytest.mark.parametrize("method", ["lsq", "paper"])
def test_json_contract(pair, method):
    done = _measure(pair, "L.png", "R.png", "--method", method, "--json")
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert set(data) >= {"pose", "markers", "residual"}
    pose = np.array([data["pose"][axis] for axis in ("x", "y", "z", "alpha", "beta", "theta")])
    assert np.max(np.abs(pose - POSE)[:3]) < 1e-4 and np.max(np.abs(pose - POSE)[3:]) < 4e-4
    true_markers = platform_points_in_base(
        load_geometry(GEOMETRY_FILE), POSE, load_geometry(GEOMETRY_FILE).markers
    )
    assert np.max(np.abs(np.array(data["markers"]) - true_markers)) < 2e-4  # base frame, metres
    assert 0 <= data["residual"] < 1e-4


@pytest.mark.slow
def test_readable_output(pair):
    done = _measure(pair)
    assert done.returncode == 0, done.stderr
    assert "pose  x  -80.0" in done.stdout and "marker 3" in done.stdout and "residual" in done.stdout


@pytest.mark.slow
@pytest.mark.parametrize(
    "left, right, status, message",
    [
        ("blank.png", "R.png", 1, "left image: blank"),
        ("L.png", "junk.png", 1, "junk.png: unreadable image"),
        ("R.png", "L.png", 1, "inconsistent stereo pair"),
        ("missing.png", "R.png", 2, "missing.png: image file not found"),
        ("adir", "R.png", 2, "adir: a directory, not an image file"),
    ],
)
def test_failures_are_one_line(pair, left, right, status, message):
    done = _measure(pair, left, right, "--json")
    assert done.returncode == status
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith("stewart-host measure: error:")


@pytest.mark.slow
def test_bad_files_exit_2(pair, tmp_path):
    bad = tmp_path / "cams.yaml"
    bad.write_text(CAMERAS_FILE.read_text().replace("[0.0, 0.0, 1.0]", "[0.0, 0.0, 2.0]", 1))
    done = _measure(pair, cameras=bad)
    assert done.returncode == 2 and "cameras[0].K" in done.stderr
    done = _measure(pair, geometry=CAMERAS_FILE)
    assert done.returncode == 2 and "base_joints: missing" in done.stderr


@pytest.mark.slow
def test_options_change_the_measurement(pair):
    uncorrected = json.loads(_measure(pair, "L.png", "R.png", "--no-bias-correction", "--json").stdout)
    assert abs(uncorrected["pose"]["z"] - POSE[2]) > 1e-3  # the eccentricity bias: millimetres
    ellipse = json.loads(_measure(pair, "L.png", "R.png", "--estimator", "ellipse", "--json").stdout)
    assert abs(ellipse["pose"]["z"] - POSE[2]) < 1e-4


@pytest.mark.slow
def test_a_symmetric_layout_is_measured_from_the_guess(tmp_path):
    """Three markers 120 degrees apart, the platform turned 0.4 rad: home (the default guess)
    and a near guess name them; a guess 1 rad off cannot, and says so."""
    symmetric = ROOT / "examples" / "symmetric-rig.yaml"
    pose = np.array([0.05, -0.03, 0.01, 0.02, -0.01, 0.4])
    left, right = StereoRenderer(load_geometry(symmetric), load_cameras(CAMERAS_FILE)).render(pose)
    cv2.imwrite(str(tmp_path / "L.png"), left)
    cv2.imwrite(str(tmp_path / "R.png"), right)
    for guess in ([], ["--guess", "0,0,0,0,0,0.3"]):
        done = _measure(tmp_path, "L.png", "R.png", *guess, "--json", geometry=symmetric)
        assert done.returncode == 0, done.stderr
        measured = np.array(list(json.loads(done.stdout)["pose"].values()))
        assert np.abs(measured - pose)[:3].max() < 1e-4 and np.abs(measured - pose)[3:].max() < 3e-4
    refused = _measure(tmp_path, "L.png", "R.png", "--guess", "0,0,0,0,0,-0.6", geometry=symmetric)
    assert refused.returncode == 1 and "prior pose cannot tell which marker is which" in refused.stderr
    assert _measure(tmp_path, "L.png", "R.png", "--guess", "0,0,0", geometry=symmetric).returncode == 2
