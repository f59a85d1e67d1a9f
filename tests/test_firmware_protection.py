"""Protections and watchdogs: each trips within its documented time, latches its fault, sends
EMCY and stops the leg in a controlled way; nothing moves again before clear + enable."""

import itertools

import pytest

from firmware_sim.benchhost import BenchHostError, in_process
from firmware_sim.config import default_config
from harness.faults import JammedLeg
from protocol import AckResult, Command, Fault, NodeState, Param
from protocol.frames import wire_time

SPEED = 0.03  # m/s
PERIOD = 0.005


def moving(host, cycles=40, start=0.0):
    """Track a 30 mm/s ramp for `cycles` SYNCs; returns the last setpoint sent."""
    for k in range(cycles):
        position = start + SPEED * PERIOD * k
        host.cycle(positions=position)
    return position


def settle(host, cycles, **cycle_options):
    return [host.cycle(**cycle_options)[1] for _ in range(cycles)]


def emcy_faults(host):
    host.drain()
    return [f.signals["fault"] for f in host.frames["emcy"]]


def assert_stopped_and_held(runtime, host, decel):
    """In FAULT the leg is at rest and stays there whatever setpoints arrive."""
    node = runtime.nodes[1]
    assert node.state is NodeState.FAULT
    held = node.true_extension
    for _ in range(20):
        host.cycle(positions=held + 0.01)
    assert node.true_extension == held
    assert node.config.limits.deceleration == decel


@pytest.mark.parametrize("corrupt", [False, True])
def test_running_dry_stops_the_leg_from_the_last_buffered_point(corrupt):
    """No new point: the node follows its buffer to the end, then trips SETPOINT_TIMEOUT at
    once (within 15 ms of the last point, here 1 ms) and stops."""
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        last = moving(host)
        node = runtime.nodes[1]
        last_time = node.path_end  # the last point's bus time
        if corrupt:  # one more setpoint, damaged on the way: not a valid one
            message = host.sender.encode(
                "setpoint",
                1,
                time=wire_time(last_time + PERIOD),
                position=last + SPEED * PERIOD,
                velocity=SPEED,
            )
            message.data[4] ^= 0x08
            host.bus.send(message)
        states = {}
        while host.now() <= last_time + 3 * PERIOD:
            sync_time = round(host.now(), 6)
            states[sync_time] = host.cycle()[1].signals["state"]
        assert all(s is NodeState.ENABLED for t, s in states.items() if t <= last_time + 1e-9)
        assert states[round(last_time + PERIOD, 6)] is NodeState.STOPPING
        assert node.counters["dropped_bad_crc"] == int(corrupt) and node.counters["buffer_dry"] == 1
        assert node.faults == Fault.SETPOINT_TIMEOUT
        assert emcy_faults(host) == [Fault.SETPOINT_TIMEOUT]
        settle(host, 10)
        assert_stopped_and_held(runtime, host, 2.0)


def test_no_first_setpoint_after_enable_trips_setpoint_timeout():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        timeout = default_config().timing.setpoint_timeout
        states = [host.cycle()[1].signals["state"] for _ in range(round(timeout / PERIOD) + 2)]
        assert states[round(timeout / PERIOD) - 1] is NodeState.ENABLED and states[-1] is NodeState.STOPPING
        assert runtime.nodes[1].faults == Fault.SETPOINT_TIMEOUT


