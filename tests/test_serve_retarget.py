"""A retarget (host.serve.retarget): the approach takes over a move in progress at its pose
and speed, keeps the legs' and the axes' limits across the junction, comes to rest on its
goal; a relative retarget's goal is a step beyond where the platform could stop; the
timeline runs the move up to the splice and the approach after it; and the control process
splices in only an approach that takes over where its own timeline is, from a move."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry
from host.loop.link import CONTROL_PERIOD
from host.reach import Reachability
from host.serve.retarget import MAX_SPLICE_MARGIN, SPLICE_MARGIN, Approach, splice_time, stopping_point
from host.serve.timeline import Timeline
from host.trajectory import (
    DEFAULT_MAX_ACCELERATION,
    DEFAULT_MAX_VELOCITY,
    check_move,
    point_to_point,
)
from host.wave import make_wave
from stewart_common.errors import InputError
from tests.test_serve_controller import serve_with

GEOMETRY = load_geometry("examples/paper-rig.yaml")
MODEL = Reachability(GEOMETRY)
VMAX, AMAX = np.array(DEFAULT_MAX_VELOCITY), np.array(DEFAULT_MAX_ACCELERATION)

goals = st.lists(st.floats(-0.02, 0.02), min_size=6, max_size=6).map(np.array)
shares = st.floats(0.05, 0.95)  # how far through the first move the retarget takes over


def taking_over(first_goal, share: float, second_goal) -> tuple[Timeline, Approach, float]:
    """A timeline running a move to `first_goal`, retargeted to `second_goal` on the control
    grid `share` of the way through it."""
    timeline = Timeline(np.zeros(6))
    move = point_to_point(np.zeros(6), first_goal)
    timeline.append(move, 0.0)
    at = splice_time(share * move.duration)
    previous, start = timeline.sample_many([at - CONTROL_PERIOD, at])
    approach = Approach(previous, start, second_goal, VMAX, AMAX)
    return timeline, approach, at


@settings(deadline=None, max_examples=60)
@given(goals, shares, goals)
def test_an_approach_takes_over_at_speed_and_comes_to_rest_on_its_goal(first_goal, share, second_goal):
    timeline, approach, at = taking_over(first_goal, share, second_goal)
    before = timeline.sample_many([at - CONTROL_PERIOD, at])
    np.testing.assert_array_equal(approach.sample_many([-CONTROL_PERIOD, 0.0]), before)
    np.testing.assert_array_equal(approach.end, second_goal)
    timeline.splice(approach, at)
    grid = at + CONTROL_PERIOD * np.arange(-40, int(approach.duration / CONTROL_PERIOD) + 40)
    poses = timeline.sample_many(grid)
    rates = np.diff(poses, axis=0) / CONTROL_PERIOD
    # the axes' speed and acceleration hold across the junction and after it (the move
    # before it was planned within them; the first step after it may still be braking)
    assert np.all(np.abs(rates) <= VMAX * (1 + 1e-9))
    assert np.all(np.abs(np.diff(rates, axis=0)) <= AMAX * CONTROL_PERIOD * (1 + 1e-6))
    np.testing.assert_allclose(timeline.sample(at + approach.duration + 1.0), second_goal, atol=1e-15)
    assert timeline.sequence == 2 and not timeline.moving_at(at + approach.duration + 1e-6)


def test_the_motion_check_sees_the_junction():
    """Taken over in the middle of a fast move, an approach that would stop the legs at once
    breaks their acceleration, and the check says so; the follower's own approach passes."""
    timeline, approach, at = taking_over(np.array([0.05, 0, 0, 0, 0, 0]), 0.5, np.zeros(6))
    check_move(MODEL, approach)
    previous, start = timeline.sample_many([at - CONTROL_PERIOD, at])
    abrupt = Approach(previous, start, start, VMAX * 1e3, AMAX * 1e3)  # stops within a period
    with pytest.raises(InputError, match="acceleration"):
        check_move(MODEL, abrupt)


@settings(deadline=None, max_examples=60)
@given(goals, shares)
def test_braking_to_the_stopping_point_never_reverses(first_goal, share):
    timeline, _, at = taking_over(first_goal, share, np.zeros(6))
    previous, start = timeline.sample_many([at - CONTROL_PERIOD, at])
    rest = stopping_point(previous, start, AMAX)
    approach = Approach(previous, start, rest, VMAX, AMAX)
    steps = np.diff(
        approach.sample_many(np.arange(-1, approach.duration / CONTROL_PERIOD + 1) * CONTROL_PERIOD), axis=0
    )
    moving = np.sign(start - previous)
    assert np.all(steps * moving >= -1e-12)  # each axis keeps its direction until it rests


