"""The node keeps the time: its bus clock (disciplined by SYNC, never pulled by a late one) and
its setpoint buffer (a time-stamped path, replaced from a point on, refusing what no real path
could be, running dry at its last point). Times are whole microseconds, as the node keeps them."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.benchhost import in_process
from firmware_sim.clock import DRIFT, RESYNC, WRAP, BusClock, unwrap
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
from protocol.frames import wire_time

LIMITS = Plausibility(velocity=0.18, acceleration=10.0, jump=0.0002, max_lead=1_000_000)
MS = 1000  # us
PERIOD = 5 * MS  # us, one point per SYNC period


def us(seconds: float) -> int:
    return round(seconds * 1e6)


@given(st.integers(0, 10**11), st.integers(-2 * 10**6, 2 * 10**6))
def test_unwrap_finds_the_time_nearest_the_clock(t, offset):
    near = t + offset
    assert abs(unwrap(wire_time(t * 1e-6), near) - t) <= 500
    assert abs(unwrap(wire_time(t * 1e-6), near) - near) <= WRAP // 2


def test_a_late_sync_never_pulls_the_clock_of_a_leg_that_follows_setpoints():
    clock = BusClock()
    clock.sync(wire_time(10.0), arrival=us(3.0), following=False)  # sets the time base: bus = local + 7 s
    assert clock.now(us(3.0)) == us(10.0) % WRAP
    base = clock.offset
    for k in range(1, 20):  # a stuttering host: every SYNC 2 ms late
        clock.sync(wire_time(10.0 + 0.005 * k), arrival=us(3.0 + 0.005 * k + 0.002), following=True)
    assert clock.offset == base - 19 * DRIFT
    clock.sync(wire_time(10.1), arrival=us(3.1 - 0.0001), following=True)  # came early: the clock was behind
    assert clock.offset == base + 100
    far = wire_time(10.1 + 2 * RESYNC * 1e-6)  # not this host's time: ignored while the leg follows it
    clock.sync(far, arrival=us(3.105), following=True)
    assert clock.offset == base + 100


def test_without_sync_the_clock_runs_on_and_a_held_leg_takes_each_sync_as_it_comes():
    clock = BusClock()
    assert clock.now(us(0.5)) is None and not clock.known
    clock.sync(wire_time(1.0), arrival=us(0.5), following=False)
    assert clock.now(us(0.5 + 10.0)) == clock.offset + us(10.5)
    clock.sync(wire_time(1.005), arrival=us(0.505 + 0.03), following=False)  # 30 ms late: taken as it is
    assert clock.now(us(0.535)) == us(1.005)
    clock.sync(wire_time(1.010), arrival=us(0.540), following=False)  # and the next on time again
    assert clock.now(us(0.540)) == us(1.010)


@settings(max_examples=300)
@given(
    st.integers(0, 10**10),  # the old host's bus time at its last SYNC (us)
    st.integers(0, 10**10),  # the new host's at its first (us): any time base at all
    st.integers(0, 10**10),  # the node's local time at the old host's last SYNC (us)
    st.integers(0, 10**8),  # local time between the two hosts (us; none in lockstep)
    st.integers(1, 400),  # SYNCs the old host sent
)
def test_a_held_leg_follows_a_new_host_from_its_first_sync(old, new, local, gap, syncs):
    """The old host's SYNCs, then (the leg held, as it is between two hosts) the new host's:
    the node's bus time is the new host's from its first SYNC, and the new host's setpoints
    lie ahead of it by the lead they were sent with, whatever the two hosts' times were."""
    clock = BusClock()
    for k in range(syncs):
        clock.sync(
            wire_time((old + PERIOD * (k - syncs)) * 1e-6),
            arrival=local + PERIOD * (k - syncs),
            following=True,
        )
    arrival = local + gap
    clock.sync(wire_time(new * 1e-6), arrival=arrival, following=False)
    now = clock.now(arrival)
    assert abs(unwrap(wire_time(new * 1e-6), now) - now) <= 500  # the new host's time, to its ms
    for k in range(1, 40):  # the new host streams with a 0.1 s lead, its SYNCs 1 ms late
        arrival += PERIOD
        clock.sync(wire_time((new + PERIOD * k) * 1e-6), arrival=arrival + MS, following=True)
        now = clock.now(arrival + MS)
        assert abs(unwrap(wire_time((new + PERIOD * k + 100 * MS) * 1e-6), now) - now - 99 * MS) <= 1500


