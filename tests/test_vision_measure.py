"""Render -> measure: pose accuracy, tracking, bias correction, the paper's method, hidden
markers, reflections and bad images."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry
from host.kinematics import leg_lengths, platform_points_in_base
from host.reach import Reachability
from host.sim.render import RenderOptions, StereoRenderer
from host.vision.cameras import load_cameras
from host.vision.markers import _border_level
from host.vision.meter import Limits, PoseMeter, VisionError, implausibility
from host.vision.pose_fit import PoseFitError, fit_lsq, fit_paper
from stewart_common.errors import JobError

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry(ROOT / "examples" / "paper-rig.yaml")
FOUR = load_geometry(ROOT / "examples" / "four-marker-rig.yaml")
CAMERAS = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
RENDERER = StereoRenderer(GEOMETRY, CAMERAS, seed=5)
#: The paper's workspace: x, y 150 mm, z 50 mm, alpha, beta 5 deg, theta 10 deg.
LIMITS = np.array([0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])
POSES = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(6))).map(lambda u: np.array(u) * LIMITS)
POSE = np.array([0.1, -0.05, 0.03, 0.05, -0.04, 0.1])


def _errors(measured, true):
    error = np.asarray(measured) - true
    return np.max(np.abs(error[:3])), np.max(np.abs(error[3:]))


@settings(max_examples=25, deadline=None, derandomize=True)
@given(POSES, st.sampled_from(["lsq", "paper"]))
def test_render_then_measure_recovers_the_pose(pose, method):
    meter = PoseMeter(GEOMETRY, CAMERAS, method)
    result = meter.measure(*RENDERER.render(pose), timestamp=1.5)
    translation, rotation = _errors(result.pose, pose)
    assert translation < 1e-4 and rotation < 4e-4  # 0.1 mm, 0.4 mrad
    assert result.residual < 1e-4 and result.reprojection_error < 0.1
    assert result.timestamp == 1.5 and not result.tracked
    true_markers = platform_points_in_base(GEOMETRY, pose, GEOMETRY.markers)
    assert np.max(np.abs(result.markers_base - true_markers)) < 2e-4


def test_tracking_follows_a_moving_platform():
    meter = PoseMeter(GEOMETRY, CAMERAS)
    start, end = np.zeros(6), LIMITS * [1, -1, 1, -1, 1, 1]
    for i, fraction in enumerate(np.linspace(0.0, 1.0, 12)):
        pose = start + fraction * (end - start)
        result = meter.measure(*RENDERER.render(pose))
        assert result.tracked == (i > 0)
        translation, rotation = _errors(result.pose, pose)
        assert translation < 1e-4 and rotation < 4e-4
    meter.reset()
    assert not meter.measure(*RENDERER.render(end)).tracked


@pytest.mark.parametrize("stamped", [False, True])
def test_trigger_skew_is_compensated_when_the_right_image_has_its_own_timestamp(stamped):
    """The right camera exposes 5 ms after the left while the platform moves at 60 mm/s and
    0.1 rad/s: with the right image's own timestamp the meter moves its markers back to the
    left's instant at the tracked velocity (from the third pair on: the track needs two poses);
    with one timestamp per pair the rays meet where the platform never was (0.2 mm off)."""
    meter = PoseMeter(GEOMETRY, CAMERAS)
    velocity, skew = np.array([0.05, -0.03, 0.01, 0.0, 0.02, 0.1]), 0.005
    errors = []
    for t in np.arange(8) * 0.02:
        left, right = (RENDERER.render_view(view, [velocity * (t + view * skew)]) for view in range(2))
        result = meter.measure(left, right, timestamp=t, right_timestamp=t + skew if stamped else None)
        errors.append(_errors(result.pose, velocity * t))
    translation, rotation = np.array(errors[-3:]).T
    if stamped:
        assert translation.max() < 5e-5 and rotation.max() < 2e-4
    else:
        assert translation.min() > 1.2e-4


def test_a_jump_beyond_the_track_falls_back_to_full_frame():
    meter = PoseMeter(GEOMETRY, CAMERAS)
    meter.measure(*RENDERER.render(-LIMITS))
    result = meter.measure(*RENDERER.render(LIMITS))
    assert not result.tracked
    assert _errors(result.pose, LIMITS)[0] < 1e-4


@settings(max_examples=40, deadline=None, derandomize=True)
@given(POSES, st.sampled_from([GEOMETRY, FOUR]))
def test_paper_method_equals_least_squares_on_noise_free_points(pose, geometry):
    points = platform_points_in_base(geometry, pose, geometry.markers)
    ids = np.arange(len(points))
    lsq, lsq_residual = fit_lsq(geometry, ids, points)
    paper, paper_residual = fit_paper(geometry, ids, points)
    np.testing.assert_allclose(paper, lsq, atol=1e-12)
    np.testing.assert_allclose(lsq, pose, atol=1e-12)
    assert lsq_residual < 1e-12 and paper_residual < 1e-12


@pytest.mark.filterwarnings("ignore:invalid value")
@pytest.mark.parametrize("bad", [np.inf, np.nan])
def test_markers_that_are_not_finite_are_refused_not_hung_on(bad):
    """LAPACK's SVD never returns on an infinity: the fit refuses such points first."""
    points = platform_points_in_base(GEOMETRY, POSE, GEOMETRY.markers)
    points[1, 2] = bad
    with pytest.raises(PoseFitError, match="not finite"):
        fit_lsq(GEOMETRY, np.arange(3), points)


