"""The node keeps the time: its bus clock (disciplined by SYNC, never pulled by a late one) and
its setpoint buffer (a time-stamped path, replaced from a point on, refusing what no real path
could be, running dry at its last point)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.benchhost import in_process
from firmware_sim.clock import DRIFT, RESYNC, BusClock, unwrap
from firmware_sim.setpoints import (
    AHEAD,
    FAST,
    FULL,
    JUMP,
    LATE,
    Plausibility,
    SetpointBuffer,
)
from protocol import AckResult, Command, Fault, NodeState
from protocol.frames import TIME_WRAP, wire_time

LIMITS = Plausibility(velocity=0.18, acceleration=10.0, jump=0.0002, max_lead=1.0)


@given(st.floats(0, 1e5), st.floats(-2.0, 2.0))
def test_unwrap_finds_the_time_nearest_the_clock(t, offset):
    near = t + offset
    assert unwrap(wire_time(t), near) == pytest.approx(t, abs=5e-4)
    assert abs(unwrap(wire_time(t), near) - near) <= TIME_WRAP / 2 + 1e-9


def test_a_late_sync_never_pulls_the_clock_of_a_leg_that_follows_setpoints():
    clock = BusClock()
    clock.sync(wire_time(10.0), arrival=3.0, following=False)  # sets the time base: bus = local + 7
    assert clock.now(3.0) == pytest.approx(10.0 % TIME_WRAP, abs=1e-9)
    base = clock.offset
    for k in range(1, 20):  # a stuttering host: every SYNC 2 ms late
        clock.sync(wire_time(10.0 + 0.005 * k), arrival=3.0 + 0.005 * k + 0.002, following=True)
    assert clock.offset == pytest.approx(base - 19 * DRIFT)
    clock.sync(wire_time(10.1), arrival=3.1 - 0.0001, following=True)  # came early: the clock was behind
    assert clock.offset == pytest.approx(base + 0.0001, abs=1e-6)
    far = wire_time(10.1 + 2 * RESYNC)  # not this host's time: ignored while the leg follows it
    clock.sync(far, arrival=3.105, following=True)
    assert clock.offset == pytest.approx(base + 0.0001, abs=1e-6)


def test_without_sync_the_clock_runs_on_and_a_held_leg_takes_each_sync_as_it_comes():
    clock = BusClock()
    assert clock.now(0.5) is None and not clock.known
    clock.sync(wire_time(1.0), arrival=0.5, following=False)
    assert clock.now(0.5 + 10.0) == pytest.approx(clock.offset + 10.5)
    clock.sync(wire_time(1.005), arrival=0.505 + 0.03, following=False)  # 30 ms late: taken as it is
    assert clock.now(0.535) == pytest.approx(1.005, abs=1e-9)
    clock.sync(wire_time(1.010), arrival=0.540, following=False)  # and the next on time again
    assert clock.now(0.540) == pytest.approx(1.010, abs=1e-9)


@settings(max_examples=300)
@given(
    st.floats(0.0, 1e4),  # the old host's bus time at its last SYNC (s)
    st.floats(0.0, 1e4),  # the new host's at its first (s): any time base at all
    st.floats(0.0, 1e4),  # the node's local time at the old host's last SYNC (s)
    st.floats(0.0, 100.0),  # local time between the two hosts (s; none in lockstep)
    st.integers(1, 400),  # SYNCs the old host sent
)
def test_a_held_leg_follows_a_new_host_from_its_first_sync(old, new, local, gap, syncs):
    """The old host's SYNCs, then (the leg held, as it is between two hosts) the new host's:
    the node's bus time is the new host's from its first SYNC, and the new host's setpoints
    lie ahead of it by the lead they were sent with, whatever the two hosts' times were."""
    clock = BusClock()
    for k in range(syncs):
        clock.sync(wire_time(old + 0.005 * (k - syncs)), arrival=local + 0.005 * (k - syncs), following=True)
    arrival = local + gap
    clock.sync(wire_time(new), arrival=arrival, following=False)
    now = clock.now(arrival)
    assert unwrap(wire_time(new), now) == pytest.approx(now, abs=1e-9)
    for k in range(1, 40):  # the new host streams with a 0.1 s lead, its SYNCs 1 ms late
        arrival += 0.005
        clock.sync(wire_time(new + 0.005 * k), arrival=arrival + 0.001, following=True)
        now = clock.now(arrival + 0.001)
        assert unwrap(wire_time(new + 0.005 * k + 0.1), now) - now == pytest.approx(0.099, abs=1.5e-3)


def _buffer(capacity=64, cubic=True):
    buffer = SetpointBuffer(capacity, LIMITS, cubic)
    buffer.start(0.0, 0.01)
    return buffer


