"""Marker identity from the layout and robustness of the pipeline to arbitrary images."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry
from host.kinematics import platform_points_in_base
from host.vision.cameras import load_cameras
from host.vision.meter import PoseMeter, VisionError
from host.vision.stereo import MarkerAmbiguity, candidate_pairs, identify

ROOT = Path(__file__).resolve().parents[1]
FOUR = load_geometry(ROOT / "examples" / "four-marker-rig.yaml")
SYMMETRIC = load_geometry(ROOT / "examples" / "symmetric-rig.yaml")
CAMERAS = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
POSE = np.array([0.03, -0.1, 0.02, 0.04, 0.01, -0.15])


def _views(points):
    return [camera.undistort(camera.project(points)) for camera in CAMERAS.views]


@pytest.mark.slow
@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.permutations(range(4)), st.permutations(range(4)), st.integers(-1, 3), st.integers(0, 3))
def test_identity_survives_shuffling_a_missing_marker_and_extra_points(
    order_left, order_right, missing, extra
):
    markers = platform_points_in_base(FOUR, POSE, FOUR.markers)
    rng = np.random.default_rng(extra)
    clutter = markers.mean(axis=0) + rng.uniform(-0.5, 0.5, (extra, 3)) * [1, 1, 0.1]
    left_points = np.vstack([markers[list(order_left)], clutter])
    right_points = np.vstack([markers[list(order_right)], clutter[::-1]])
    if missing >= 0:  # hidden in the right view
        right_points = np.delete(right_points, list(order_right).index(missing), axis=0)
    left, right = _views(left_points)[0], _views(right_points)[1]
    assignment = identify(FOUR.markers, *candidate_pairs(CAMERAS, left, right))
    assert assignment is not None
    for k in range(4):
        if k == missing:
            assert assignment.right[k] == -1 and np.all(np.isnan(assignment.points[k]))
            continue
        assert assignment.left[k] == list(order_left).index(k)
        np.testing.assert_allclose(assignment.points[k], markers[k], atol=1e-9)


def test_no_identity_for_points_off_the_layout():
    markers = platform_points_in_base(FOUR, POSE, FOUR.markers)
    stretched = markers.mean(axis=0) + 1.1 * (markers - markers.mean(axis=0))
    assert identify(FOUR.markers, *candidate_pairs(CAMERAS, *_views(stretched))) is None


POSES = st.tuples(*[st.floats(-0.1, 0.1)] * 3, *[st.floats(-0.08, 0.08)] * 2, st.floats(-0.5, 0.5)).map(
    np.array
)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(POSES, st.permutations(range(3)), st.permutations(range(3)), st.floats(-0.4, 0.4), st.integers(0, 2))
def test_a_symmetric_layout_is_named_from_a_prior_within_its_reach(
    pose, order_left, order_right, prior_turn, extra
):
    """Three markers 120 degrees apart: any naming fits the distances; a prior up to 0.4 rad
    (23 degrees) off about the platform's normal, and 20 mm off in place, names them right,
    whatever order the blobs come in and with clutter about."""
    markers = platform_points_in_base(SYMMETRIC, pose, SYMMETRIC.markers)
    clutter = markers.mean(axis=0) + np.random.default_rng(extra).uniform(-0.5, 0.5, (extra, 3)) * [1, 1, 0.1]
    left = _views(np.vstack([markers[list(order_left)], clutter]))[0]
    right = _views(np.vstack([markers[list(order_right)], clutter[::-1]]))[1]
    guess = pose + np.array([0.02, -0.01, 0.0, 0.0, 0.0, prior_turn])
    prior = platform_points_in_base(SYMMETRIC, guess, SYMMETRIC.markers)
    assignment = identify(SYMMETRIC.markers, *candidate_pairs(CAMERAS, left, right), prior)
    assert assignment is not None
    for k in range(3):
        assert assignment.left[k] == list(order_left).index(k) and assignment.right[k] == list(
            order_right
        ).index(k)
        np.testing.assert_allclose(assignment.points[k], markers[k], atol=1e-9)


def test_a_symmetric_layout_without_a_deciding_prior_is_refused():
    markers = platform_points_in_base(SYMMETRIC, POSE, SYMMETRIC.markers)
    candidates = candidate_pairs(CAMERAS, *_views(markers))
    with pytest.raises(MarkerAmbiguity, match="no prior pose"):
        identify(SYMMETRIC.markers, *candidates)
    halfway = platform_points_in_base(SYMMETRIC, POSE + [0, 0, 0, 0, 0, np.radians(60)], SYMMETRIC.markers)
    with pytest.raises(MarkerAmbiguity, match="cannot tell which marker is which"):
        identify(SYMMETRIC.markers, *candidates, halfway)


def test_a_scalene_layout_ignores_even_a_wrong_prior():
    markers = platform_points_in_base(FOUR, POSE, FOUR.markers)
    wrong = platform_points_in_base(FOUR, POSE + [0.2, 0, 0, 0, 0, 2.0], FOUR.markers)
    assignment = identify(FOUR.markers, *candidate_pairs(CAMERAS, *_views(markers)), wrong)
    np.testing.assert_allclose(assignment.points, markers, atol=1e-9)


BLOBS = st.lists(
    st.tuples(st.integers(0, 767), st.integers(0, 575), st.integers(1, 60), st.integers(60, 255)), max_size=8
)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(BLOBS, BLOBS, st.integers(0, 80))
def test_arbitrary_images_give_a_pose_or_a_vision_error(blobs_left, blobs_right, background):
    images = []
    for blobs in (blobs_left, blobs_right):
        image = np.full((576, 768), background, np.uint8)
        for x, y, r, level in blobs:
            cv2.ellipse(image, (x, y), (r, max(1, r // 2)), 30, 0, 360, level, -1)
        images.append(image)
    meter = PoseMeter(FOUR, CAMERAS)
    for _ in range(2):  # full frame, then (if it found a pose) tracking
        try:
            result = meter.measure(*images)
        except VisionError as exc:
            assert "\n" not in str(exc)
            return
        assert np.all(np.isfinite(result.pose)) and result.residual <= 0.003