def test_bias_correction_removes_the_eccentricity_error():
    """Uncorrected, the eccentricity bias shifts the markers by millimetres (mostly in
    depth); corrected, the pose error drops at least twentyfold, below 0.05 mm RMS."""
    rng = np.random.default_rng(11)
    poses = rng.uniform(-1, 1, (12, 6)) * LIMITS
    rms = {}
    for correct in (False, True):
        meter = PoseMeter(GEOMETRY, CAMERAS, bias_correction=correct)
        errors = np.array([meter.measure(*RENDERER.render(p)).pose - p for p in poses])
        rms[correct] = np.sqrt(np.mean(np.sum(errors[:, :3] ** 2, axis=1)))
    assert rms[False] > 1e-3  # the bias is real: over a millimetre
    assert rms[True] < 5e-5
    assert rms[True] < rms[False] / 20


def test_ellipse_estimator_also_meets_the_goal():
    meter = PoseMeter(GEOMETRY, CAMERAS, estimator="ellipse")
    result = meter.measure(*RENDERER.render(POSE))
    translation, rotation = _errors(result.pose, POSE)
    assert translation < 1e-4 and rotation < 4e-4


@pytest.mark.parametrize("view", [0, 1])
@pytest.mark.parametrize("hidden", [0, 3])
def test_a_hidden_marker_of_four_still_gives_the_pose(view, hidden):
    renderer = StereoRenderer(FOUR, CAMERAS, options=RenderOptions(occluded=((view, hidden),)))
    meter = PoseMeter(FOUR, CAMERAS)
    for tracked in (False, True):
        result = meter.measure(*renderer.render(POSE))
        assert result.tracked == tracked
        assert not result.visible[hidden] and result.visible.sum() == 3
        assert np.all(np.isnan(result.markers_base[hidden]))
        translation, rotation = _errors(result.pose, POSE)
        assert translation < 1.5e-4 and rotation < 6e-4


def test_a_marker_reappears_in_the_track():
    meter = PoseMeter(FOUR, CAMERAS)
    hidden = StereoRenderer(FOUR, CAMERAS, options=RenderOptions(occluded=((0, 2),)))
    visible = StereoRenderer(FOUR, CAMERAS)
    assert meter.measure(*hidden.render(POSE)).visible.sum() == 3
    again = meter.measure(*visible.render(POSE + 0.002))
    assert again.tracked and again.visible.all()


def test_a_hidden_marker_of_three_is_a_clear_error():
    renderer = StereoRenderer(GEOMETRY, CAMERAS, options=RenderOptions(occluded=((1, 2),)))
    with pytest.raises(VisionError, match="right image: found 2 marker-like blob"):
        PoseMeter(GEOMETRY, CAMERAS).measure(*renderer.render(POSE))


@pytest.mark.parametrize("radius", [(3.0, 8.0), (20.0, 30.0)])
def test_reflection_blobs_are_rejected(radius):
    """Small reflections fail the size test; marker-sized ones fail the epipolar and layout
    tests."""
    options = RenderOptions(spurious=4, spurious_radius=radius)
    for seed in range(3):
        renderer = StereoRenderer(GEOMETRY, CAMERAS, seed=seed, options=options)
        result = PoseMeter(GEOMETRY, CAMERAS).measure(*renderer.render(POSE))
        translation, rotation = _errors(result.pose, POSE)
        assert translation < 1e-4 and rotation < 4e-4


def test_saturated_and_blurred_markers():
    options = RenderOptions(exposure=1.6, blur=1.5, noise=3.0)
    result = PoseMeter(GEOMETRY, CAMERAS).measure(
        *StereoRenderer(GEOMETRY, CAMERAS, options=options).render(POSE)
    )
    translation, rotation = _errors(result.pose, POSE)
    assert translation < 1e-4 and rotation < 4e-4


