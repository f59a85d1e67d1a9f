"""Kinematics: rotations, IK (single and batched), Jacobian, FK by Newton-Raphson."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import geometry_from_dict, six_six_layout
from host.kinematics import (
    KinematicsError,
    euler_from_rotation,
    extensions,
    forward_kinematics,
    jacobian,
    leg_lengths,
    leg_lengths_batch,
    pose_to_transform,
    rotation,
    rotations,
    transform_to_pose,
    twist_jacobian,
    twist_jacobians,
)
from host.workspace import check_pose

MARKERS = [[0.40, 0.0, 0.0], [-0.15, 0.35, 0.0], [-0.25, -0.28, 0.0]]
LIMITS = np.array([0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])

angles = st.floats(-math.pi, math.pi, allow_nan=False)
not_locked = st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3, allow_nan=False)
unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def geometries(draw):
    """Random 6-6 hexapods around the paper's size, joints then jittered off the ideal rings."""
    base_r = draw(st.floats(0.5, 1.2))
    geometry = six_six_layout(
        base_radius=base_r,
        platform_radius=draw(st.floats(0.3, 0.9)) * base_r,
        base_pair_angle=math.radians(draw(st.floats(8, 40))),
        platform_pair_angle=math.radians(draw(st.floats(8, 40))),
        home_height=draw(st.floats(0.6, 1.2)),
        leg_length_min=0.3,
        leg_length_max=3.0,
        markers=MARKERS,
        marker_radius=0.1,
    )
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    data = geometry.to_dict()
    data["base_joints"] = geometry.base_joints + rng.normal(0, 0.01, (6, 3))
    data["platform_joints"] = geometry.platform_joints + rng.normal(0, 0.01, (6, 3))
    data["leg_length_at_zero"] = None
    return geometry_from_dict(data)


poses = st.lists(unit, min_size=6, max_size=6).map(lambda u: np.array(u) * LIMITS)


def reference_rotation(alpha, beta, theta):
    """Rz @ Ry @ Rx built from the elementary rotations, to check eq. (5) as typed."""
    rx = np.array([[1, 0, 0], [0, math.cos(alpha), -math.sin(alpha)], [0, math.sin(alpha), math.cos(alpha)]])
    ry = np.array([[math.cos(beta), 0, math.sin(beta)], [0, 1, 0], [-math.sin(beta), 0, math.cos(beta)]])
    rz = np.array([[math.cos(theta), -math.sin(theta), 0], [math.sin(theta), math.cos(theta), 0], [0, 0, 1]])
    return rz @ ry @ rx


