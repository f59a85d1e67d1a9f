"""Reachability: which limit a pose breaks and by how much; travel along an axis to the first limit."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from harness.processes import REPO
from host.frames import Frames, frames_to_home, home_to_frames, pivot_in_base
from host.reach import limits, reachable, view_violations
from host.vision.cameras import load_cameras
from host.vision.eccentricity import marker_outlines
from host.workspace import WorkspaceLimits
from stewart_common.errors import InputError

CAMERAS = load_cameras(REPO / "examples" / "paper-cameras.yaml")


def test_home_is_reachable_and_too_high_says_by_how_much(paper_geometry):
    assert reachable(paper_geometry, np.zeros(6), WorkspaceLimits(image_margin=24), CAMERAS)
    high = reachable(paper_geometry, [0, 0, 0.35, 0, 0, 0])
    assert not high and {v.limit for v in high.violations} == {"leg_length_max"}
    lengths = np.linalg.norm(
        paper_geometry.platform_joints
        + [0, 0, paper_geometry.home_height + 0.35]
        - paper_geometry.base_joints,
        axis=1,
    )
    for violation in high.violations:
        assert violation.excess == pytest.approx(
            lengths[violation.leg - 1] - paper_geometry.leg_length_max, abs=1e-12
        )
    low = reachable(paper_geometry, [0, 0, -0.4, 0, 0, 0]).violations[0]
    assert low.limit == "leg_length_min" and low.excess > 0


def test_singularity_margin_by_how_much(paper_geometry):
    long_legs = paper_geometry.with_changes(leg_length_max=2.0)
    found = reachable(long_legs, [0, 0, 0, 0, 0, math.radians(80)], WorkspaceLimits(max_condition=10))
    assert [v.limit for v in found.violations] == ["condition"]
    assert found.violations[0].excess == pytest.approx(found.violations[0].value - 10)


def test_a_marker_leaving_the_view_names_marker_camera_and_pixels(paper_geometry):
    margin, pose = 24.0, np.array([-0.38, 0, 0, 0, 0, 0])  # 0.38 m aside: leg lengths still fine
    far = reachable(paper_geometry, pose, WorkspaceLimits(image_margin=margin), CAMERAS)
    assert far.violations and {v.limit for v in far.violations} == {"image_margin"}
    worst = max(far.violations, key=lambda v: v.excess)
    assert worst.excess > 0 and worst.value == pytest.approx(margin - worst.excess)
    # that marker's rim, projected here with the same lens model, comes that close to the edge
    camera = CAMERAS.left if worst.camera == "left" else CAMERAS.right
    _, outlines, _ = marker_outlines(paper_geometry, pose, 256)
    pixels = camera.project(outlines[worst.marker - 1])
    width, height = CAMERAS.image_size
    nearest = np.min(np.minimum(pixels, [width - 1, height - 1] - pixels))
    assert worst.value == pytest.approx(nearest, abs=0.5)  # 16 rim points against 256
    assert f"marker {worst.marker} in camera {worst.camera}" in str(far)


def test_a_marker_turned_away_from_a_camera(paper_geometry):
    flipped = view_violations(paper_geometry, np.array([0, 0, 0, math.pi, 0, 0]), CAMERAS)
    assert flipped and {v.limit for v in flipped} == {"marker_facing"}


def test_answers_are_strict_json(paper_geometry):
    flipped = reachable(paper_geometry, [0, 0, 0, math.pi, 0, 0], cameras=CAMERAS)
    data = json.loads(json.dumps(flipped.to_dict(), allow_nan=False))
    assert data["reachable"] is False and data["violations"][0]["limit"]
    travel = json.loads(json.dumps(limits(paper_geometry, "z", np.zeros(6)).to_dict(), allow_nan=False))
    assert travel["axis"] == "z" and travel["positive"]["stop"]["limit"] == "leg_length_max"
    assert travel["high"] == pytest.approx(travel["positive"]["distance"])


def test_z_travel_matches_the_leg_lengths_by_hand(paper_geometry):
    g = paper_geometry
    found = limits(g, "z", np.zeros(6))
    horizontal = np.linalg.norm((g.platform_joints - g.base_joints)[:, :2], axis=1)
    high = np.min(np.sqrt(g.leg_length_max**2 - horizontal**2)) - g.home_height
    low = np.max(np.sqrt(g.leg_length_min**2 - horizontal**2)) - g.home_height
    assert found.high == pytest.approx(high, abs=1e-6) and found.low == pytest.approx(low, abs=1e-6)
    assert found.positive.stop.limit == "leg_length_max" and found.negative.stop.limit == "leg_length_min"


def test_travel_ends_at_the_last_reachable_pose(paper_geometry):
    start = np.array([0.02, -0.01, 0.01, 0.01, 0, 0.02])
    axis_limits = limits(paper_geometry, "theta", start, WorkspaceLimits(image_margin=24), CAMERAS)
    for end, sign in ((axis_limits.high, 1), (axis_limits.low, -1)):
        pose = start.copy()
        pose[5] = end
        assert reachable(paper_geometry, pose, WorkspaceLimits(image_margin=24), CAMERAS)
        pose[5] += sign * 2e-6
        assert not reachable(paper_geometry, pose, WorkspaceLimits(image_margin=24), CAMERAS)


def test_travel_about_a_pivot_keeps_the_pivot_in_place(paper_geometry):
    frames = Frames(pivot=(0.0, 0.0, 0.2))
    axis_limits = limits(paper_geometry, "beta", np.zeros(6), frames=frames)
    assert axis_limits.positive.stop is not None
    at_limit = frames_to_home([0, 0, 0, 0, axis_limits.high, 0], frames, paper_geometry.home_height)
    np.testing.assert_allclose(
        pivot_in_base(at_limit, frames, paper_geometry.home_height),
        pivot_in_base(np.zeros(6), frames, paper_geometry.home_height),
        atol=1e-12,
    )
    # the pivot matters: tilting about the platform origin, the legs stop it elsewhere
    assert axis_limits.high != pytest.approx(limits(paper_geometry, "beta", np.zeros(6)).high, abs=1e-4)
    np.testing.assert_allclose(
        home_to_frames(at_limit, frames, paper_geometry.home_height)[4], axis_limits.high
    )


def test_unreachable_start_has_no_travel(paper_geometry):
    found = limits(paper_geometry, 2, [0, 0, 0.35, 0, 0, 0])
    assert found.positive.distance == found.negative.distance == 0.0
    assert found.positive.stop.limit == "leg_length_max"


def test_max_travel_without_a_limit(paper_geometry):
    found = limits(paper_geometry, "x", np.zeros(6), max_travel=0.01)
    assert found.positive.distance == 0.01 and found.positive.stop is None


@pytest.mark.parametrize(
    "axis, message", [("w", "axis: expected one of x, y, z"), (6, "axis"), (True, "axis")]
)
def test_bad_axis_is_one_line(paper_geometry, axis, message):
    with pytest.raises(InputError, match=message):
        limits(paper_geometry, axis, np.zeros(6))
