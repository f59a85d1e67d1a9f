"""stewart-calib bundle: the joint fit recovers seeded true cameras and geometry (in the
base-frame convention) from synthetic marker images and encoders; degenerate data is refused;
the gauge is what the convention says; bad input through the real command."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calibration import baseframe
from calibration.bundle import FULL, BundleProblem, BundleSettings, fit_bundle
from calibration.dataset import BundleData, write_dataset
from calibration.evaluate import vision_errors
from calibration.geometry_fit import pack
from calibration.poses import (
    PoseRange,
    candidate_poses,
    markers_visible,
    plan_calibration_poses,
)
from calibration.synthetic import IMAGE_NOISE, synthetic_bundle_dataset
from harness.processes import run_module
from host.geometry import load_geometry
from host.kinematics import extensions_batch, pose_to_transform, transform_to_pose
from host.sim.rig import perturbed_cameras, perturbed_geometry
from host.vision.cameras import Camera, StereoCameras, load_cameras
from stewart_common.errors import InputError, JobError

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = load_geometry(ROOT / "examples" / "paper-rig.yaml")
CAMERAS = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
WHERE = PoseRange(accept=markers_visible(NOMINAL, CAMERAS))


def _rig(seed: int):
    return perturbed_geometry(NOMINAL, seed), perturbed_cameras(CAMERAS, seed)


def _poses(seed: int, count: int = 40) -> np.ndarray:
    return plan_calibration_poses(NOMINAL, count, seed, WHERE)


def _rotation_error(fitted: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of fitted true^T: the parametrisation R = exp(w) R0 of the fit."""
    return cv2.Rodrigues(fitted @ true.T)[0].ravel()


@pytest.fixture(scope="module")
def seeded_fit():
    truth, true_cameras = _rig(4)
    poses = _poses(4)
    data = synthetic_bundle_dataset(truth, true_cameras, poses, 4)
    return truth, true_cameras, poses, fit_bundle(NOMINAL, CAMERAS, data)


@pytest.mark.slow
def test_fit_reaches_the_noise_and_the_held_out_poses_too(seeded_fit):
    *_, fit = seeded_fit
    assert fit.rms_px_before > 10 * IMAGE_NOISE  # board-calibration errors: about 1 px
    assert 0.85 * IMAGE_NOISE < fit.rms_px_after < 1.02 * IMAGE_NOISE
    assert (
        abs(fit.holdout_rms_px_after / IMAGE_NOISE - 1) < 0.2 and fit.holdout_rms_px_before > 10 * IMAGE_NOISE
    )
    assert 0.85 < fit.sigma0 < 1.15 and fit.rms_leg_after < 2e-6
    # corrected for the degrees of freedom the fitted parameters take from the images: the noise
    assert fit.rms_px_after < fit.rms_px_after_dof and abs(fit.rms_px_after_dof / IMAGE_NOISE - 1) < 0.1
    assert fit.holdout_rms_px_after <= fit.holdout_rms_px_after_dof < 1.3 * IMAGE_NOISE
    assert fit.parameters == 12 + 12 + 36 + 6 * 40 and fit.identifiability.condition_number < 1e5


@pytest.mark.slow  # the module fixture it shares is a whole simulated run
def test_fit_recovers_the_true_cameras_and_geometry_in_the_convention(seeded_fit):
    truth, true_cameras, poses, fit = seeded_fit
    geometry, cameras, true_poses = baseframe.express(truth, true_cameras, poses)
    std = np.r_[
        np.ravel(fit.std["base_joints"]), np.ravel(fit.std["platform_joints"]), fit.std["leg_length_at_zero"]
    ]
    assert np.all(np.abs(pack(fit.geometry) - pack(geometry)) < 4 * std + 1e-6)
    assert np.all(np.abs(fit.poses - true_poses) < 4 * np.array(fit.std["poses"]) + 1e-6)
    for view, fitted, true in zip(("left", "right"), fit.cameras.views, cameras.views):
        sigma = fit.std["intrinsics"][view]
        for name, index in (("fx", (0, 0)), ("fy", (1, 1)), ("cx", (0, 2)), ("cy", (1, 2))):
            assert abs(fitted.K[index] - true.K[index]) < 4 * sigma[name], (view, name)
        assert abs(fitted.dist[0] - true.dist[0]) < 4 * sigma["k1"]
    left, true_left = fit.cameras.left, cameras.left
    assert np.all(np.abs(_rotation_error(left.R, true_left.R)) < 4 * np.array(fit.std["left_rotation"]))
    assert np.all(np.abs(left.t - true_left.t) < 4 * np.array(fit.std["left_t"]))
    assert (
        _loop_error(fit.geometry, fit.cameras, truth, true_cameras)
        < 0.1e-3
        < 1e-3
        < _loop_error(NOMINAL, CAMERAS, truth, true_cameras)
    )


