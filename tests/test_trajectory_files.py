"""Trajectory files: the examples load and pass the motion check; bad files get one-line errors."""

from pathlib import Path

import numpy as np
import pytest

from host.geometry import load_geometry
from host.trajectory import check_motion, load_trajectory, parse_trajectory
from stewart_common.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry(ROOT / "examples" / "paper-rig.yaml")


@pytest.mark.parametrize(
    "name", ["trajectory-moves.yaml", "trajectory-waypoints.yaml", "trajectory-waypoints.csv"]
)
def test_examples_load_and_are_reachable(name):
    path = load_trajectory(ROOT / "examples" / name)
    assert path.duration > 0
    assert path.source.endswith(name)
    check_motion(GEOMETRY, path)
    np.testing.assert_allclose(path.velocity_many([0.0, path.duration]), 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "name", ["trajectory-moves.yaml", "trajectory-waypoints.yaml", "trajectory-waypoints.csv"]
)
def test_a_file_s_text_is_the_trajectory_the_file_is(name):
    """What serve's clients send: the text and the file's name, never a path to open."""
    file = ROOT / "examples" / name
    loaded, parsed = load_trajectory(file), parse_trajectory(file.read_text(), f"sent/{name}")
    times = np.linspace(0, loaded.duration, 500)
    np.testing.assert_array_equal(parsed.sample_many(times), loaded.sample_many(times))
    assert parsed.source == f"sent/{name}"
    with pytest.raises(InputError, match=r"^sent/x.txt: unknown trajectory format .txt"):
        parse_trajectory(file.read_text(), "sent/x.txt")


def test_waypoints_pass_through_every_waypoint_without_overshoot(tmp_path):
    file = tmp_path / "w.csv"
    file.write_text(
        "t,x,y,z,alpha,beta,theta\n1,0,0,0,0,0,0\n2,0.05,0,0,0,0,0\n3,0.05,0.02,0,0,0,0\n5,0,0,0,0,0,0.1\n"
    )
    path = load_trajectory(file)
    assert path.duration == pytest.approx(4.0)  # relative to the first waypoint
    np.testing.assert_allclose(
        path.sample_many([0, 1, 2, 4]),
        [[0] * 6, [0.05, 0, 0, 0, 0, 0], [0.05, 0.02, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0.1]],
        atol=1e-15,
    )
    poses = path.sample_many(np.linspace(0, 4, 4001))
    assert poses[:, 0].max() <= 0.05 + 1e-15 and poses[:, 0].min() >= -1e-15
    assert np.all(np.diff(poses[:, 5]) >= -1e-15)  # monotone where the waypoints are