@settings(max_examples=50, deadline=None)
@given(
    st.floats(0.0, 1e4, allow_nan=False),
    st.floats(SPLICE_MARGIN, MAX_SPLICE_MARGIN, allow_nan=False),
)
def test_a_splice_takes_over_on_the_control_grid_at_least_its_margin_ahead(earliest, margin):
    at = splice_time(earliest, margin)
    assert earliest + margin - 1e-9 <= at < earliest + margin + CONTROL_PERIOD + 1e-9
    assert abs(at / CONTROL_PERIOD - round(at / CONTROL_PERIOD)) < 1e-6


@pytest.mark.parametrize("margin", [0.1, 2 * MAX_SPLICE_MARGIN, True, "0.2", float("nan")])
def test_a_splice_margin_out_of_range_is_named(margin):
    with pytest.raises(InputError, match=r"^margin: expected"):
        splice_time(1.0, margin)


def test_a_splice_drops_the_moves_queued_after_it():
    timeline = Timeline(np.zeros(6))
    first = point_to_point(np.zeros(6), [0.02, 0, 0, 0, 0, 0])
    timeline.append(first, 1.0)
    timeline.append(point_to_point(first.end, [0.02, 0.02, 0, 0, 0, 0]), 1.0)
    at = splice_time(1.2)
    previous, start = timeline.sample_many([at - CONTROL_PERIOD, at])
    approach = Approach(previous, start, [0, 0, 0.01, 0, 0, 0], VMAX, AMAX)
    timeline.splice(approach, at)
    assert [piece.source for piece in timeline.running_from(0.0)] == ["move", "retarget"]
    assert timeline.running_from(at + approach.duration) == []
    np.testing.assert_array_equal(timeline.end, [0, 0, 0.01, 0, 0, 0])
    assert timeline.end_time == pytest.approx(at + approach.duration)
    with pytest.raises(InputError, match="takes over"):
        timeline.splice(approach, at + 0.1)


@pytest.mark.slow
def test_the_control_process_splices_only_what_takes_over_where_it_is():
    """Against the controller on a simulated rig: a retarget of a move in progress takes over
    and ends on its goal; one that starts elsewhere is refused; none is taken over a wave."""

    def script(client, _session):
        client.until(lambda: client.status and client.status["state"] == "holding")
        base = client.call("base")["result"]
        move = point_to_point(np.array(base["pose"]), [0.02, 0, 0, 0, 0, 0], VMAX * 0.2, AMAX * 0.2)
        client.call("append", move=move, sequence=base["sequence"])
        splice = client.call("splice")["result"]
        assert splice["at"] > 0 and splice["sequence"] == 1
        previous, start = np.array(splice["previous"]), np.array(splice["pose"])
        assert 0 < start[0] < 0.02 and start[0] > previous[0]  # in the middle of the move, moving
        wrong = Approach(previous, start + 1e-6, np.zeros(6), VMAX, AMAX)
        refused = client.call("append", move=wrong, sequence=1, at=splice["at"])
        assert not refused["ok"] and "does not take over" in refused["error"]
        goal = np.array([0.005, 0, 0, 0, 0, 0])
        answer = client.call(
            "append", move=Approach(previous, start, goal, VMAX, AMAX), sequence=1, at=splice["at"]
        )
        assert answer["ok"] and answer["result"]["start"] == splice["at"], answer
        client.until(
            lambda: client.status and client.status["state"] == "holding" and client.status["sequence"] == 2
        )
        np.testing.assert_allclose(client.status["desired"], goal, atol=1e-12)
        base = client.call("base")["result"]
        wave = make_wave(np.array(base["pose"]), "z", 0.002, 0.5, 2, "sine", 0.0)
        client.call("append", move=wave, sequence=base["sequence"])
        refused = client.call("splice")
        assert not refused["ok"] and "runs to its end" in refused["error"]
        client.until(lambda: client.status["state"] == "holding" and client.status["sequence"] == 3, 60)
        assert client.call("splice")["ok"]  # once the wave has ended, from where it rests

    ended, _ = serve_with(script)
    assert "stopped by a client" in ended
