"""Geometry files: the example loads, and every kind of fault gets its own one-line message."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from harness.processes import PAPER_RIG, run_module
from host.geometry import load_geometry, save_geometry, six_six_layout
from stewart_common.errors import InputError


def write(tmp_path, data, name="rig.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if isinstance(data, dict) else data)
    return path


@pytest.fixture
def rig():
    return yaml.safe_load(PAPER_RIG.read_text())


def test_paper_rig_matches_the_paper(paper_geometry):
    assert np.linalg.norm(paper_geometry.base_joints[:, :2], axis=1) == pytest.approx([0.8] * 6)
    assert np.linalg.norm(paper_geometry.platform_joints[:, :2], axis=1) == pytest.approx([0.6] * 6)
    assert paper_geometry.marker_radius == 0.1 and len(paper_geometry.markers) == 3


def test_save_and_load_round_trip(tmp_path, paper_geometry):
    path = tmp_path / "copy.yaml"
    save_geometry(paper_geometry, path)
    again = load_geometry(path)
    for key, value in paper_geometry.to_dict().items():
        np.testing.assert_allclose(getattr(again, key), value, rtol=0, atol=1e-15)
    assert not list(tmp_path.glob(".*tmp")), "atomic write left a temporary file"


def test_leg_length_at_zero_defaults_to_home_lengths(tmp_path, rig, paper_geometry):
    del rig["leg_length_at_zero"]
    np.testing.assert_allclose(
        load_geometry(write(tmp_path, rig)).leg_length_at_zero, paper_geometry.leg_length_at_zero
    )


def broken(rig, key, value):
    changed = dict(rig)
    if value is KeyError:
        del changed[key]
    else:
        changed[key] = value
    return changed


CASES = [
    ("base_joints", KeyError, "base_joints: missing"),
    ("platform_joints", KeyError, "platform_joints: missing"),
    ("home_height", KeyError, "home_height: missing"),
    ("leg_length_min", KeyError, "leg_length_min: missing"),
    ("leg_length_max", KeyError, "leg_length_max: missing"),
    ("markers", KeyError, "markers: missing"),
    ("marker_radius", KeyError, "marker_radius: missing"),
    ("base_joints", [[0, 0, 0]] * 5, "base_joints: expected shape 6x3, got 5x3"),
    ("platform_joints", [[0, 0]] * 6, "platform_joints: expected shape 6x3, got 6x2"),
    ("platform_joints", [[0, 0, "x"]] * 6, "platform_joints: expected numbers"),
    ("base_joints", [[float("nan"), 0, 0]] * 6, "base_joints: contains NaN"),
    ("home_height", "tall", "home_height: expected a number"),
    ("home_height", float("inf"), "home_height: must be finite"),
    ("marker_radius", -0.1, "marker_radius: must be > 0"),
    ("leg_length_max", 0.7, "leg_length_min: must be below leg_length_max"),
    ("leg_length_max", 1.0, "home_height: leg 1 is 1.0366 m long at home"),
    ("leg_length_at_zero", [1.0] * 5, "leg_length_at_zero: expected shape 6"),
    ("markers", [[0.4, 0, 0], [-0.15, 0.35, 0]], "markers: need at least 3 markers"),
    ("markers", [[0.4, 0, 0], [0.0, 0, 0], [-0.4, 0, 0]], "markers: collinear"),
    ("markers", [[0.4, 0, 0], [0.3, 0.05, 0], [-0.25, -0.28, 0]], "overlap"),
    ("markers", [[0.4, 0, 0], [-0.15, 0.35, 0.05], [-0.25, -0.28, 0]], "in one plane"),
]


@pytest.mark.parametrize("key,value,message", CASES, ids=[f"{k}:{m[:20]}" for k, _, m in CASES])
def test_each_fault_names_file_and_field(tmp_path, rig, key, value, message):
    path = write(tmp_path, broken(rig, key, value))
    with pytest.raises(InputError) as error:
        load_geometry(path)
    assert str(error.value).startswith(f"{path}: ")
    assert message in str(error.value)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(
    "text,message",
    [
        ("base_joints: [1, 2\n", "not valid YAML at line"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("", "expected a mapping"),
    ],
)
def test_not_a_geometry_file(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        load_geometry(write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_geometry(tmp_path / "nope.yaml")


def test_layout_generator_pairs_joints():
    geometry = six_six_layout(
        1.0,
        0.5,
        math.radians(30),
        math.radians(10),
        1.0,
        0.5,
        2.0,
        [[0.3, 0, 0], [-0.1, 0.25, 0], [-0.2, -0.2, 0]],
        0.05,
    )
    base_angles = np.degrees(np.arctan2(geometry.base_joints[:, 1], geometry.base_joints[:, 0])) % 360
    np.testing.assert_allclose(base_angles, [345, 15, 105, 135, 225, 255])
    platform_angles = (
        np.degrees(np.arctan2(geometry.platform_joints[:, 1], geometry.platform_joints[:, 0])) % 360
    )
    np.testing.assert_allclose(platform_angles, [305, 55, 65, 175, 185, 295])


def test_cli_reports_bad_geometry_in_one_line_exit_2(tmp_path, rig):
    path = write(tmp_path, broken(rig, "markers", [[0.4, 0, 0], [0.0, 0, 0], [-0.4, 0, 0]]))
    result = run_module("host", "ik", "--geometry", str(path), "--pose", "0,0,0,0,0,0")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "markers: collinear" in result.stderr and "Traceback" not in result.stderr


def test_a_misspelt_key_is_named_with_the_nearest_known_one(tmp_path, rig):
    """A misspelt optional key used to be ignored and its default used in silence; a geometry
    file may hold keys of other tools (the format allows more keys), so it is a warning."""
    rig["leg_length_at_zeros"] = rig.pop("leg_length_at_zero")
    rig["made_by"] = "another tool"  # allowed, and no warning
    path = write(tmp_path, rig)
    result = run_module("host", "ik", "--geometry", str(path), "--pose", "0,0,0,0,0,0", "--json")
    assert result.returncode == 0 and json.loads(result.stdout)["extensions"] == [0.0] * 6
    assert result.stderr == (
        f"warning: {path}: leg_length_at_zeros: unknown key, ignored (did you mean 'leg_length_at_zero'?)\n"
    )