def test_a_dry_buffer_stops_at_the_set_deceleration_with_no_extrapolation():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        last = moving(host, 60)
        node = runtime.nodes[1]
        statuses = [host.cycle()[1].signals for _ in range(20)]
        trip = next(i for i, s in enumerate(statuses) if s["state"] is NodeState.STOPPING)
        rest = next(i for i, s in enumerate(statuses) if s["state"] is NodeState.FAULT)
        decel = default_config().limits.deceleration
        # at 2 m/s^2 the 30 mm/s leg stops in 15 ms, then settles at standstill (10 ms at least)
        assert (rest - trip) * PERIOD <= SPEED / decel + 0.010 + 0.020
        speeds = [s["velocity"] for s in statuses[trip:rest]]
        falling = speeds[: next(i for i, v in enumerate(speeds) if v <= 0.005)]
        assert all(b < a for a, b in itertools.pairwise(falling))  # braking, not a slam
        assert all(abs(v) <= 0.005 for v in speeds[len(falling) :])  # then at rest
        final = node.true_extension
        furthest = max(s["position"] for s in statuses)
        assert furthest - final <= 50e-6  # a small settle only
        # the last point, then v^2 / 2a (plus the settle): nothing is extrapolated
        assert final - last <= SPEED**2 / (2 * decel) + 50e-6


def test_host_heartbeat_timeout_after_300_ms():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        host.host_heartbeat()  # the last one, at this SYNC's time
        states = [host.cycle(positions=0.0, heartbeat=False)[1].signals["state"] for _ in range(62)]
        trip = states.index(NodeState.STOPPING)
        assert trip == 60  # the SYNC at +300 ms
        assert runtime.nodes[1].faults == Fault.HOST_HEARTBEAT_TIMEOUT
        assert emcy_faults(host) == [Fault.HOST_HEARTBEAT_TIMEOUT]


def test_an_impossible_jump_is_refused_and_the_leg_never_follows_it():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        settle(host, 3, positions=0.0)
        settle(host, 10, positions=0.02, velocities=0.0)  # 20 mm in one SYNC: far beyond 0.18 m/s
        node = runtime.nodes[1]
        assert node.counters["refused_jump"] >= 3 and node.counters["dropped_implausible"] >= 3
        assert abs(node.true_extension) < 0.0002
        assert node.faults == Fault.SETPOINT_TIMEOUT  # its valid points ran out
        settle(host, 20)
        assert_stopped_and_held(runtime, host, 2.0)


def test_following_error_trips_when_the_leg_jams():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        node = runtime.nodes[1]
        moving(host, 10)
        node.leg = JammedLeg(node.leg)
        moving(host, 60, start=SPEED * PERIOD * 10)  # 5 mm of the path take 0.17 s at 30 mm/s
        assert node.faults == Fault.FOLLOWING_ERROR
        assert emcy_faults(host) == [Fault.FOLLOWING_ERROR]


def test_stroke_limit_trips_on_a_setpoint_beyond_the_soft_limit():
    limit = default_config().limits.stroke_max
    with in_process((1,), initial_extensions=[limit - 0.0002]) as (runtime, host):
        host.bring_up()
        settle(host, 40, positions=limit - 0.0001, velocities=0.0)
        assert runtime.nodes[1].state is NodeState.ENABLED
        status = host.cycle(positions=limit + 0.0001, velocities=0.0)[1]
        assert status.signals["state"] is NodeState.STOPPING and status.signals["fault"] == Fault.STROKE_LIMIT
        host.drain()
        assert host.frames["emcy"][0].signals["position"] == pytest.approx(limit - 0.0001, abs=3e-6)
        settle(host, 10)
        assert_stopped_and_held(runtime, host, 2.0)


def test_velocity_limit_written_as_a_parameter_trips():
    with in_process((1,)) as (runtime, host):
        host.bring_up(enable=False)
        reply = host.param(1, Param.VELOCITY_LIMIT, 0.02)
        assert reply.signals["result"] == 0 and reply.signals["value"] == pytest.approx(0.02)
        host.command(1, Command.ENABLE)
        for k in range(40):  # a path at 30 mm/s whose points claim 15 mm/s: plausible within the slack
            host.cycle(positions=SPEED * PERIOD * k, velocities=0.015)
        assert runtime.nodes[1].faults == Fault.VELOCITY_LIMIT
        assert emcy_faults(host) == [Fault.VELOCITY_LIMIT]


