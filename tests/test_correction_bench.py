"""Issue 25's bench, end to end: `stewart-host run --lockstep` against `firmware_sim --lockstep`
over `stewart-relay` (harness/bench.py), the nominal paper rig's geometry, cameras exactly where
the host believes them, a true rig of N(0, 2 mm) on every joint coordinate and leg zero. The
true pose is the true geometry's forward kinematics of the extensions the legs report.

Lockstep: nothing depends on the machine's load."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.bench import GEOMETRY, Bench
from host.geometry import load_geometry, save_geometry
from host.kinematics import extensions, forward_kinematics
from host.loop.correction import pose_error
from host.sim.rig import perturbed_geometry
from host.telemetry.csvlog import read_telemetry

NOMINAL = load_geometry(GEOMETRY)
#: The issue's pose: 60, -40, 20 mm; 2, -3, 4 degrees.
POSE = np.array([0.06, -0.04, 0.02, *np.radians([2.0, -3.0, 4.0])])
#: Seed 4's rig needs 7.06 mm / 11.96 mrad there: more than the 10 mrad the correction was once cut to.
TRUE = perturbed_geometry(NOMINAL, seed=4, error=0.002, normal=True)
RUN_TIMEOUT = 300.0  # s of wall time, however loaded the machine


def true_error(outcome: dict) -> np.ndarray:
    """target ⊖ true pose (6,: m, rotation vector rad) from the extensions `--json` reports."""
    reported = np.array(outcome["extensions"], dtype=float)
    true_pose = forward_kinematics(TRUE, TRUE.leg_length_at_zero + reported, guess=POSE).pose
    return pose_error(POSE, true_pose)


@pytest.fixture(scope="module")
def true_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "true.yaml"
    save_geometry(TRUE, path)
    return path


def bench_run(directory, true_file, *args: str):
    """One `run --lockstep --pose POSE --hold 4 --json` on a fresh bench: (run, --json object)."""
    with Bench(directory, true_geometry=true_file) as bench:
        bench.start_bus()
        bench.start_firmware(lockstep=True)
        pose = ",".join(repr(float(v)) for v in POSE)
        host = bench.start_host("--pose", pose, "--hold", "4", "--json", *args, lockstep=True)
        run = bench.finish_host(host, timeout=RUN_TIMEOUT)
    assert run.status == 0, run.stderr
    return run, json.loads(run.stdout)


def test_the_rig_needs_more_than_the_old_cap():
    reached = forward_kinematics(TRUE, TRUE.leg_length_at_zero + extensions(NOMINAL, POSE), guess=POSE).pose
    assert np.linalg.norm(pose_error(POSE, reached)[3:]) > 0.011  # open loop: 11.96 mrad


@pytest.mark.slow
def test_the_closed_loop_ends_at_the_target_and_says_its_correction_was_not_limited(tmp_path, true_file):
    run, outcome = bench_run(tmp_path, true_file)
    error = true_error(outcome)
    assert np.linalg.norm(error[:3]) < 0.3e-3 and np.linalg.norm(error[3:]) < 0.5e-3, error
    correction = outcome["correction"]
    assert correction["limited"] == {"translation": False, "rotation": False}
    assert correction["limits"]["from"] == "tolerance" and correction["limits"]["rotation"] > 0.02
    assert "warning" not in run.stderr and "LIMITED" not in run.stderr
    assert outcome["link"] == {"late_points": 0, "stalls": 0, "longest_stall_s": 0.0}  # lockstep: none
    assert json.loads((run.run_directory / "summary.json").read_text())["correction"] == correction
    telemetry = read_telemetry(run.run_directory / "telemetry.csv")
    assert np.nansum(telemetry["limited_rotation"]) == 0 and np.all(np.isfinite(telemetry["residual"][-10:]))


@pytest.mark.slow
def test_a_correction_cut_short_says_so_everywhere(tmp_path, true_file):
    """--max-correction 0.01,0.01 is the old cap: the platform stops 2 mrad short, as the issue
    saw, but now the run says so, and by how much, per axis."""
    run, outcome = bench_run(tmp_path, true_file, "--max-correction", "0.01,0.01")
    error = true_error(outcome)
    assert np.linalg.norm(error[3:]) > 1.5e-3  # still short, as before: the limit holds
    correction = outcome["correction"]
    assert correction["limited"] == {"translation": False, "rotation": True}
    residual = np.array(list(correction["residual"].values()))
    np.testing.assert_allclose(residual[3:], error[3:], atol=0.1e-3)  # what it says is left is left
    assert correction["limits"] == {"translation": 0.01, "rotation": 0.01, "from": "--max-correction"}
    assert correction["limited_s"]["rotation"] > 3.0
    warning = [line for line in run.stderr.splitlines() if "warning:" in line]
    assert (
        len(warning) == 1
        and "the correction ended LIMITED, rotation to 10 mrad by --max-correction" in warning[0]
    )
    assert "stewart-calib geometry or bundle" in warning[0]
    assert "correction LIMITED (rotation)" in run.stderr  # the live status line
    summary = json.loads((run.run_directory / "summary.json").read_text())
    assert summary["correction"] == correction
    telemetry = read_telemetry(run.run_directory / "telemetry.csv")
    assert np.all(telemetry["limited_rotation"][-100:] == 1) and np.all(
        telemetry["limited_translation"][-100:] == 0
    )
    np.testing.assert_allclose(telemetry["residual"][-1], residual, atol=1e-5)
