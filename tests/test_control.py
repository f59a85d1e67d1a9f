"""The outer loop's control law: SE(3) error, correction, integral convergence, limits."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from host.loop.correction import (
    CorrectorSettings,
    PoseCorrector,
    apply_correction,
    pose_error,
)

small = st.floats(-1.0, 1.0, allow_nan=False)
poses = st.lists(small, min_size=6, max_size=6).map(
    lambda u: np.array(u) * [0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])
corrections = st.lists(small, min_size=6, max_size=6).map(lambda u: np.array(u) * [0.01, 0.01, 0.01, 0.01, 0.01, 0.01])


@given(poses, corrections)
def test_error_of_a_correction_is_the_correction(measured, correction):
    np.testing.assert_allclose(pose_error(apply_correction(measured, correction), measured), correction, atol=1e-12)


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
@given(poses, corrections, st.integers(0, 12))
def test_correction_cancels_a_static_rig_error_whatever_the_delay(desired, rig_error, delay):
    """A rig that lands `rig_error` short of every command, seen by a camera `delay` frames
    late (each measurement pairs the pose reached then with the command in effect then): the
    loop learns to add the error, monotonically, for any delay (errors up to 5 mm / 5 mrad
    per axis, inside the correction's 10 mm / 10 mrad cap)."""
    rig_error = rig_error / 2
    corrector = PoseCorrector(CorrectorSettings(gain=0.5))
    history = []
    remaining = []
    for _ in range(60 + delay):
        command = corrector.command(desired)
        history.append((command, apply_correction(command, -rig_error)))
        if len(history) > delay:
            corrector.update(*history[-1 - delay])
        remaining.append(np.linalg.norm(pose_error(desired, apply_correction(corrector.command(desired), -rig_error))))
        corrector.slew(1.0)  # the applied correction follows at once (its rate limit is tested below)
    assert remaining[-1] < 1e-6
    assert all(b <= a + 1e-12 for a, b in zip(remaining, remaining[1:]))  # no overshoot, no ringing


def test_outliers_are_rejected_and_steps_limited():
    s = CorrectorSettings(gain=1.0, max_step_translation=0.001, outlier_translation=0.015)
    corrector = PoseCorrector(s)
    assert not corrector.update(np.zeros(6), [0.05, 0, 0, 0, 0, 0])  # 50 mm off the command: a bad measurement
    assert corrector.rejected == 1 and np.all(corrector.correction == 0)
    assert corrector.update(np.zeros(6), [-0.005, 0, 0, 0, 0, 0])
    assert corrector.correction[0] == np.float64(0.001)  # 5 mm error, 1 mm step at most


def test_applied_correction_slews_at_the_rate_limit():
    corrector = PoseCorrector(CorrectorSettings(gain=1.0, max_rate_translation=0.02))
    corrector.update(np.zeros(6), [-0.002, 0, 0, 0, 0, 0])
    corrector.slew(0.005)
    assert corrector.applied[0] == np.float64(0.0001)  # 20 mm/s for 5 ms
    for _ in range(30):
        corrector.slew(0.005)
    assert corrector.applied[0] == np.float64(0.002)


def test_correction_size_is_capped():
    s = CorrectorSettings(gain=1.0, max_translation=0.004, max_step_translation=0.01)
    corrector = PoseCorrector(s)
    for _ in range(10):
        corrector.update(np.zeros(6), [-0.009, 0, 0, 0, 0, 0])
    assert corrector.magnitude()[0] == np.float64(0.004)