def test_moves_file_goes_through_each_pose_and_holds(tmp_path):
    file = tmp_path / "m.yaml"
    file.write_text(
        "max_velocity: [0.05, 0.05, 0.05, 0.1, 0.1, 0.1]\nmax_acceleration: [0.2, 0.2, 0.2, 0.4, 0.4, 0.4]\n"
        "start: [0.01, 0, 0, 0, 0, 0]\nmoves:\n  - {pose: [0.06, 0, 0, 0, 0, 0], hold: 2.0}\n  - pose: [0, 0, 0, 0, 0, 0]\n"
    )
    path = load_trajectory(file)
    np.testing.assert_allclose(path.sample(0.0), [0.01, 0, 0, 0, 0, 0])
    first = 0.05 / 0.05 + 0.25  # 50 mm at 50 mm/s, 0.25 s ramps
    np.testing.assert_allclose(
        path.sample_many([first, first + 1.0, first + 2.0]), [[0.06, 0, 0, 0, 0, 0]] * 3, atol=1e-12
    )
    np.testing.assert_allclose(path.end, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "suffix, text, message",
    [
        (".csv", "t,x,y\n0,1,2\n", "header: missing column\\(s\\) z, alpha, beta, theta"),
        (
            ".csv",
            "t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n1,0,0,0,0,0\n",
            "line 3: expected 7 fields, got 6",
        ),
        (
            ".csv",
            "t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n1,0,0,abc,0,0,0\n",
            "line 3: z: not a number: 'abc'",
        ),
        (".csv", "t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n1,0,0,nan,0,0,0\n", "line 3: z: must be finite"),
        (
            ".csv",
            "t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n0,0,0,0,0,0,0\n",
            "line 3: t: times must increase",
        ),
        (".csv", "t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n", "need at least 2 waypoints, got 1"),
        (
            ".yaml",
            "waypoints:\n  - {t: 0, pose: [0, 0, 0]}\n",
            r"waypoints\[0\].pose: expected shape 6, got 3",
        ),
        (".yaml", "waypoints:\n  - {pose: [0, 0, 0, 0, 0, 0]}\n", r"waypoints\[0\]: t: missing"),
        (
            ".yaml",
            "waypoints:\n  - {t: 0, pose: [0,0,0,0,0,0]}\n  - {t: -1, pose: [0,0,0,0,0,0]}\n",
            r"waypoints\[1\].t: times must increase",
        ),
        (".yaml", "waypoints: 3\n", "waypoints: expected a non-empty list"),
        (".yaml", "moves: []\nwaypoints: []\n", "expected exactly one of 'waypoints' or 'moves'"),
        (".yaml", "moves:\n  - pose: [0,0,0,0,0,0]\n", "max_velocity: missing"),
        (
            ".yaml",
            "max_velocity: [1,1,1,1,1,0]\nmax_acceleration: [1,1,1,1,1,1]\nmoves:\n  - pose: [0,0,0,0,0,0]\n",
            "max_velocity: every value must be > 0",
        ),
        (
            ".yaml",
            "max_velocity: [1,1,1,1,1,1]\nmax_acceleration: [1,1,1,1,1,1]\nprofile: sine\nmoves:\n  - pose: [0,0,0,0,0,0]\n",
            "profile: expected 'trapezoid' or 'scurve'",
        ),
        (
            ".yaml",
            "max_velocity: [1,1,1,1,1,1]\nmax_acceleration: [1,1,1,1,1,1]\nmoves:\n  - {pose: [0,0,0,0,0,0], hold: -1}\n",
            r"moves\[0\].hold: must be > 0",
        ),
        (".yaml", "[1, 2]\n", "expected a mapping of keys at the top level"),
        (".txt", "", "unknown trajectory format .txt"),
        (
            ".yaml",
            "bogus: 1\nwaypoints:\n  - {t: 0, pose: [0,0,0,0,0,0]}\n",
            r"bogus: unknown key \(expected one of waypoints\)",
        ),
        (
            ".yaml",
            "waypoints:\n  - {t: 0, pose: [0,0,0,0,0,0], speed: 1}\n",
            r"waypoints\[0\].speed: unknown key \(expected one of t, pose\)",
        ),
        (
            ".yaml",
            "max_velocity: [1,1,1,1,1,1]\nmax_acceleration: [1,1,1,1,1,1]\nprofle: scurve\nmoves:\n"
            "  - pose: [0,0,0,0,0,0]\n",
            r"profle: unknown key \(did you mean 'profile'\? expected one of moves, ",
        ),
        (
            ".yaml",
            "max_velocity: [1,1,1,1,1,1]\nmax_acceleration: [1,1,1,1,1,1]\nmoves:\n"
            "  - {pose: [0,0,0,0,0,0], speeed: 0.1}\n",
            r"moves\[0\].speeed: unknown key \(expected one of pose, hold\)",
        ),
        (
            ".yaml",
            "max_velocity: [1,1,1,1,1,1]\nmax_acceleration: [1,1,1,1,1,1]\nmoves:\n"
            "  - {pose: [0,0,0,0,0,0], hodl: 1}\n",
            r"moves\[0\].hodl: unknown key \(did you mean 'hold'\?",
        ),
    ],
)
def test_bad_files_get_one_line_errors_naming_file_and_field(tmp_path, suffix, text, message):
    file = tmp_path / f"bad{suffix}"
    file.write_text(text)
    with pytest.raises(InputError, match=message) as caught:
        load_trajectory(file)
    assert str(caught.value).startswith(str(file))
    assert "\n" not in str(caught.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_trajectory(tmp_path / "nothing.csv")


def test_yaml_numbers_without_a_dot_read_as_written(tmp_path):
    """PyYAML (YAML 1.1) leaves 2e1 and 1e3 strings; they are still the numbers written."""
    file = tmp_path / "w.yaml"
    file.write_text(
        "waypoints:\n  - {t: 0, pose: [0, 0, 0, 0, 0, 0]}\n  - {t: 2e1, pose: [0.01, 0, 0, 0, 0, 0]}\n"
        "  - {t: 1e3, pose: [0, 0, 0, 0, 0, 0]}\n"
    )
    path = load_trajectory(file)
    assert path.duration == 1e3
    np.testing.assert_allclose(path.sample(20.0), [0.01, 0, 0, 0, 0, 0])


def test_a_trajectory_longer_than_two_hours_is_refused_before_it_is_sampled(tmp_path):
    """`t: 1e308` reads as the number written; checking it at 200 Hz would take 2e310 setpoints."""
    path = tmp_path / "long.yaml"
    path.write_text(
        "waypoints:\n  - {t: 0, pose: [0, 0, 0, 0, 0, 0]}\n  - {t: 1e308, pose: [0.01, 0, 0, 0, 0, 0]}\n"
    )
    with pytest.raises(InputError, match=r"long.yaml: lasts 1e\+308 s, more than 7200 s"):
        check_motion(GEOMETRY, load_trajectory(path))