@pytest.mark.slow  # the module fixture it shares is a whole simulated run
def test_the_fitted_tolerance_holds_the_leg_lengths_the_fit_predicts(seeded_fit):
    """Every leg length the fitted geometry predicts on fresh poses is within three tolerances
    of the truth's (in the convention): what the tolerance's limits rest on."""
    truth, true_cameras, poses, fit = seeded_fit
    geometry, _, _ = baseframe.express(truth, true_cameras, poses)
    fresh = candidate_poses(NOMINAL, 300, np.random.default_rng(11))
    error = extensions_batch(fit.geometry, fresh) - extensions_batch(geometry, fresh)
    assert 0.0 < fit.geometry.tolerance < 0.3e-3 and np.abs(error).max() < 3 * fit.geometry.tolerance


def _loop_error(geometry, cameras, truth, true_cameras) -> float:
    """Extension RMS (m) a model commands for the poses its cameras measure, over fresh poses."""
    return vision_errors(
        geometry, cameras, truth, true_cameras, candidate_poses(NOMINAL, 60, np.random.default_rng(8), WHERE)
    )[0]


def test_degenerate_data_is_refused_naming_the_parameters():
    truth, true_cameras = _rig(5)
    flat = _poses(5, 30)
    flat[:, 3:] = 0.0  # no rotation: platform and base joints trade
    with pytest.raises(InputError, match=r"degenerate data: condition number .* -?platform_joints\[\d\]"):
        fit_bundle(NOMINAL, CAMERAS, synthetic_bundle_dataset(truth, true_cameras, flat, 5))
    few = synthetic_bundle_dataset(truth, true_cameras, _poses(5, 30)[:10], 5)
    with pytest.raises(InputError, match="too few poses: 10 rows, need at least 12"):
        fit_bundle(NOMINAL, CAMERAS, few)
    with pytest.raises(InputError, match="--intrinsics: unknown zoom"):
        fit_bundle(NOMINAL, CAMERAS, few, BundleSettings(free_intrinsics=("fx", "zoom")))


def test_a_fit_stopped_at_its_evaluation_cap_is_refused():
    """A fit that has not converged when it reaches max_iterations is not a result: a JobError,
    not files that look fitted."""
    truth, true_cameras = _rig(5)
    data = synthetic_bundle_dataset(truth, true_cameras, _poses(5, 30)[:14], 5)
    with pytest.raises(JobError, match="bundle fit failed: not converged in 2 evaluations"):
        fit_bundle(NOMINAL, CAMERAS, data, BundleSettings(holdout=0.0, max_iterations=2))


@pytest.mark.slow
def test_robust_loss_survives_outliers():
    truth, true_cameras = _rig(6)
    data = synthetic_bundle_dataset(truth, true_cameras, _poses(6), 6)
    spoiled = data.image_points.copy()
    bad = [(3, 0, 1), (11, 1, 2), (20, 0, 0), (27, 1, 1)]
    for k, view, marker in bad:
        spoiled[k, view, marker] += (3.0, -2.0)  # a reflection taken for the marker: 3.6 px off
    spoiled_data = BundleData(data.extensions, data.poses, spoiled, "spoiled")
    plain = fit_bundle(NOMINAL, CAMERAS, spoiled_data, BundleSettings(holdout=0.0))
    robust = fit_bundle(NOMINAL, CAMERAS, spoiled_data, BundleSettings(holdout=0.0, robust=True))
    assert {(k + 1, ("left", "right")[v], j + 1) for k, v, j in bad} <= {o[:3] for o in robust.outliers}
    assert len(robust.outliers) <= len(bad) + 2
    error = {
        name: _loop_error(fit.geometry, fit.cameras, truth, true_cameras)
        for name, fit in (("plain", plain), ("robust", robust))
    }
    assert error["robust"] < 0.1e-3 < 0.2e-3 < error["plain"]


