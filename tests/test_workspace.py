"""Workspace checks: which leg and which limit a pose violates; whole trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.processes import REPO
from host.reach import Reach, Reachability
from host.workspace import WorkspaceLimits, check_pose

CAMERAS = REPO / "examples" / "paper-cameras.yaml"
PAPER_CORNER = np.array([0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])


def test_paper_workspace_is_reachable(paper_geometry):
    for sign in (-1, 1):
        assert check_pose(paper_geometry, sign * PAPER_CORNER) == []


def test_too_high_names_the_legs_and_limit(paper_geometry):
    found = check_pose(paper_geometry, [0, 0, 0.35, 0, 0, 0])
    assert {v.limit for v in found} == {"leg_length_max"}
    assert sorted(v.leg for v in found) == [1, 2, 3, 4, 5, 6]
    assert "leg 1 leg_length_max" in str(found[0])


def test_cone_limit(paper_geometry):
    legs_at_home = math.radians(40)  # paper rig legs lean ~30 deg from vertical at home
    found = check_pose(paper_geometry, np.zeros(6), WorkspaceLimits(base_cone=legs_at_home / 2))
    assert found and all(v.limit == "base_cone" for v in found)
    assert check_pose(paper_geometry, np.zeros(6), WorkspaceLimits(base_cone=legs_at_home)) == []


def test_singularity_margin(paper_geometry):
    # A large twist about Z drives the 6-6 hexapod towards its rotational singularity
    # (condition 2.5 at home, 15 at 80 deg); long legs so only the margin can trip.
    long_legs = paper_geometry.with_changes(leg_length_max=2.0)
    found = check_pose(long_legs, [0, 0, 0, 0, 0, math.radians(80)], WorkspaceLimits(max_condition=10))
    assert [v.limit for v in found] == ["condition"]
    assert check_pose(long_legs, [0, 0, 0, 0, 0, math.radians(40)], WorkspaceLimits(max_condition=10)) == []


def test_non_finite_pose(paper_geometry):
    assert check_pose(paper_geometry, [0, 0, math.nan, 0, 0, 0])


def test_trajectory_reports_first_bad_sample(paper_geometry):
    heights = np.linspace(0, 0.4, 41)
    poses = np.zeros((41, 6))
    poses[:, 2] = heights
    model = Reachability(paper_geometry)
    index, found = model.check_path(poses)
    assert 0 < index < 41 and heights[index - 1] <= 0.4
    assert check_pose(paper_geometry, poses[index - 1]) == [] and not found
    assert model.check_path(poses[:index]) is None


@st.composite
def wandering(draw):
    """A random walk of poses that may leave the workspace (legs, cones, near-singular twists)."""
    start = np.array(draw(st.lists(st.floats(-1, 1), min_size=6, max_size=6))) * [
        0.2,
        0.2,
        0.2,
        0.3,
        0.3,
        1.2,
    ]
    steps = np.array(
        draw(st.lists(st.lists(st.floats(-1, 1), min_size=6, max_size=6), min_size=1, max_size=40))
    )
    return start + np.cumsum(steps * [0.03, 0.03, 0.03, 0.05, 0.05, 0.15], axis=0)


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(
    wandering(),
    st.one_of(st.none(), st.floats(0.3, 0.9)),
    st.one_of(st.none(), st.floats(0.3, 0.9)),
    st.floats(2.6, 12.0),
    st.booleans(),
)
def test_vectorised_trajectory_check_finds_the_sample_a_pose_by_pose_check_finds(
    poses, base_cone, platform_cone, max_condition, with_cameras
):
    from harness.processes import PAPER_RIG
    from host.geometry import load_geometry
    from host.vision.cameras import load_cameras

    geometry = load_geometry(PAPER_RIG).with_changes(
        leg_length_max=1.6
    )  # let the cones and the margin bite too
    limits = WorkspaceLimits(
        base_cone=base_cone, platform_cone=platform_cone, max_condition=max_condition, image_margin=10
    )
    model = Reachability(geometry, limits, load_cameras(CAMERAS) if with_cameras else None)
    expected = next(((i, found) for i, pose in enumerate(poses) if not (found := model.check(pose))), None)
    assert model.check_path(poses) == expected
    if not with_cameras:  # without cameras the model is the workspace's check_pose
        assert expected is None or expected[1] == Reach(
            tuple(check_pose(geometry, poses[expected[0]], limits))
        )
