"""Streamed poses (host.serve.stream): the follower stays within its speed and acceleration
and lands on a target without passing it; a stream's piece follows its targets, refuses one
out of reach, comes to rest once it ends, and stops the platform when its smoothed pose
leaves the workspace between two reachable targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry
from host.loop.link import CONTROL_PERIOD
from host.reach import Reachability
from host.serve.stream import Stream, follow, stream_settings
from host.serve.timeline import Timeline
from host.trajectory import DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY
from host.vision.cameras import load_cameras
from stewart_common.errors import InputError, JobError

GEOMETRY = load_geometry("examples/paper-rig.yaml")
MODEL = Reachability(GEOMETRY, cameras=load_cameras("examples/paper-cameras.yaml"))
VMAX, AMAX = np.array(DEFAULT_MAX_VELOCITY), np.array(DEFAULT_MAX_ACCELERATION)

offsets = st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6).map(np.array)
speeds = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


def run_to(position, velocity, target, steps: int):
    path, rates = [position], [velocity]
    for _ in range(steps):
        position, velocity = follow(position, velocity, target, VMAX, AMAX, CONTROL_PERIOD)
        path.append(position)
        rates.append(velocity)
    return np.array(path), np.array(rates)


@settings(deadline=None, max_examples=100)
@given(offsets, speeds, offsets)
def test_the_follower_keeps_its_limits_and_lands_on_the_target(start, share, target):
    velocity = share * VMAX  # any speed within the limit
    # the slowest axis: its distance at full speed, plus reversing and braking from full speed
    steps = int(np.max(np.abs(target - start) / VMAX + 3 * VMAX / AMAX) / CONTROL_PERIOD) + 10
    path, rates = run_to(start, velocity, target, steps)
    assert np.all(np.abs(rates) <= VMAX * (1 + 1e-12))
    assert np.all(np.abs(np.diff(rates, axis=0)) <= AMAX * CONTROL_PERIOD * (1 + 1e-9))
    np.testing.assert_array_equal(path[-1], target)
    np.testing.assert_array_equal(rates[-1], np.zeros(6))


@settings(deadline=None, max_examples=100)
@given(offsets, offsets)
def test_from_rest_the_follower_never_passes_its_target(start, target):
    steps = int(np.max(np.abs(target - start) / VMAX + 2 * VMAX / AMAX) / CONTROL_PERIOD) + 10
    path, _ = run_to(start, np.zeros(6), target, steps)
    low, high = np.minimum(start, target), np.maximum(start, target)
    assert np.all(path >= low - 1e-12) and np.all(path <= high + 1e-12)


def piece(start=None) -> tuple[Timeline, Stream]:
    start = np.zeros(6) if start is None else start
    timeline = Timeline(start)
    stream = Stream(1, start, MODEL, VMAX, AMAX)
    assert timeline.append(stream, 0.012, grid=CONTROL_PERIOD) == pytest.approx(0.015)
    return timeline, stream


def planned(timeline: Timeline, start: float, seconds: float) -> np.ndarray:
    """The poses the loop would plan, one a period, as it does: in time order."""
    return np.array(
        [timeline.sample(start + k * CONTROL_PERIOD) for k in range(int(seconds / CONTROL_PERIOD))]
    )


def test_a_stream_follows_its_newest_target_and_rests_at_the_last_once_it_ends():
    timeline, stream = piece()
    stream.point([0.002, 0, 0, 0, 0, 0])
    first = planned(timeline, 0.015, 0.2)
    assert first[-1][0] > 0.001 and timeline.moving_at(10.0)  # open: no end in sight
    stream.point([0.002, 0, 0.001, 0, 0, 0.001])
    stream.finish("closed by its client")
    assert not stream.at_rest  # it gets there one planned period at a time
    planned(timeline, 0.215, 2.0)
    assert stream.at_rest and math.isfinite(timeline.end_time) and timeline.end_time < 2.3
    np.testing.assert_array_equal(timeline.sample(timeline.end_time + 5.0), [0.002, 0, 0.001, 0, 0, 0.001])
    np.testing.assert_array_equal(timeline.end, stream.target)
    assert not timeline.moving_at(timeline.end_time + 0.001) and stream.points == 2


def test_a_point_out_of_reach_is_refused_and_leaves_the_target():
    _, stream = piece()
    stream.point([0.001, 0, 0, 0, 0, 0])
    with pytest.raises(InputError, match=r"stream: point 2: out of reach: .*leg_length_max"):
        stream.point([0, 0, 0.4, 0, 0, 0])
    np.testing.assert_array_equal(stream.target, [0.001, 0, 0, 0, 0, 0])


def test_a_smoothed_pose_out_of_reach_between_reachable_targets_stops_the_platform():
    """Each axis follows on its own: from far along x to far along theta, x is still far when
    theta is: that corner is out of reach though both targets are reachable."""
    x_high = MODEL.travel("x", np.zeros(6)).high
    theta_high = MODEL.travel("theta", np.zeros(6)).high
    first, second = np.array([x_high - 1e-3, 0, 0, 0, 0, 0]), np.array([0, 0, 0, 0, 0, theta_high - 1e-3])
    assert MODEL.check(first) and MODEL.check(second)
    corner = np.array([x_high - 0.01, 0, 0, 0, 0, theta_high - 0.01])
    assert not MODEL.check(corner)  # the premise: the corner between them is not reachable
    timeline, stream = piece(first)
    stream.point(second)
    with pytest.raises(JobError, match=r"stream: t=.* s: the smoothed pose leaves the workspace"):
        planned(timeline, 0.015, 20.0)


def test_the_legs_speed_between_streamed_setpoints_is_checked():
    fast = Stream(1, np.zeros(6), MODEL, VMAX * 100, AMAX * 100)  # limits a client cannot ask for
    fast.point([0.03, 0, 0, 0, 0, 0])
    with pytest.raises(JobError, match=r"leg .* (velocity|acceleration) .* beyond max_leg_"):
        fast.sample_many(np.arange(100) * CONTROL_PERIOD)


@pytest.mark.parametrize(
    "rate, timeout, message",
    [
        (5, 0.5, r"rate: expected 10\.\.200 Hz"),
        (500, 0.5, r"rate: expected 10\.\.200 Hz"),
        (float("nan"), 0.5, "rate: expected a number"),
        (100, 0.01, r"timeout: expected 0\.1\.\.10 s"),
        (10, 0.15, "less than two periods"),
        (True, 0.5, "rate: expected a number"),
    ],
)
def test_stream_settings_are_checked(rate, timeout, message):
    with pytest.raises(InputError, match=message):
        stream_settings(rate, timeout)
    assert stream_settings(100, 0.5) == (100.0, 0.5)