def test_the_nominal_rig_is_in_the_convention_exactly():
    geometry, cameras, poses = baseframe.express(NOMINAL, CAMERAS, np.zeros((1, 6)))
    assert np.allclose(geometry.base_joints, NOMINAL.base_joints, atol=1e-12)
    for moved, camera in zip(cameras.views, CAMERAS.views):
        assert np.allclose(moved.R, camera.R, atol=1e-12) and np.allclose(moved.t, camera.t, atol=1e-12)
    assert np.allclose(poses, 0.0, atol=1e-12)


def _moved_scene(geometry, cameras, poses, motion: np.ndarray):
    """The whole scene moved rigidly by motion = (rotation vector rad, translation m):
    X_new = G X_old for base joints, cameras and the platform at every pose."""
    rotation = cv2.Rodrigues(motion[:3])[0]
    shift = motion[3:]
    moved = geometry.with_changes(base_joints=geometry.base_joints @ rotation.T + shift)
    placed = StereoCameras(
        *[
            Camera(c.name, c.K, c.dist, c.R @ rotation.T, c.t - c.R @ rotation.T @ shift, c.image_size)
            for c in cameras.views
        ]
    )
    g = np.eye(4)
    g[:3, :3], g[:3, 3] = rotation, shift
    new_poses = np.array(
        [
            transform_to_pose(g @ pose_to_transform(p, geometry.home_height), geometry.home_height)
            for p in poses
        ]
    )
    return moved, placed, new_poses


_GAUGE_TRUTH = _rig(7)
_GAUGE_POSES = _poses(7, 30)[:12]
_GAUGE_DATA = synthetic_bundle_dataset(*_GAUGE_TRUTH, _GAUGE_POSES, 7)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(motion=st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6))
def test_a_rigid_motion_of_the_scene_changes_no_residual_and_the_convention_undoes_it(motion):
    motion = np.array(motion)
    truth, cameras = _GAUGE_TRUTH
    moved = _moved_scene(truth, cameras, _GAUGE_POSES, motion)

    def parts(geometry, cams, poses):
        data = BundleData(_GAUGE_DATA.extensions, poses, _GAUGE_DATA.image_points, "gauge")
        return BundleProblem(geometry, cams, data, BundleSettings(), FULL).parts(
            np.zeros(6 * len(poses) + 60)
        )

    (images, legs), (moved_images, moved_legs) = parts(truth, cameras, _GAUGE_POSES), parts(*moved)
    assert np.allclose(images, moved_images, atol=1e-6) and np.allclose(legs, moved_legs, atol=1e-12)
    (g0, c0, p0), (g1, c1, p1) = baseframe.express(truth, cameras, _GAUGE_POSES), baseframe.express(*moved)
    assert np.allclose(g0.base_joints, g1.base_joints, atol=1e-9) and np.allclose(p0, p1, atol=1e-9)
    for a, b in zip(c0.views, c1.views):
        assert np.allclose(a.R, b.R, atol=1e-9) and np.allclose(a.t, b.t, atol=1e-9)


def test_the_bundle_design_tells_the_cameras_apart_better_than_random_poses():
    from calibration.bundle import identifiability
    from calibration.poses import image_coverage
    from host.workspace import check_pose

    designed = plan_calibration_poses(NOMINAL, 30, 2, WHERE, design="bundle", cameras=CAMERAS)
    assert all(not check_pose(NOMINAL, pose) and WHERE.accept(pose) for pose in designed)
    random = candidate_poses(NOMINAL, 30, np.random.default_rng(2), WHERE)
    conditions = {}
    for name, poses in (("designed", designed), ("random", random)):
        data = synthetic_bundle_dataset(NOMINAL, CAMERAS, poses, 2)
        problem = BundleProblem(NOMINAL, CAMERAS, data, BundleSettings(), FULL)
        conditions[name] = identifiability(
            problem, problem.jacobian(np.zeros(problem.E.shape[1]))
        ).condition_number
    assert conditions["designed"] < conditions["random"]
    assert min(image_coverage(NOMINAL, CAMERAS, designed)) > min(image_coverage(NOMINAL, CAMERAS, random))