def _buffer(capacity=64, cubic=True):
    buffer = SetpointBuffer(capacity, LIMITS, cubic)
    buffer.start(0, 0.01)
    return buffer


def test_the_path_passes_through_every_point_with_its_velocity_and_runs_dry_after_the_last():
    buffer = _buffer()
    for k in range(1, 21):  # 30 mm/s from 10 mm
        assert buffer.offer(PERIOD * k, 0.01 + 0.03 * 0.005 * k, 0.03, now=0) is None
    for k in range(1, 21):
        p, v, _ = buffer.sample(PERIOD * k)
        assert p == pytest.approx(0.01 + 0.03 * 0.005 * k) and v == pytest.approx(0.03)
    assert (
        buffer.sample(us(0.1)) is not None and buffer.sample(us(0.1) + 100) is None
    )  # dry just after the last


@settings(max_examples=50)
@given(st.lists(st.floats(-0.04, 0.04), min_size=3, max_size=10))
def test_the_cubic_path_is_continuous_in_position_and_velocity(changes):
    """Any plausible path (velocity changes up to 0.04 m/s per 5 ms point: 8 m/s^2)."""
    buffer, t, p, v = _buffer(), 0, 0.01, 0.0
    points = []
    for dv in changes:
        v = max(-0.17, min(0.17, v + dv))
        t, p = t + PERIOD, p + v * 0.005
        points.append((t, p, v))
        assert buffer.offer(t, p, v, now=0) is None
    for t, _, _ in points[:-1]:
        before, after = buffer.sample(t - 1), buffer.sample(t + 1)
        assert before[0] == pytest.approx(after[0], abs=1e-6) and before[1] == pytest.approx(
            after[1], abs=1e-4
        )


def test_a_point_not_later_than_the_last_replaces_it_and_all_after_it():
    buffer = _buffer()
    for k in range(1, 11):
        buffer.offer(PERIOD * k, 0.01, 0.0, now=0)
    assert buffer.offer(25 * MS, 0.0101, 0.0, now=0) is None  # a new move from 25 ms on
    assert [t for t, _, _ in buffer.points] == [5 * MS, 10 * MS, 15 * MS, 20 * MS, 25 * MS]
    assert buffer.last_time == 25 * MS


@pytest.mark.parametrize(
    "point, reason",
    [
        ((-MS, 0.01, 0.0), LATE),  # its time has passed
        ((1500 * MS, 0.01, 0.0), AHEAD),  # further ahead than max_lead
        ((PERIOD, 0.01, 0.2), FAST),  # faster than the velocity limit
        ((PERIOD, 0.02, 0.0), JUMP),  # 10 mm in 5 ms
        ((PERIOD, 0.01, 0.1), JUMP),  # 0 -> 0.1 m/s in 5 ms: 20 m/s^2
    ],
)
def test_points_no_real_path_could_have_are_refused(point, reason):
    buffer = _buffer()
    assert buffer.offer(*point, now=0) == reason
    assert not buffer.points and not buffer.received


def test_a_full_buffer_refuses_more_points():
    buffer = _buffer(capacity=4)
    assert [buffer.offer(PERIOD * k, 0.01, 0.0, now=0) for k in range(1, 6)] == [None] * 4 + [FULL]


@settings(max_examples=200)
@given(st.integers(-(10**12), 10**12), st.floats(-0.8, 0.8), st.floats(-0.32, 0.32))
def test_a_random_point_is_almost_never_plausible(t, position, velocity):
    """What a frame that passed the CRC by chance would carry: refused unless it happens to lie
    where a real path from the present setpoint could go."""
    buffer = _buffer()
    if buffer.offer(t, position, velocity, now=0) is None:
        _t0, p0, _ = buffer.knot
        seconds = t * 1e-6
        assert (
            0 < t <= 10**6
            and abs(position - p0) <= 0.18 * seconds + 0.0002
            and abs(velocity) <= 10.0 * seconds
        )


@pytest.mark.parametrize("jump", [-0.13, -0.499, -0.01, 0.3, -1.6, 2.0])
def test_a_node_follows_a_new_host_after_a_run_whatever_its_time_base(jump, engine):
    """A run (enable, a 30 mm/s ramp, disable), then a new host whose bus time lies `jump` s
    from the old one's (a lockstep host starts again at 0): its points are taken, not refused
    as late or ahead, and the second ramp runs without a fault, on either engine."""
    with in_process((1,), engine=engine) as (runtime, host):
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