@given(angles, not_locked, angles)
def test_rotation_is_rz_ry_rx_and_euler_round_trips(alpha, beta, theta):
    matrix = rotation(alpha, beta, theta)
    np.testing.assert_allclose(matrix, reference_rotation(alpha, beta, theta), atol=1e-14)
    np.testing.assert_allclose(matrix @ matrix.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(euler_from_rotation(matrix), (alpha, beta, theta), atol=1e-9)


@given(angles, st.sampled_from([-math.pi / 2, math.pi / 2]), angles)
def test_euler_at_gimbal_lock_gives_an_equivalent_rotation(alpha, beta, theta):
    matrix = rotation(alpha, beta, theta)
    recovered = euler_from_rotation(matrix)
    assert recovered[2] == 0.0
    np.testing.assert_allclose(rotation(*recovered), matrix, atol=1e-12)


@given(st.lists(angles, min_size=3, max_size=3), st.integers(1, 5))
def test_batched_rotations_equal_single(angle_list, count):
    batch = np.tile(angle_list, (count, 1))
    np.testing.assert_allclose(
        rotations(batch), np.broadcast_to(rotation(*angle_list), (count, 3, 3)), atol=1e-15
    )


@given(poses, st.floats(0.5, 1.5))
def test_pose_transform_round_trip(pose, home_height):
    np.testing.assert_allclose(
        transform_to_pose(pose_to_transform(pose, home_height), home_height), pose, atol=1e-12
    )


def test_home_pose_gives_leg_length_at_zero(paper_geometry):
    np.testing.assert_allclose(
        leg_lengths(paper_geometry, np.zeros(6)), paper_geometry.leg_length_at_zero, atol=1e-15
    )
    np.testing.assert_allclose(extensions(paper_geometry, np.zeros(6)), 0.0, atol=1e-15)


def test_leg_length_matches_eq7_by_hand(paper_geometry):
    pose = np.array([0.05, -0.02, 0.03, 0.02, -0.03, 0.1])
    r = reference_rotation(*pose[3:])
    for i in range(6):
        vector = (
            r @ paper_geometry.platform_joints[i]
            + pose[:3]
            + [0, 0, paper_geometry.home_height]
            - paper_geometry.base_joints[i]
        )
        assert leg_lengths(paper_geometry, pose)[i] == pytest.approx(np.linalg.norm(vector), abs=1e-14)


@settings(max_examples=100, deadline=None)
@given(geometries(), st.lists(unit, min_size=3, max_size=3), angles, angles, angles)
def test_ik_equals_eq7_on_random_poses(geometry, position, alpha, beta, theta):
    # any orientation and up to 0.3 m off home, reachable or not: the formula holds everywhere
    pose = np.array([*(np.array(position) * 0.3), alpha, beta, theta])
    vectors = (
        geometry.platform_joints @ reference_rotation(alpha, beta, theta).T
        + pose[:3]
        + [0, 0, geometry.home_height]
        - geometry.base_joints
    )
    expected = np.sqrt(np.sum(vectors**2, axis=1))
    np.testing.assert_allclose(leg_lengths(geometry, pose), expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(leg_lengths(geometry, list(pose)), expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(leg_lengths_batch(geometry, pose[None, :])[0], expected, rtol=0, atol=1e-14)


def test_ik_follows_a_changed_geometry(paper_geometry):
    # the per-geometry float rows are computed once per Geometry: a changed copy gets its own
    leg_lengths(paper_geometry, np.zeros(6))
    higher = paper_geometry.with_changes(home_height=paper_geometry.home_height + 0.1)
    expected = np.linalg.norm(
        higher.platform_joints + [0, 0, higher.home_height] - higher.base_joints, axis=1
    )
    np.testing.assert_allclose(leg_lengths(higher, np.zeros(6)), expected, atol=1e-15)
    assert not np.allclose(leg_lengths(higher, np.zeros(6)), leg_lengths(paper_geometry, np.zeros(6)))


@settings(max_examples=50, deadline=None)
@given(geometries(), st.lists(poses, min_size=1, max_size=20))
def test_batched_ik_equals_single(geometry, pose_list):
    batch = np.array(pose_list)
    expected = np.array([leg_lengths(geometry, p) for p in batch])
    np.testing.assert_allclose(leg_lengths_batch(geometry, batch), expected, atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(geometries(), poses)
def test_jacobian_equals_finite_differences(geometry, pose):
    step = 1e-6
    numeric = np.empty((6, 6))
    for k in range(6):
        delta = np.zeros(6)
        delta[k] = step
        numeric[:, k] = (leg_lengths(geometry, pose + delta) - leg_lengths(geometry, pose - delta)) / (
            2 * step
        )
    np.testing.assert_allclose(jacobian(geometry, pose), numeric, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(geometries(), poses)
def test_fk_inverts_ik_from_home(geometry, pose):
    if check_pose(geometry, pose):
        return  # outside this random rig's workspace: nothing to invert
    solution = forward_kinematics(geometry, leg_lengths(geometry, pose))
    assert solution.residual <= 1e-12
    np.testing.assert_allclose(solution.pose, pose, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(poses, st.lists(st.floats(-1, 1), min_size=6, max_size=6))
def test_fk_warm_start_from_neighbour_converges_in_few_iterations(pose, nudge):
    from harness.processes import PAPER_RIG
    from host.geometry import load_geometry

    geometry = load_geometry(PAPER_RIG)
    neighbour = pose + np.array(nudge) * [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]  # 1 mm / 1 mrad away
    solution = forward_kinematics(geometry, leg_lengths(geometry, pose), guess=neighbour)
    assert solution.iterations <= 3  # the Newton step's quadratic convergence: 1e-3 -> 1e-6 -> 1e-12
    np.testing.assert_allclose(solution.pose, pose, atol=1e-10)


def _spin(w):
    """exp([w]x): the rotation by rotation vector w (Rodrigues)."""
    angle = np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if angle == 0:
        return np.eye(3)
    return np.eye(3) + k * (np.sin(angle) / angle) + k @ k * ((1 - np.cos(angle)) / angle**2)


@settings(max_examples=60, deadline=None)
@given(geometries(), st.lists(poses, min_size=1, max_size=4), st.lists(unit, min_size=6, max_size=6))
def test_twist_jacobian_is_the_derivative_along_a_rigid_motion(geometry, pose_list, direction):
    # translate by h*v and rotate by exp(h*[w]) about the platform origin, base axes; each row of
    # the batch on its own pose, and the one-pose function the same
    step, twist = 1e-6, np.array(direction)
    batch = twist_jacobians(geometry, np.array(pose_list))
    for pose, matrix in zip(pose_list, batch):
        spun = _spin(twist[3:] * step) @ rotation(*pose[3:])
        moved = np.concatenate((pose[:3] + twist[:3] * step, euler_from_rotation(spun)))
        numeric = (leg_lengths(geometry, moved) - leg_lengths(geometry, pose)) / step
        np.testing.assert_allclose(matrix @ twist, numeric, atol=1e-5)
        np.testing.assert_allclose(twist_jacobian(geometry, pose), matrix, atol=1e-15)


def test_fk_refuses_a_non_finite_guess(paper_geometry):
    with pytest.raises(KinematicsError, match="guess of six finite numbers"):
        forward_kinematics(
            paper_geometry, leg_lengths(paper_geometry, np.zeros(6)), [0, 0, math.nan, 0, 0, 0]
        )


def test_fk_fails_clearly_on_unreachable_lengths(paper_geometry):
    with pytest.raises(KinematicsError, match=r"did not converge|singular"):
        forward_kinematics(paper_geometry, [0.1, 5.0, 0.1, 5.0, 0.1, 5.0])


def test_fk_rejects_non_positive_lengths(paper_geometry):
    with pytest.raises(KinematicsError, match="six positive"):
        forward_kinematics(paper_geometry, [1, 1, 1, 1, 1, -1])
