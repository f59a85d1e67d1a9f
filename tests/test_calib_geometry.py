"""stewart-calib geometry: the 42-parameter fit recovers a perturbed rig from noisy data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calibration.dataset import CalibrationData, read_dataset, write_dataset
from calibration.evaluate import prediction_rms
from calibration.geometry_fit import (
    PARAMETERS,
    fit_geometry,
    full_jacobian,
    pack,
    residuals,
    unpack,
)
from calibration.poses import candidate_poses, plan_calibration_poses
from calibration.synthetic import synthetic_dataset
from harness.processes import run_module
from host.geometry import load_geometry
from host.kinematics import extensions, forward_kinematics
from host.loop.correction import pose_error
from host.loop.correction_limits import ToleranceLimits
from host.sim.rig import perturbed_geometry

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = load_geometry(ROOT / "examples" / "paper-rig.yaml")


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000))
def test_fit_recovers_perturbed_rig_and_beats_nominal_on_fresh_poses(seed):
    truth = perturbed_geometry(NOMINAL, seed)
    data = synthetic_dataset(truth, plan_calibration_poses(NOMINAL, 40, seed), seed)
    fit = fit_geometry(NOMINAL, data)
    fresh = candidate_poses(NOMINAL, 300, np.random.default_rng([seed, 7]))
    fitted, nominal = prediction_rms(fit.geometry, truth, fresh), prediction_rms(NOMINAL, truth, fresh)
    assert fitted < 0.05e-3  # the goal: within 0.05 mm RMS of the truth on fresh poses
    assert nominal > 1e-3 and fitted < nominal / 20
    assert fit.rms_after < 0.12e-3 < 1e-3 < fit.rms_before
    assert fit.holdout_rms_after < 0.15e-3 and fit.holdout_rms_before > 1e-3
    # the parameters themselves: within 4 standard deviations of the truth
    assert np.all(np.abs(pack(fit.geometry) - pack(truth)) < 4 * fit.std + 1e-5)


@settings(max_examples=3, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000))
def test_the_fitted_tolerance_holds_the_correction_the_fitted_rig_still_needs(seed):
    """The file states what the fit knows, not the nominal's tolerance: the rig planned with
    the fitted file needs, anywhere on fresh poses, less than the limits that tolerance sets."""
    truth = perturbed_geometry(NOMINAL, seed)
    data = synthetic_dataset(truth, plan_calibration_poses(NOMINAL, 40, seed), seed)
    fit = fit_geometry(NOMINAL.with_changes(tolerance=0.002), data)
    assert fit.geometry.tolerance == fit.tolerance and 0.02e-3 < fit.tolerance < 0.2e-3
    limits = ToleranceLimits(fit.geometry)
    for pose in candidate_poses(NOMINAL, 60, np.random.default_rng([seed, 8])):
        reached = forward_kinematics(
            truth, truth.leg_length_at_zero + extensions(fit.geometry, pose), guess=pose
        ).pose
        need = pose_error(pose, reached)
        translation, rotation = limits.at(pose)
        assert np.linalg.norm(need[:3]) < translation and np.linalg.norm(need[3:]) < rotation


def test_jacobian_matches_finite_differences():
    truth = perturbed_geometry(NOMINAL, 3)
    data = synthetic_dataset(truth, plan_calibration_poses(NOMINAL, 30, 3), 3)
    vector = pack(NOMINAL)
    analytic = full_jacobian(NOMINAL, data.poses)
    step = 1e-7
    numeric = np.empty_like(analytic)
    for j in range(PARAMETERS):
        shifted = vector.copy()
        shifted[j] += step
        numeric[:, j] = (residuals(unpack(NOMINAL, shifted), data) - residuals(NOMINAL, data)).ravel() / step
    assert np.allclose(analytic, numeric, atol=1e-6)


def test_robust_loss_resists_outliers():
    truth = perturbed_geometry(NOMINAL, 5)
    data = synthetic_dataset(truth, plan_calibration_poses(NOMINAL, 40, 5), 5)
    spoiled = data.extensions.copy()
    spoiled[3, 2] += 5e-3
    spoiled[11, 4] -= 3e-3
    bad = CalibrationData(spoiled, data.poses, "spoiled")
    fresh = candidate_poses(NOMINAL, 300, np.random.default_rng(1))
    plain, robust = fit_geometry(NOMINAL, bad), fit_geometry(NOMINAL, bad, robust=True)
    assert robust.outliers >= 2
    assert (
        prediction_rms(robust.geometry, truth, fresh) < 0.05e-3 < prediction_rms(plain.geometry, truth, fresh)
    )


def test_planned_poses_are_reachable_spread_and_better_than_random():
    from calibration.geometry_fit import identification_condition
    from host.workspace import check_pose

    poses = plan_calibration_poses(NOMINAL, 30, 2)
    assert poses.shape == (30, 6)
    assert all(not check_pose(NOMINAL, pose) for pose in poses)
    assert len(np.unique(np.round(poses, 9), axis=0)) == 30
    random = candidate_poses(NOMINAL, 30, np.random.default_rng(2))
    assert identification_condition(NOMINAL, poses)[0] < identification_condition(NOMINAL, random)[0]
    from stewart_common.errors import InputError

    with pytest.raises(InputError, match="at least 30"):
        plan_calibration_poses(NOMINAL, 29, 2)


@pytest.fixture(scope="module")
def good_csv(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("calib") / "D.csv"
    write_dataset(
        path, synthetic_dataset(perturbed_geometry(NOMINAL, 8), plan_calibration_poses(NOMINAL, 40, 8), 8)
    )
    return path


def test_cli_writes_a_fitted_geometry_with_the_same_schema(good_csv, tmp_path):
    out = tmp_path / "fitted.yaml"
    result = run_module(
        "calibration",
        "geometry",
        "--nominal",
        "examples/paper-rig.yaml",
        "--data",
        str(good_csv),
        "--out",
        str(out),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["parameters"] == 42
    assert summary["rms_after"] < 0.1e-3 < 1e-3 < summary["rms_before"]
    assert summary["rms_holdout_after"] < 0.15e-3
    fitted = load_geometry(out)
    import yaml

    assert set(yaml.safe_load(out.read_text())) >= set(NOMINAL.to_dict())
    assert np.allclose(fitted.markers, NOMINAL.markers) and fitted.home_height == NOMINAL.home_height
    assert np.all(np.isfinite(np.array(summary["std"]["base_joints"])))


def _csv_variant(good_csv: Path, tmp_path: Path, edit) -> Path:
    lines = good_csv.read_text().splitlines()
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


def _drop_theta(lines):
    return [",".join(line.split(",")[:-1]) for line in lines]


def _nan_in_row_5(lines):
    cells = lines[4].split(",")
    cells[8] = "nan"
    return lines[:4] + [",".join(cells)] + lines[5:]


def _translations_only(lines):
    rows = [line.split(",") for line in lines[1:]]
    return lines[:1] + [",".join(row[:9] + ["0", "0", "0"]) for row in rows]


@pytest.mark.parametrize(
    "edit, message",
    [
        (_drop_theta, "header: missing column(s) theta"),
        (_nan_in_row_5, "line 5: z: must be finite"),
        (lambda lines: lines[:6], "too few poses: 5 rows"),
        (lambda lines: lines[:14], "13 rows leave 10 to fit once 3 are held out"),
        (_translations_only, "degenerate pose set"),
        (lambda lines: lines[:1], "no data rows"),
        (lambda lines: lines[:3] + ["1,2,3"] + lines[4:], "line 4: expected 12 fields"),
        (
            lambda lines: lines[:3] + [lines[3].replace(lines[3].split(",")[0], "abc", 1)] + lines[4:],
            "line 4: s1: not a number",
        ),
    ],
)
def test_cli_rejects_bad_data_with_one_line_and_writes_nothing(good_csv, tmp_path, edit, message):
    bad = _csv_variant(good_csv, tmp_path, edit)
    out = tmp_path / "fitted.yaml"
    result = run_module(
        "calibration",
        "geometry",
        "--nominal",
        "examples/paper-rig.yaml",
        "--data",
        str(bad),
        "--out",
        str(out),
        "--json",
    )
    assert result.returncode == 2
    assert message in result.stderr and str(bad) in result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert not out.exists()


def test_cli_rejects_a_bad_nominal_file(good_csv, tmp_path):
    nominal = tmp_path / "nominal.yaml"
    nominal.write_text(
        (ROOT / "examples" / "paper-rig.yaml").read_text().replace("home_height: 0.9", "home_height: -1")
    )
    out = tmp_path / "fitted.yaml"
    result = run_module(
        "calibration", "geometry", "--nominal", str(nominal), "--data", str(good_csv), "--out", str(out)
    )
    assert result.returncode == 2 and "home_height" in result.stderr and not out.exists()


def test_dataset_round_trip(tmp_path):
    data = synthetic_dataset(NOMINAL, plan_calibration_poses(NOMINAL, 30, 4), 4)
    write_dataset(tmp_path / "D.csv", data)
    again = read_dataset(tmp_path / "D.csv")
    assert np.array_equal(again.extensions, data.extensions) and np.array_equal(again.poses, data.poses)
