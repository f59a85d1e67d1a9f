"""`stewart-host ik|fk`: the documented JSON contract, through a real subprocess."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.processes import PAPER_RIG, run_module
from host.kinematics import POSE_AXES, extensions, leg_lengths
from stewart_common.cli import join_negative_values

POSE = [-0.1, 0.02, -0.03, 0.01, -0.05, 0.1]
POSE_TEXT = ",".join(str(v) for v in POSE)


@pytest.mark.parametrize("form", ["equals", "separate"])
def test_ik_json_contract(paper_geometry, form):
    pose_args = [f"--pose={POSE_TEXT}"] if form == "equals" else ["--pose", POSE_TEXT]
    result = run_module("host", "ik", "--geometry", str(PAPER_RIG), *pose_args, "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data) == {"leg_lengths", "extensions"}
    np.testing.assert_allclose(data["leg_lengths"], leg_lengths(paper_geometry, POSE), atol=1e-15)
    np.testing.assert_allclose(data["extensions"], extensions(paper_geometry, POSE), atol=1e-15)


def test_fk_json_contract_inverts_ik(paper_geometry):
    lengths = ",".join(repr(float(v)) for v in leg_lengths(paper_geometry, POSE))
    result = run_module("host", "fk", "--geometry", str(PAPER_RIG), "--lengths", lengths, "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data) == {"pose", "iterations", "residual"}
    assert list(data["pose"]) == list(POSE_AXES)
    np.testing.assert_allclose([data["pose"][a] for a in POSE_AXES], POSE, atol=1e-12)
    assert data["residual"] <= 1e-12 and data["iterations"] >= 1


def test_fk_with_guess_in_separate_form(paper_geometry):
    lengths = ",".join(repr(float(v)) for v in leg_lengths(paper_geometry, POSE))
    result = run_module(
        "host", "fk", "--geometry", str(PAPER_RIG), "--lengths", lengths, "--guess", POSE_TEXT, "--json"
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["iterations"] == 0


def test_human_table_in_mm_and_degrees():
    result = run_module("host", "ik", "--geometry", str(PAPER_RIG), "--pose", POSE_TEXT)
    assert result.returncode == 0
    assert "x -100.0000 mm" in result.stdout and "theta  +5.7296°" in result.stdout


def test_fk_no_convergence_exit_1():
    result = run_module(
        "host", "fk", "--geometry", str(PAPER_RIG), "--lengths", "0.1,5,0.1,5,0.1,5", "--json"
    )
    assert result.returncode == 1
    assert result.stdout == "" and "did not converge" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "args,message",
    [
        (
            ["ik", "--geometry", str(PAPER_RIG), "--pose", "1,2,3"],
            "--pose: expected 6 comma-separated numbers, got 3",
        ),
        (["ik", "--geometry", str(PAPER_RIG), "--pose", "a,b,c,d,e,f"], "--pose: expected 6"),
        (["ik", "--geometry", "missing.yaml", "--pose", "0,0,0,0,0,0"], "missing.yaml: file not found"),
        (
            ["fk", "--geometry", str(PAPER_RIG), "--lengths", "1,1,1,1,1,nan"],
            "--lengths: values must be finite",
        ),
        (["ik", "--pose", "0,0,0,0,0,0"], "--geometry"),
    ],
)
def test_bad_input_exit_2_one_line(args, message):
    result = run_module("host", *args)
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr


def test_ik_warns_outside_workspace():
    result = run_module("host", "ik", "--geometry", str(PAPER_RIG), "--pose", "0,0,0.4,0,0,0", "--json")
    assert result.returncode == 0
    assert "outside the workspace" in result.stderr and "leg_length_max" in result.stderr


def test_join_negative_values_only_touches_option_values():
    assert join_negative_values(["ik", "--pose", "-0.1,0", "--json"]) == ["ik", "--pose=-0.1,0", "--json"]
    assert join_negative_values(["--pose", "-.5"]) == ["--pose=-.5"]
    assert join_negative_values(["--json", "--pose=-1"]) == ["--json", "--pose=-1"]
    assert join_negative_values(["--seed", "3"]) == ["--seed", "3"]


def test_fk_warns_on_lengths_outside_the_leg_range(paper_geometry):
    # 3 m legs on a rig whose legs reach 1.35 m: solved if it can be, but never silently
    lengths = [1.0, 1.0, 1.0, 1.0, 1.0, 3.0]
    result = run_module(
        "host", "fk", "--geometry", str(PAPER_RIG), "--lengths", ",".join(map(str, lengths)), "--json"
    )
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert warnings == [
        "stewart-host fk: warning: leg length outside the workspace: leg 6 leg_length_max: "
        f"3.000000 m is {(3.0 - paper_geometry.leg_length_max) * 1e3:.3f} mm beyond {paper_geometry.leg_length_max:.6f} m"
    ]
    assert "Traceback" not in result.stderr and result.returncode in (0, 1)
    inside = run_module("host", "fk", "--geometry", str(PAPER_RIG), "--lengths", "1,1,1,1,1,1", "--json")
    assert inside.returncode == 0 and "warning" not in inside.stderr


def test_fk_warns_when_it_finds_the_mirror_assembly_below_the_base():
    lengths = ["--lengths", "1,1,1,1.1,1.1,1.1"]
    below = run_module(
        "host", "fk", "--geometry", str(PAPER_RIG), *lengths, "--guess", "0,0,-1.8,0,0,0", "--json"
    )
    assert below.returncode == 0 and json.loads(below.stdout)["pose"]["z"] < -1.7
    assert below.stderr.strip() == (
        "stewart-host fk: warning: solved pose outside the workspace: legs 1,2,3,4,5,6 point "
        "below the base (the mirror image of the assembly); give a --guess near the real pose"
    )
    above = run_module("host", "fk", "--geometry", str(PAPER_RIG), *lengths, "--json")
    assert above.returncode == 0 and "warning" not in above.stderr