# ------------------------------------------------------------------ the command


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("bundle")
    truth, true_cameras = _rig(9)
    write_dataset(folder / "D.csv", synthetic_bundle_dataset(truth, true_cameras, _poses(9, 30), 9))
    flat = _poses(9, 30)
    flat[:, 3:] = 0.0
    write_dataset(folder / "flat.csv", synthetic_bundle_dataset(truth, true_cameras, flat, 9))
    return folder


def _bundle(
    files: Path,
    data: Path,
    out: Path,
    *extra: str,
    cameras: str = "examples/paper-cameras.yaml",
    nominal: str = "examples/paper-rig.yaml",
):
    return run_module(
        "calibration",
        "bundle",
        "--nominal",
        nominal,
        "--cameras",
        cameras,
        "--data",
        str(data),
        "--out",
        str(out / "rig.yaml"),
        "--out-cameras",
        str(out / "cams.yaml"),
        *extra,
        timeout=300,
    )


@pytest.mark.slow
def test_cli_writes_both_files_and_one_json_object(files, tmp_path):
    result = _bundle(files, files / "D.csv", tmp_path, "--json", "--holdout", "0.15")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["rms_px_after"] < 1.1 * IMAGE_NOISE < 10 * IMAGE_NOISE < summary["rms_px_before"]
    assert summary["rms_holdout_px_after"] < 1.3 * IMAGE_NOISE and summary["parameters"] == 60 + 6 * 30
    assert summary["condition_number"] < 1e5 and summary["holdout_poses"] == 4
    assert "iteration" in result.stderr  # progress
    fitted, cameras = load_geometry(tmp_path / "rig.yaml"), load_cameras(tmp_path / "cams.yaml")
    assert np.allclose(fitted.markers, NOMINAL.markers) and cameras.image_size == CAMERAS.image_size
    assert np.allclose(baseframe.frame_offset(fitted), 0.0, atol=1e-9) and summary["frame"] == "zero-pose"


def _lines(files: Path) -> list[str]:
    return (files / "D.csv").read_text().splitlines()


def _edit_cell(column: str, line: int, value: str):
    def edit(lines):
        header = lines[0].split(",")
        cells = lines[line - 1].split(",")
        cells[header.index(column)] = value
        return lines[: line - 1] + [",".join(cells)] + lines[line:]

    return edit


def _swap_markers(lines):
    header = lines[0].split(",")
    cells = lines[5].split(",")
    for axis in ("u", "v"):
        a, b = header.index(f"m1_left_{axis}"), header.index(f"m2_left_{axis}")
        cells[a], cells[b] = cells[b], cells[a]
    return lines[:5] + [",".join(cells)] + lines[6:]


BAD = [
    (
        "missing image column",
        lambda lines: [",".join(line.split(",")[:-1]) for line in lines],
        (),
        "header: missing column(s) m3_right_v",
    ),
    ("text in an image cell", _edit_cell("m1_left_u", 3, "abc"), (), "line 3: m1_left_u: not a number"),
    ("nan extension", _edit_cell("s2", 4, "nan"), (), "line 4: s2: must be finite"),
    ("half-seen marker", _edit_cell("m2_left_u", 3, "nan"), (), "data row 2: m2_left_u: nan while m2_left_v"),
    ("point outside the image", _edit_cell("m3_right_u", 5, "900.5"), (), "outside the 768x576 image"),
    ("markers swapped", _swap_markers, (), "data row 5: m1_left_u/v:"),
    ("too few poses", lambda lines: lines[:9], (), "too few poses: 8 rows"),
    ("angle beyond a turn", _edit_cell("theta", 3, "7.0"), (), "data row 2: theta"),
    ("no rotation", "flat.csv", (), "degenerate data"),
    ("empty file", lambda lines: [], (), "empty file"),
]
OPTIONS = [
    ("image noise zero", ("--image-noise", "0"), "--image-noise: must be"),
    ("unknown intrinsic", ("--intrinsics", "fx,zoom"), "--intrinsics: unknown zoom"),
    ("hold-out too large", ("--holdout", "0.7"), "--holdout: must be in"),
]


@pytest.mark.parametrize("name, edit, extra, message", BAD, ids=[case[0] for case in BAD])
def test_cli_refuses_bad_data_with_one_line_and_writes_nothing(files, tmp_path, name, edit, extra, message):
    bad = tmp_path / "D.csv"
    lines = (files / edit).read_text().splitlines() if isinstance(edit, str) else edit(_lines(files))
    bad.write_text("\n".join(lines) + "\n")
    kept = tmp_path / "cams.yaml"
    kept.write_text("previous: result\n")
    result = _bundle(files, bad, tmp_path, "--json", *extra)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and str(bad) in result.stderr, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr and result.stdout == ""
    assert not (tmp_path / "rig.yaml").exists() and kept.read_text() == "previous: result\n"