def test_the_path_passes_through_every_point_with_its_velocity_and_runs_dry_after_the_last():
    buffer = _buffer()
    for k in range(1, 21):  # 30 mm/s from 10 mm
        assert buffer.offer(0.005 * k, 0.01 + 0.03 * 0.005 * k, 0.03, now=0.0) is None
    for k in range(1, 21):
        p, v, _ = buffer.sample(0.005 * k)
        assert p == pytest.approx(0.01 + 0.03 * 0.005 * k) and v == pytest.approx(0.03)
    assert buffer.sample(0.1) is not None and buffer.sample(0.1 + 1e-4) is None  # dry just after the last


@settings(max_examples=50)
@given(st.lists(st.floats(-0.04, 0.04), min_size=3, max_size=10))
def test_the_cubic_path_is_continuous_in_position_and_velocity(changes):
    """Any plausible path (velocity changes up to 0.04 m/s per 5 ms point: 8 m/s^2)."""
    buffer, t, p, v = _buffer(), 0.0, 0.01, 0.0
    points = []
    for dv in changes:
        v = max(-0.17, min(0.17, v + dv))
        t, p = t + 0.005, p + v * 0.005
        points.append((t, p, v))
        assert buffer.offer(t, p, v, now=0.0) is None
    for t, _, _ in points[:-1]:
        before, after = buffer.sample(t - 1e-9), buffer.sample(t + 1e-9)
        assert before[0] == pytest.approx(after[0], abs=1e-9) and before[1] == pytest.approx(
            after[1], abs=1e-5
        )


def test_a_point_not_later_than_the_last_replaces_it_and_all_after_it():
    buffer = _buffer()
    for k in range(1, 11):
        buffer.offer(0.005 * k, 0.01, 0.0, now=0.0)
    assert buffer.offer(0.025, 0.0101, 0.0, now=0.0) is None  # a new move from 25 ms on
    assert [round(t, 3) for t, _, _ in buffer.points] == [0.005, 0.01, 0.015, 0.02, 0.025]
    assert buffer.last_time == pytest.approx(0.025)


@pytest.mark.parametrize(
    "point, reason",
    [
        ((-0.001, 0.01, 0.0), LATE),  # its time has passed
        ((1.5, 0.01, 0.0), AHEAD),  # further ahead than max_lead
        ((0.005, 0.01, 0.2), FAST),  # faster than the velocity limit
        ((0.005, 0.02, 0.0), JUMP),  # 10 mm in 5 ms
        ((0.005, 0.01, 0.1), JUMP),  # 0 -> 0.1 m/s in 5 ms: 20 m/s^2
    ],
)
def test_points_no_real_path_could_have_are_refused(point, reason):
    buffer = _buffer()
    assert buffer.offer(*point, now=0.0) == reason
    assert not buffer.points and not buffer.received


def test_a_full_buffer_refuses_more_points():
    buffer = _buffer(capacity=4)
    assert [buffer.offer(0.005 * k, 0.01, 0.0, now=0.0) for k in range(1, 6)] == [None] * 4 + [FULL]


@settings(max_examples=200)
@given(st.floats(-1e6, 1e6, allow_nan=False), st.floats(-0.8, 0.8), st.floats(-0.32, 0.32))
def test_a_random_point_is_almost_never_plausible(t, position, velocity):
    """What a frame that passed the CRC by chance would carry: refused unless it happens to lie
    where a real path from the present setpoint could go."""
    buffer = _buffer()
    if buffer.offer(t, position, velocity, now=0.0) is None:
        _t0, p0, _ = buffer.knot
        assert 0 < t <= 1.0 and abs(position - p0) <= 0.18 * t + 0.0002 and abs(velocity) <= 10.0 * t


@pytest.mark.parametrize("jump", [-0.13, -0.499, -0.01, 0.3, -1.6, 2.0])
def test_a_node_follows_a_new_host_after_a_run_whatever_its_time_base(jump):
    """A run (enable, a 30 mm/s ramp, disable), then a new host whose bus time lies `jump` s
    from the old one's (a lockstep host starts again at 0): its points are taken, not refused
    as late or ahead, and the second ramp runs without a fault."""
    with in_process((1,)) as (runtime, host):
        node = runtime.nodes[1]
        for run in range(2):
            host.bring_up()
            for k in range(60):  # up, then back down
                host.cycle(positions=0.03 * 0.005 * (k if run == 0 else 59 - k))
            assert node.state is NodeState.ENABLED and node.faults == Fault(0), (run, node.counters)
            assert host.command(1, Command.DISABLE).signals["result"] is AckResult.ACCEPTED
            for _ in range(40):
                host.cycle()
            assert node.state is NodeState.DISABLED
            host.tick += round(jump / 0.005)  # the next host's clock
        assert node.counters["dropped_implausible"] == 0
        assert node.true_extension == pytest.approx(0.0, abs=1e-3)  # 8.9 mm up, then back down