def test_encoder_loss_trips_closes_the_valve_and_blocks_clear_until_restored():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        moving(host, 20)
        node = runtime.nodes[1]
        node.inject_encoder_fault()
        settle(host, 6)
        assert node.state is NodeState.FAULT and node.faults == Fault.ENCODER
        assert node.leg.velocity == 0.0
        assert host.command(1, Command.CLEAR_FAULT).signals["result"] is AckResult.CAUSE_ACTIVE
        node.clear_encoder_fault()
        assert host.command(1, Command.CLEAR_FAULT).signals["result"] is AckResult.ACCEPTED
        position = node.true_extension
        assert host.command(1, Command.ENABLE).signals["result"] is AckResult.ACCEPTED
        settle(host, 20, positions=position + 0.001, velocities=0.0)
        assert node.state is NodeState.ENABLED and node.true_extension == pytest.approx(
            position + 0.001, abs=5e-6
        )


def test_a_degraded_setpoint_stream_trips_e2e_errors():
    """More refused frames on the setpoint id than the limit within 100 ms while fewer than half
    the expected setpoints pass: the valid stream is degraded, the node stops (its buffer,
    200 ms deep here, would still have lasted)."""
    with in_process((1,)) as (runtime, host):
        host.lead = 40
        host.bring_up()
        moving(host, 40)
        limit = default_config().limits.e2e_error_limit
        states = []
        for _ in range(2 * limit):  # each SYNC: two damaged setpoints, no valid one, for 100 ms
            message = host.sender.encode(
                "setpoint", 1, time=wire_time(host.now() + 0.1), position=0.0, velocity=0.0
            )
            message.data[0] ^= 0x01
            host.bus.send(message)
            host.bus.send(message)
            states.append(host.cycle()[1].signals["state"])
        assert NodeState.STOPPING in states
        assert runtime.nodes[1].faults == Fault.E2E_ERRORS


def test_junk_beside_a_valid_stream_is_counted_and_changes_nothing():
    """A stray sender on the node's setpoint id (bad CRCs, replays) while the host's stream goes
    on: every bad frame is refused and counted, the leg follows the host's path."""
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        node = runtime.nodes[1]
        for k in range(100):
            junk = host.sender.encode(
                "setpoint", 1, time=wire_time(host.now() + 0.05), position=0.1, velocity=0.0
            )
            junk.data[3] ^= 0x10
            for _ in range(3):
                host.bus.send(junk)
            host.cycle(positions=SPEED * PERIOD * k)
        assert node.state is NodeState.ENABLED and node.faults == Fault(0)
        assert node.counters["dropped_bad_crc"] == 300
        assert node.true_extension == pytest.approx(SPEED * PERIOD * (100 - host.lead), abs=5e-5)
        host.drain(0.6)
        assert sum(f.signals["bad_crc"] for f in host.frames["diagnostic"] if f.node == 1) > 0


def test_frozen_node_is_silent_and_faults_on_resume_reboot_recovers():
    with in_process((1, 2)) as (runtime, host):
        host.bring_up()
        settle(host, 3, positions=0.0)
        runtime.nodes[2].freeze()
        for _ in range(5):
            assert set(host.cycle(positions=0.0, wait_for=(1,))) == {1}
        host.drain(0.05)
        with pytest.raises(BenchHostError):
            host.timeout = 0.2
            host.cycle(positions=0.0, wait_for=(2,))
        host.timeout = 2.0
        runtime.nodes[2].unfreeze()  # its clock ran on: its buffer ended 10 ms ago
        host.cycle(wait_for=(1,))  # the first SYNC after the gap: alive counter stale, dropped (resync)
        assert runtime.nodes[2].counters["dropped_alive"] == 1
        assert host.cycle()[2].signals["fault"] == Fault.SETPOINT_TIMEOUT
        runtime.nodes[2].reboot()
        assert runtime.nodes[2].state is NodeState.BOOT and runtime.nodes[2].faults == Fault(0)
        host.bring_up(enable=False)
        assert runtime.nodes[2].state is NodeState.DISABLED