@pytest.mark.parametrize("name, extra, message", OPTIONS, ids=[case[0] for case in OPTIONS])
def test_cli_refuses_bad_options(files, tmp_path, name, extra, message):
    result = _bundle(files, files / "D.csv", tmp_path, *extra)
    assert result.returncode == 2 and message in result.stderr and result.stderr.count("\n") == 1
    assert not (tmp_path / "rig.yaml").exists() and not (tmp_path / "cams.yaml").exists()


def test_cli_refuses_bad_cameras_and_nominal_files(files, tmp_path):
    cameras = tmp_path / "bad-cams.yaml"
    cameras.write_text(
        (ROOT / "examples" / "paper-cameras.yaml")
        .read_text()
        .replace("[1100.0, 0.0, 386.7]", "[-1100.0, 0.0, 386.7]")
    )
    nominal = tmp_path / "bad-rig.yaml"
    nominal.write_text(
        (ROOT / "examples" / "paper-rig.yaml").read_text().replace("home_height: 0.9", "home_height: -1")
    )
    for result, path, field in (
        (_bundle(files, files / "D.csv", tmp_path, cameras=str(cameras)), cameras, "cameras[0].K"),
        (_bundle(files, files / "D.csv", tmp_path, nominal=str(nominal)), nominal, "home_height"),
    ):
        assert result.returncode == 2 and str(path) in result.stderr and field in result.stderr
        assert result.stderr.count("\n") == 1 and not (tmp_path / "rig.yaml").exists()


@pytest.mark.slow
def test_fit_markers_recovers_the_layout_shape():
    truth, true_cameras = _rig(10)
    markers = truth.markers.copy()
    markers[:, :2] += (
        np.array([[1.0, -0.6], [-0.8, 0.9], [0.5, 0.7]]) * 1e-3
    )  # the layout as built, 2.3 mm off
    truth = truth.with_changes(markers=markers)
    data = synthetic_bundle_dataset(truth, true_cameras, _poses(10), 10)

    def sides(layout):
        return np.linalg.norm(layout[:, None] - layout[None], axis=2)[np.triu_indices(len(layout), 1)]

    fixed = fit_bundle(NOMINAL, CAMERAS, data, BundleSettings(holdout=0.0))
    fitted = fit_bundle(NOMINAL, CAMERAS, data, BundleSettings(holdout=0.0, fit_markers=True))
    assert fitted.parameter_counts["markers"] == 3 and fixed.parameter_counts["markers"] == 0
    assert fitted.rms_px_after < 1.02 * IMAGE_NOISE < 1.3 * IMAGE_NOISE < fixed.rms_px_after
    assert (
        np.max(np.abs(sides(fitted.geometry.markers) - sides(markers)))
        < 0.2e-3
        < 1e-3
        < np.max(np.abs(sides(NOMINAL.markers) - sides(markers)))
    )


def test_image_redundancy_is_what_a_linear_fit_leaves_in_the_image_rows():
    from calibration.bundle import image_redundancy

    rng = np.random.default_rng(0)
    jac = rng.normal(size=(30, 5))
    assert image_redundancy(jac, 30) == pytest.approx(25.0)  # n - p when every row is an image row
    # a parameter only one leg row sees takes its degree of freedom from that row, not from the images
    jac = np.zeros((12, 4))
    jac[:10, :3] = rng.normal(size=(10, 3))
    jac[10:, 3] = 1.0, 0.0
    assert image_redundancy(jac, 10) == pytest.approx(7.0)
    # redundancy * sigma^2 is the expected sum of squares of the fitted image residuals
    jac = rng.normal(size=(40, 6))
    jac[30:] *= 30.0  # ten precise rows (legs) take most of the parameters' degrees of freedom
    hat = jac @ np.linalg.pinv(jac)
    trials = [(np.eye(40) - hat) @ rng.normal(size=40) for _ in range(4000)]
    assert np.mean([np.sum(r[:30] ** 2) for r in trials]) == pytest.approx(
        image_redundancy(jac, 30), rel=0.03
    )
