"""The simulated world: the world file's loader (every bad input one line, exit 2), the presets
(each runs a short `stewart-host sim`), and the host's cameras against the truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harness.processes import run_module
from host.cli import DESCRIPTION
from host.cli import main as stewart_host
from host.commands import COMMANDS
from host.packaged import paper_cameras, paper_rig
from host.sim.world import PRESETS, CameraBehaviour, load_world
from host.vision.cameras import Camera, StereoCameras, load_cameras, save_cameras
from stewart_common.cli import build_parser

CAMERAS = str(paper_cameras())
VALID = {"truth": {"cameras": CAMERAS}, "host": {"cameras": CAMERAS}}


def _world(tmp_path, text: str):
    path = tmp_path / "world.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _yaml(**sections) -> str:
    """A valid world with sections replaced (None: removed); nested dicts as YAML flow maps."""
    data = {**VALID, **sections}
    return json.dumps({key: value for key, value in data.items() if value is not None})  # JSON is YAML


BAD_WORLDS = [
    ("- 1\n", "expected a mapping of keys at the top level"),
    ("truth: [\n", "not valid YAML"),
    (_yaml(truth=None), "truth: missing"),
    (_yaml(host=None), "host: missing"),
    (_yaml(colour=1), "colour: unknown key"),
    (_yaml(truth=3), "truth: expected a mapping"),
    (_yaml(truth={}), "truth.cameras: missing"),
    (_yaml(truth={"cameras": "nowhere.yaml"}), "truth.cameras: file not found: nowhere.yaml"),
    (_yaml(host={"cameras": 5}), "host.cameras: expected a file name"),
    (_yaml(truth={"cameras": CAMERAS, "geometry": "missing-rig.yaml"}), "truth.geometry: file not found"),
    (
        _yaml(truth={"cameras": CAMERAS, "geometry": CAMERAS, "manufacturing_error": 0.001}),
        "truth.manufacturing_error: give either",
    ),
    (
        _yaml(truth={"cameras": CAMERAS, "manufacturing_error": -0.001}),
        "truth.manufacturing_error: must be in",
    ),
    (_yaml(truth={"cameras": CAMERAS, "manufcturing_error": 0.001}), "truth.manufcturing_error: unknown key"),
    (_yaml(cameras={"rate": 0}), "cameras.rate: must be > 0 Hz"),
    (_yaml(cameras={"rate": 500}), "cameras.rate: must be in (0, 200] Hz"),
    (_yaml(cameras={"rate": "fast"}), "cameras.rate: expected a number"),
    (_yaml(cameras={"rate": True}), "cameras.rate: expected a number"),
    (_yaml(cameras={"exposure": 0.05}), "cameras.exposure: exposure 0.05 s plus skew 0 s must be shorter"),
    (_yaml(cameras={"exposure": 0.01, "latency": 0.001}), "cameras.latency: must be >= exposure/2 + skew"),
    (_yaml(cameras={"skew": 0.005, "latency": 0.001}), "cameras.latency"),
    (_yaml(cameras={"skew": -0.001}), "cameras.skew: must be in [0"),
    (_yaml(cameras={"drop": 1.0}), "cameras.drop: must be a share in [0, 1)"),
    (_yaml(cameras={"jitter": 0.01}), "cameras.jitter: must be <= a frame period / 8"),
    (_yaml(cameras={"stamp_each_view": "yes"}), "cameras.stamp_each_view: expected true or false"),
    (_yaml(cameras={"mount_drift": [1e-8]}), "cameras.mount_drift: expected shape 2"),
    (
        _yaml(cameras={"mount_drift": [-1e-8, 0.0]}),
        "cameras.mount_drift: expected two rates in [0, 1e-3] rad/s",
    ),
    (_yaml(cameras={"lighting": {"amplitude": 1.5}}), "cameras.lighting.amplitude: must be in [0, 1)"),
    (_yaml(cameras={"lighting": {"period": 0}}), "cameras.lighting.period: must be > 0 s"),
    (_yaml(cameras={"lighting": {"phase": 1}}), "cameras.lighting.phase: unknown key"),
    (_yaml(cameras={"lighting": 3}), "cameras.lighting: expected a mapping"),
    (_yaml(cameras={"exposre": 0.002}), "cameras.exposre: unknown key"),
    (_yaml(legs={"warming": 1.0}), "legs.warming: must be in [-0.1, 0.1]"),
    (_yaml(legs={"expansion": "steel"}), "legs.expansion: expected a number"),
    (_yaml(since_calibration=-1), "since_calibration: must be in [0"),
    (_yaml(description=5), "description: expected a string"),
    (
        "truth: {cameras: " + CAMERAS + "}\nhost: {cameras: " + CAMERAS + "}\ncameras: {skew: .nan}\n",
        "cameras.skew: must be finite",
    ),
]


@pytest.mark.parametrize("text, message", BAD_WORLDS)
def test_a_bad_world_is_one_line_naming_file_and_field(tmp_path, capsys, text, message):
    path = _world(tmp_path, text)
    status = stewart_host(["sim", "--world", str(path), "--log", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith(f"stewart-host sim: error: {path}: "), err
    assert message in err
    assert not (tmp_path / "runs").exists()  # refused before anything ran


@pytest.mark.slow
def test_a_world_whose_true_cameras_are_no_cameras_file_names_that_file(tmp_path):
    not_cameras = tmp_path / "rig.yaml"
    not_cameras.write_text("image_size: [10, 10]\n", encoding="utf-8")
    path = _world(tmp_path, _yaml(truth={"cameras": str(not_cameras)}))
    result = run_module("host", "sim", "--world", str(path), "--log", str(tmp_path / "runs"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip() == f"stewart-host sim: error: {not_cameras}: cameras: missing"


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--world", "nowhere", "nowhere: neither a world preset (ideal, lab, paper) nor a world file"),
        ("--vision-latency", "0.0001", "--vision-latency: must be >= exposure/2 + skew"),
        ("--camera-rate", "0", "--camera-rate: must be in (0, 200] Hz"),
        ("--gain", "1.5", "--gain: must be in (0, 1]"),
        ("--duration", "0", "--duration: must be in (0, 3600] s"),
    ],
)
def test_bad_options_of_sim_are_one_line(tmp_path, capsys, option, value, message):
    status = stewart_host(["sim", option, value, "--log", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and message in err, err


def test_paths_in_a_world_file_are_relative_to_it(tmp_path):
    (tmp_path / "sub").mkdir()
    save_cameras(load_cameras(CAMERAS), tmp_path / "sub" / "true.yaml")
    path = tmp_path / "sub" / "w.yaml"
    path.write_text("truth: {cameras: true.yaml}\nhost: {cameras: ../sub/true.yaml}\n", encoding="utf-8")
    world = load_world(str(path))
    assert world.true_cameras == (tmp_path / "sub" / "true.yaml").resolve()
    assert world.cameras == CameraBehaviour()  # the defaults: the ideal behaviour


def _sim(tmp_path, capsys, *args) -> dict:
    status = stewart_host(["sim", "--duration", "7", "--no-plots", "--json", "--log", str(tmp_path), *args])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return json.loads(captured.out)


@pytest.mark.slow
@pytest.mark.parametrize("preset", PRESETS)
def test_each_preset_runs_a_short_sim_and_says_so(tmp_path, capsys, preset):
    """`lab` is run as the default world (no --world)."""
    result = _sim(tmp_path, capsys, *(["--world", preset] if preset != "lab" else []))
    world = load_world(preset)
    summary = json.loads((Path(result["run_directory"]) / "summary.json").read_text())
    assert summary["world"] == preset and result["world"] == preset
    assert result["ended"] == summary["ended"] == "completed"
    assert summary["host_cameras"] == str(world.host_cameras) and summary["true_cameras"] == str(
        world.true_cameras
    )
    assert summary["camera_rate_hz"] == world.cameras.rate
    closed = np.array(list(result["closed_loop"].values()))
    opened = np.array(list(result["open_loop"].values()))
    assert np.linalg.norm(closed[:3]) < 0.5 * np.linalg.norm(opened[:3])  # vision still helps
    # one measurement per pair delivered over the settling hold (1 s) and the trajectory (7 s)
    expected = 8.0 * world.cameras.rate * (1 - world.cameras.drop)
    assert summary["vision_measurements"]["closed_loop"] == pytest.approx(expected, rel=0.03)


def test_the_lab_hosts_cameras_are_not_the_true_ones():
    world = load_world("lab")
    true, host = load_cameras(world.true_cameras), load_cameras(world.host_cameras)
    assert true.image_size == host.image_size == (1280, 1024)
    for t, h in zip(true.views, host.views):
        assert 0.01 < np.max(np.abs(t.K[:2, 2] - h.K[:2, 2])) < 1.0  # px: the principal points, off but close
        assert 1e-4 < np.linalg.norm(t.centre - h.centre) < 0.01  # m
    assert 1e-3 < abs(true.baseline - host.baseline) < 5e-3  # m: the ruler's 0.1 % of the 2.54 m baseline


@pytest.mark.slow
def test_true_cameras_are_honoured(tmp_path, capsys):
    """Cameras really 3 mm further along x than the host believes: the closed loop follows
    the cameras, so the TRUE pose ends about 3 mm off in x; with the true cameras it does not."""
    cameras = load_cameras(CAMERAS)
    moved = StereoCameras(
        *(
            Camera(c.name, c.K, c.dist, c.R, c.t - c.R @ np.array([0.003, 0.0, 0.0]), c.image_size)
            for c in cameras.views
        ),
        "moved",
    )
    save_cameras(moved, tmp_path / "moved.yaml")
    honest = _sim(tmp_path / "a", capsys, "--world", "ideal")
    fooled = _sim(tmp_path / "b", capsys, "--world", "ideal", "--true-cameras", str(tmp_path / "moved.yaml"))
    assert honest["closed_loop"]["x"] < 0.1e-3
    assert fooled["closed_loop"]["x"] == pytest.approx(0.003, rel=0.2)


def test_true_cameras_are_refused_for_real_cameras(tmp_path, capsys):
    status = stewart_host(
        [
            "run",
            "--geometry",
            str(paper_rig()),
            "--cameras",
            CAMERAS,
            "--camera",
            f"files:{tmp_path}",
            "--true-cameras",
            CAMERAS,
            "--pose",
            "0,0,0,0,0,0",
        ]
    )
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1
    assert "--true-cameras: only for simulated cameras (sim:...)" in err


def test_run_takes_the_cameras_file_from_a_sim_world_and_needs_one_otherwise(tmp_path, capsys):
    """`run --camera sim:lab` measures with the lab's board-calibrated cameras by default (the
    command gets past every file to the next check); any other camera needs --cameras."""
    status = stewart_host(
        [
            "run",
            "--geometry",
            str(paper_rig()),
            "--camera",
            "sim:lab",
            "--pose",
            "0,0,0,0,0,0",
            "--hold",
            "-1",
        ]
    )
    assert status == 2 and "--hold: must be a finite number of seconds >= 0" in capsys.readouterr().err
    status = stewart_host(
        [
            "run",
            "--geometry",
            str(paper_rig()),
            "--camera",
            "sim:lab",
            "--pose",
            "0,0,0,0,0,0",
            "--hold",
            "inf",
        ]
    )
    assert (
        status == 2 and "--hold: must be a finite number of seconds >= 0, got inf" in capsys.readouterr().err
    )
    status = stewart_host(
        ["run", "--geometry", str(paper_rig()), "--camera", f"files:{tmp_path}", "--pose", "0,0,0,0,0,0"]
    )
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "--cameras: required" in err


@pytest.mark.parametrize(
    "argv, log", [(["sim"], "runs"), (["sim", "--log", "d"], "d"), (["sim", "--out", "d"], "d")]
)
def test_sim_logs_under_log_and_takes_out_as_its_old_name(argv, log):
    """--log DIR as for run and serve; --out, its name before, still works and is not shown."""
    parser = build_parser("stewart-host", DESCRIPTION, COMMANDS)
    assert parser.parse_args(argv).log == log
    sub = next(a for a in parser._actions if a.dest == "command").choices["sim"]
    assert "--log DIR" in sub.format_help() and "--out" not in sub.format_help()