def _message(left, right, meter=None):
    with pytest.raises(VisionError) as caught:
        (meter or PoseMeter(GEOMETRY, CAMERAS)).measure(left, right)
    assert isinstance(caught.value, JobError) and "\n" not in str(caught.value)
    return str(caught.value)


def test_bad_images_are_one_line_errors():
    left, right = RENDERER.render(POSE)
    blank = np.full_like(left, 37)
    assert "left image: blank" in _message(blank, right)
    assert "right image: blank" in _message(left, np.zeros_like(right))
    noise = np.random.default_rng(0).integers(0, 256, left.shape, dtype=np.uint8)
    assert "left image: found" in _message(noise, right)
    assert "640x480 px, but the cameras are 768x576" in _message(left[:480, :640].copy(), right)
    assert "8-bit" in _message(left.astype(np.float32), right)
    assert "8-bit" in _message("left.png", right)


def test_an_inconsistent_pair_is_refused():
    left, _ = RENDERER.render(POSE)
    _, right = RENDERER.render(-POSE)
    assert "inconsistent stereo pair" in _message(left, right)
    assert "inconsistent stereo pair" in _message(*RENDERER.render(POSE)[::-1])


def test_an_implausible_result_is_refused():
    shorter = GEOMETRY.with_changes(leg_length_max=float(leg_lengths(GEOMETRY, POSE).max()) - 0.03)
    message = _message(*RENDERER.render(POSE), meter=PoseMeter(shorter, CAMERAS))
    assert "implausible measurement" in message and "mm beyond its stroke" in message
    meter = PoseMeter(FOUR, CAMERAS, limits=Limits(max_residual=1e-7))
    assert "rigid-fit residual" in _message(*StereoRenderer(FOUR, CAMERAS).render(POSE), meter=meter)


def test_colour_images_are_accepted():
    import cv2

    left, right = RENDERER.render(POSE)
    colour = [cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) for image in (left, right)]
    assert _errors(PoseMeter(GEOMETRY, CAMERAS).measure(*colour).pose, POSE)[0] < 1e-4


@pytest.mark.slow
def test_tracking_follows_an_exposure_change():
    meter = PoseMeter(GEOMETRY, CAMERAS)
    for i, exposure in enumerate(np.linspace(1.0, 0.5, 8)):
        pose = POSE * (1.0 - 0.05 * i)
        renderer = StereoRenderer(GEOMETRY, CAMERAS, seed=i, options=RenderOptions(exposure=exposure))
        result = meter.measure(*renderer.render(pose))
        assert result.tracked == (i > 0)
        translation, rotation = _errors(result.pose, pose)
        assert translation < 1e-4 and rotation < 4e-4


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 8), st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_border_level_is_the_median_of_the_four_edges(height, width, seed):
    """The local background is the (upper) median of the window's first and last rows and of
    the columns between them, thin windows (one pixel, a margin of 0) and views into a larger
    image included."""
    image = np.random.default_rng(seed).integers(0, 256, (height + 2, width + 2), dtype=np.uint8)
    before = image.copy()
    window = image[1 : 1 + height, 1 : 1 + width]
    edges = np.concatenate([window[0], window[-1], window[1:-1, 0], window[1:-1, -1]])
    assert _border_level(window) == float(np.sort(edges)[len(edges) // 2])
    assert np.array_equal(image, before)  # the median is taken of a copy


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=6, max_size=6))
def test_vision_accepts_every_pose_the_platform_may_be_sent_to(unit):
    """The reachability model and vision's plausibility check agree: a pose the planner may
    send the platform to is never one vision refuses (the 0.62 rad tilt of issue 25 was)."""
    pose = np.array(unit) * [0.3, 0.3, 0.2, 0.4, 0.4, 0.6]
    assume(Reachability(GEOMETRY, cameras=CAMERAS).check(pose).reachable)
    assert implausibility(GEOMETRY, Limits(), pose, 0.0, 0.0) == ""


def test_the_tilt_of_issue_25_is_reachable_and_believed():
    tilted = np.array([0, 0, 0, 0, 0.62, 0])
    assert Reachability(GEOMETRY, cameras=CAMERAS).check(tilted)
    assert implausibility(GEOMETRY, Limits(), tilted, 0.0, 0.0) == ""
    assert "beyond its stroke" in implausibility(GEOMETRY, Limits(), [0, 0, 0, 0, 0, 2.1], 0.0, 0.0)
