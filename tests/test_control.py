"""The outer loop's control law: SE(3) error, correction, integral convergence, stability
margins, limits."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.commands.where import correction_lines
from host.loop.closed_loop import correction_note
from host.loop.correction import (
    CorrectorSettings,
    PoseCorrector,
    apply_correction,
    pose_error,
)
from host.loop.correction_limits import FixedLimits
from host.loop.margin import gain_margin

small = st.floats(-1.0, 1.0, allow_nan=False)
poses = st.lists(small, min_size=6, max_size=6).map(
    lambda u: np.array(u) * [0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)]
)
corrections = st.lists(small, min_size=6, max_size=6).map(
    lambda u: np.array(u) * [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
)


@given(poses, corrections)
def test_error_of_a_correction_is_the_correction(measured, correction):
    np.testing.assert_allclose(
        pose_error(apply_correction(measured, correction), measured), correction, atol=1e-12
    )


@given(poses)
def test_no_error_at_the_same_pose(pose):
    np.testing.assert_allclose(pose_error(pose, pose), 0.0, atol=1e-12)


def test_rotation_error_is_on_so3_not_euler_differences():
    # Same orientation written two ways near gimbal lock: Euler angles differ by pi, error is 0.
    a = np.array([0, 0, 0, math.pi / 4, math.pi / 2 - 1e-9, 0.0])
    from host.kinematics import euler_from_rotation, rotation

    b = np.array([0, 0, 0, *euler_from_rotation(rotation(*a[3:]))])
    np.testing.assert_allclose(pose_error(a, b), 0.0, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(poses, corrections, st.integers(0, 12), st.sampled_from(("constant", "affine")))
def test_correction_cancels_a_static_rig_error_whatever_the_delay(desired, rig_error, delay, model):
    """A rig that lands `rig_error` short of every command, seen by a camera `delay` frames
    late (each measurement pairs the pose reached then with the command in effect then): the
    loop learns to add the error, monotonically, for any delay (errors up to 5 mm / 5 mrad
    per axis)."""
    rig_error = rig_error / 2
    corrector = PoseCorrector(CorrectorSettings(gain=0.5, model=model))
    history, remaining = [], []
    for _ in range(60 + delay):
        command = corrector.command(desired, period=1.0)  # the rate limit is tested below
        history.append((command, apply_correction(command, -rig_error), desired))
        if len(history) > delay:
            corrector.update(*history[-1 - delay])
        remaining.append(
            np.linalg.norm(pose_error(desired, apply_correction(corrector.command(desired, 0.0), -rig_error)))
        )
    assert remaining[-1] < 1e-6
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(remaining))  # no overshoot, no ringing


def _final_error(gain: float, delay: int, delay_aware: bool, steps: int = 300) -> float:
    """|error| (m, rad together) left after `steps` frames on a static rig seen `delay` frames
    late; the plain integral pairs each measurement with the correction applied now."""
    desired, rig_error = np.zeros(6), np.array([0.002, -0.001, 0.001, 0.001, -0.002, 0.001])
    corrector = PoseCorrector(CorrectorSettings(gain=gain, model="constant"), FixedLimits(0.01, 0.01))
    history = []
    for _ in range(steps + delay):
        command = corrector.command(desired, period=1.0)
        history.append((command, apply_correction(command, -rig_error), desired))
        if len(history) > delay:
            then, measured, wanted = history[-1 - delay]
            corrector.update(
                then if delay_aware else apply_correction(wanted, corrector.applied), measured, wanted
            )
    return float(
        np.linalg.norm(pose_error(desired, apply_correction(corrector.command(desired, 0.0), -rig_error)))
    )


@pytest.mark.parametrize("delay", [2, 3, 6])
def test_the_plain_integral_is_stable_only_within_the_models_margin_the_delay_aware_at_any_gain(delay):
    """host.loop.margin's model against the corrector itself: the plain integral converges at
    0.8x the model's margin and runs away to the correction's cap at 1.2x; the delay-aware
    correction converges at the largest gain it allows."""
    margin = gain_margin(delay, delay_aware=False)
    assert _final_error(0.8 * margin, delay, delay_aware=False) < 1e-4
    assert _final_error(1.2 * margin, delay, delay_aware=False) > 5e-3
    assert _final_error(1.0, delay, delay_aware=True) < 1e-9


def _rig(pose):
    """A rig whose error grows along x: 1 mm at home, 2 mm further per 100 mm of x."""
    return np.array([0.001 + 0.02 * pose[0], 0.0, 0.0005, 0.0, 0.0, 0.0])


def test_an_affine_map_follows_an_error_that_changes_along_the_path_a_constant_one_lags():
    """The platform moves along x at 31 mm/s and is measured 100 ms late at 50 Hz: the error
    left at the end is the affine map's fit error, against the constant correction's lag."""
    left = {}
    for model in ("constant", "affine"):
        corrector = PoseCorrector(CorrectorSettings(model=model))
        history = []
        for k in range(500):
            desired = np.array([0.031 * k * 0.02 - 0.15, 0, 0, 0, 0, 0])
            command = corrector.command(desired, period=0.02)
            history.append((command, apply_correction(command, -_rig(desired)), desired))
            if len(history) > 5:
                corrector.update(*history[-6])
        reached = apply_correction(corrector.command(desired, 0.02), -_rig(desired))
        left[model] = np.linalg.norm(pose_error(desired, reached)[:3])
    assert left["affine"] < 5e-6 < 0.3 * left["constant"]


def test_outliers_are_rejected_against_the_model_and_at_first_against_the_size_limit():
    corrector = PoseCorrector(CorrectorSettings(gain=1.0, outlier_translation=0.015), FixedLimits(0.01, 0.01))
    # before any sample: 10 mm of limit + 15 mm of gate; 50 mm off the command is a bad measurement
    assert not corrector.update(np.zeros(6), [0.05, 0, 0, 0, 0, 0])
    assert corrector.rejected == 1 and np.all(corrector.correction == 0)
    assert "50 mm / 0 mrad from no correction" in corrector.last_rejection
    assert corrector.update(np.zeros(6), [-0.005, 0, 0, 0, 0, 0])
    assert corrector.correction[0] == pytest.approx(0.005)
    assert not corrector.update(np.zeros(6), [-0.025, 0, 0, 0, 0, 0])  # 20 mm from the model
    assert "20 mm / 0 mrad from the model's prediction, gate 15 mm" in corrector.last_rejection


def test_a_rig_that_needs_more_than_the_outlier_gate_is_corrected_from_its_first_measurement():
    """Issue 25: the gate once compared the first measurement with no correction at all, so a
    rig needing more than 15 mm / 20 mrad rejected every measurement."""
    corrector = PoseCorrector(CorrectorSettings(gain=1.0), FixedLimits(0.05, 0.05))
    assert corrector.update(np.zeros(6), [-0.03, 0, 0, -0.04, 0, 0])
    assert corrector.update(np.zeros(6), [-0.03, 0, 0, -0.04, 0, 0])
    assert corrector.rejected == 0 and corrector.correction[[0, 3]] == pytest.approx([0.03, 0.04])


def test_applied_correction_moves_within_the_rate_and_acceleration_limits_without_overshoot():
    settings = CorrectorSettings(gain=1.0, max_rate_translation=0.02, max_acceleration_translation=0.1)
    corrector = PoseCorrector(settings)
    corrector.update(np.zeros(6), [-0.006, 0, 0, 0, 0, 0])
    path, speeds = [], []
    for _ in range(200):
        corrector.command(np.zeros(6), 0.005)
        path.append(corrector.applied[0])
        speeds.append(corrector.velocity[0])
    speeds = np.array(speeds)
    assert corrector.applied[0] == pytest.approx(0.006, abs=1e-12)
    assert max(path) <= 0.006 + 1e-6  # no overshoot beyond a micrometre
    assert speeds.max() == pytest.approx(0.02)  # 6 mm is far enough to cruise at the rate limit
    assert np.abs(np.diff(np.concatenate(([0.0], speeds)))).max() <= 0.1 * 0.005 + 1e-15
    # the minimum time: ramp up 0.2 s, cruise 0.1 s, ramp down 0.2 s
    assert 0.49 <= (np.argmax(np.abs(np.array(path) - 0.006) < 1e-6) + 1) * 0.005 <= 0.55
    assert not corrector.state().converging


def test_a_correction_cut_to_its_size_limit_says_so_and_what_it_leaves():
    corrector = PoseCorrector(CorrectorSettings(gain=1.0), FixedLimits(0.004, 0.05))
    for _ in range(10):
        corrector.update(np.zeros(6), [-0.009, 0, 0, 0, -0.002, 0])
    for _ in range(400):
        corrector.command(np.zeros(6), 0.005)
    assert corrector.magnitude()[0] == pytest.approx(0.004)
    state = corrector.state()
    assert state.limited_translation and not state.limited_rotation and not state.converging
    np.testing.assert_allclose(state.residual, [0.005, 0, 0, 0, 0, 0], atol=1e-9)
    assert state.to_dict()["residual"]["x"] == pytest.approx(0.005)
    assert state.limited_parts() == "translation"
    # the status line and `where` say it per axis, the part limited only on the status line
    assert correction_note(state) == "correction LIMITED (translation): 5 mm (x +5 y +0 z +0) left"
    assert correction_lines({**state.to_dict(), "limits": {}}) == [
        "correction LIMITED (translation): 5 mm (x +5 y +0 z +0) / 0 mrad (x +0 y +0 z +0) left uncorrected"
    ]


def test_a_correction_held_back_by_its_rate_limit_is_converging():
    corrector = PoseCorrector(CorrectorSettings(gain=1.0))
    corrector.update(np.zeros(6), [0, 0, 0, -0.03, 0, 0])
    corrector.command(np.zeros(6), 0.005)
    state = corrector.state()
    assert state.converging and not state.limited and state.residual[3] > 0.029
