"""The vision correction's size limits from the rig's tolerance (host.loop.correction_limits)
and the geometry file's `tolerance` key."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry, save_geometry
from host.kinematics import extensions, forward_kinematics, leg_directions, rotations
from host.loop.correction import pose_error
from host.loop.correction_limits import (
    DEFAULT_TOLERANCE,
    MARGIN,
    RECOMPUTE_STEP,
    FixedLimits,
    ToleranceLimits,
    largest_correction,
)
from host.packaged import paper_rig
from host.trajectory import PAPER_LIMITS
from stewart_common.errors import InputError

NOMINAL = load_geometry(paper_rig())
TOLERANCE = 0.002
workspace_poses = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(
    lambda u: np.array(u) * PAPER_LIMITS
)
corners = st.lists(st.sampled_from((-1.0, 1.0)), min_size=6, max_size=6).map(np.array)


def corner_rig(pose: np.ndarray, signs: np.ndarray, tolerance: float = TOLERANCE):
    """The rig within ±tolerance whose legs are all as far off as they can be at `pose`, leg i
    longer (sign +1) or shorter (-1): every parameter at a corner of the tolerance box."""
    _, units = leg_directions(NOMINAL, pose[None])
    units = units[0]
    in_platform = units @ rotations(pose[None, 3:])[0]  # row i: (Rᵀu_i)ᵀ
    step = tolerance * signs[:, None]
    return NOMINAL.with_changes(
        base_joints=NOMINAL.base_joints - step * np.sign(units),
        platform_joints=NOMINAL.platform_joints + step * np.sign(in_platform),
        leg_length_at_zero=NOMINAL.leg_length_at_zero - tolerance * signs,
    )


def needed(true, pose: np.ndarray) -> np.ndarray:
    """The correction (6,) the rig `true` needs at `pose`: commanded minus where it lands."""
    reached = forward_kinematics(true, true.leg_length_at_zero + extensions(NOMINAL, pose), guess=pose).pose
    return pose_error(pose, reached)


@settings(max_examples=30, deadline=None)
@given(workspace_poses, corners)
def test_no_corner_of_the_tolerance_box_needs_more_than_the_bound(pose, signs):
    bound = largest_correction(NOMINAL, pose)[0] * TOLERANCE
    correction = needed(corner_rig(pose, signs), pose)
    assert np.linalg.norm(correction[:3]) <= bound[0] * 1.01  # first order: 1 % for 2 mm of 1 m legs
    assert np.linalg.norm(correction[3:]) <= bound[1] * 1.01


@settings(max_examples=10, deadline=None)
@given(workspace_poses)
def test_the_bound_is_reached_by_a_rig_within_the_tolerance(pose):
    """Exact, not merely safe: the worst corner of the leg errors is a rig of the box."""
    bound = largest_correction(NOMINAL, pose)[0] * TOLERANCE
    reached = np.zeros(2)
    for signs in np.array(np.meshgrid(*[(-1.0, 1.0)] * 6)).reshape(6, -1).T:
        correction = needed(corner_rig(pose, signs), pose)
        reached = np.maximum(reached, [np.linalg.norm(correction[:3]), np.linalg.norm(correction[3:])])
    np.testing.assert_allclose(reached, bound, rtol=0.01)


@settings(max_examples=20, deadline=None)
@given(workspace_poses, st.integers(0, 2**32 - 1))
def test_a_rig_anywhere_in_the_box_needs_no_more(pose, seed):
    rng = np.random.default_rng(seed)
    true = NOMINAL.with_changes(
        base_joints=NOMINAL.base_joints + rng.uniform(-TOLERANCE, TOLERANCE, (6, 3)),
        platform_joints=NOMINAL.platform_joints + rng.uniform(-TOLERANCE, TOLERANCE, (6, 3)),
        leg_length_at_zero=NOMINAL.leg_length_at_zero + rng.uniform(-TOLERANCE, TOLERANCE, 6),
    )
    bound = largest_correction(NOMINAL, pose)[0] * TOLERANCE
    correction = needed(true, pose)
    assert np.linalg.norm(correction[:3]) <= bound[0] * 1.01
    assert np.linalg.norm(correction[3:]) <= bound[1] * 1.01


def test_the_limits_are_the_margin_times_the_need_at_the_pose():
    pose = np.array([0.06, -0.04, 0.02, *np.radians([2, -3, 4])])
    limits = ToleranceLimits(NOMINAL.with_changes(tolerance=0.001))
    need = largest_correction(NOMINAL, pose)[0]
    np.testing.assert_allclose(limits.at(pose), need * MARGIN * 0.001)
    assert limits.to_dict()["from"] == "tolerance" and "±1 mm" in limits.describe()


def test_the_limits_follow_the_pose_in_steps():
    limits = ToleranceLimits(NOMINAL)
    at_home = limits.at(np.zeros(6))
    assert limits.at(np.full(6, RECOMPUTE_STEP * 0.9)) == at_home  # not computed again
    tilted = np.array([0, 0, 0, 0.3, 0, 0])
    assert limits.at(tilted) != at_home
    np.testing.assert_allclose(
        limits.at(tilted), largest_correction(NOMINAL, tilted)[0] * MARGIN * DEFAULT_TOLERANCE
    )


def test_a_file_without_a_tolerance_gets_the_default_and_says_so():
    limits = ToleranceLimits(NOMINAL.with_changes(tolerance=None))
    assert NOMINAL.tolerance == 0.002 and limits.tolerance == DEFAULT_TOLERANCE
    assert "the default: the file states none" in limits.describe()
    limits.at(np.zeros(6))
    assert limits.to_dict()["from"] == "default tolerance"


def test_fixed_limits_are_the_same_everywhere():
    limits = FixedLimits(0.01, 0.02)
    assert limits.at(np.zeros(6)) == limits.at(np.full(6, 0.1)) == (0.01, 0.02)
    assert limits.to_dict() == {"translation": 0.01, "rotation": 0.02, "from": "--max-correction"}


def test_the_tolerance_key_is_read_written_and_checked(tmp_path):
    path = tmp_path / "rig.yaml"
    save_geometry(NOMINAL.with_changes(tolerance=0.0005), path)
    assert load_geometry(path).tolerance == 0.0005
    untold = NOMINAL.with_changes(tolerance=None)
    save_geometry(untold, path)
    assert "tolerance" not in path.read_text() and load_geometry(path).tolerance is None
    for bad in ("-0.001", "0", "nan", "a lot"):
        path.write_text(path.read_text() + f"tolerance: {bad}\n")
        with pytest.raises(InputError, match=r"rig.yaml: tolerance: "):
            load_geometry(path)
        save_geometry(untold, path)


def test_a_misspelt_tolerance_key_is_named(tmp_path, capsys):
    path = tmp_path / "rig.yaml"
    save_geometry(NOMINAL.with_changes(tolerance=None), path)
    path.write_text(path.read_text() + "tolerence: 0.001\n")
    assert load_geometry(path).tolerance is None
    assert "tolerence: unknown key, ignored (did you mean 'tolerance'?" in capsys.readouterr().err


def test_the_need_grows_towards_the_singular_edges():
    """Why the limit is taken at the pose: far larger near the legs' limits than at home."""
    home, edge = largest_correction(NOMINAL, np.array([np.zeros(6), [0.5, 0, -0.18, 0.31, -0.63, 0]]))
    assert edge[0] > 5 * home[0] and edge[1] > 5 * home[1]
    assert math.isclose(home[0] * TOLERANCE, 0.0213, rel_tol=0.01)  # the figures of the docstring
    assert math.isclose(home[1] * TOLERANCE, 0.0269, rel_tol=0.01)
