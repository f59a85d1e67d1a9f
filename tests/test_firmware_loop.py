"""The inner position loop through the firmware's own frame handler, sampled at 1 kHz in
simulated time: the step response and ramp figures documented in firmware_sim/control.py."""

import pytest

from firmware_sim.config import default_config
from firmware_sim.node import LinkNode
from protocol import Command, E2ESender, NodeState, default_codec
from protocol.frames import wire_time

CODEC = default_codec()
STEP = 0.001  # m
RAMP_SPEED = 0.03  # m/s, the goal's tracking speed
START = 0.1  # s, when the step / ramp begins
KAFF = {"hydraulic": 0.006, "ballscrew": 0.002}  # s, acceleration feed-forward = the actuator's lag


def _config(actuator):
    return default_config().with_changes(actuator=actuator, control={"kaff": KAFF[actuator]})


def _smooth_ramp(t, accel=0.5):
    """0 -> 30 mm/s at `accel` m/s^2 from START, then constant speed: (m, m/s)."""
    if t < START:
        return 0.0, 0.0
    ramp_up, since = RAMP_SPEED / accel, t - START
    if since < ramp_up:
        return 0.5 * accel * since * since, accel * since
    return 0.5 * accel * ramp_up * ramp_up + RAMP_SPEED * (since - ramp_up), RAMP_SPEED


def _drive(config, target, duration, lead: int = 4):
    """One node fed SYNC every 5 ms (bus time k x 5 ms, heartbeat every 100 ms) and, with each,
    the time-stamped point `lead` SYNC periods ahead from target(t) -> (m, m/s); returns per
    1 ms step (the step ending at bus time i + 1 ms) the true extension and the firmware's
    following error."""
    node = LinkNode(1, config, codec=CODEC, send=lambda msg: None)
    sender = E2ESender(CODEC)
    node.handle(sender.encode("host_heartbeat", None, version=CODEC.version), "host_heartbeat")
    while node.sm.state is NodeState.BOOT:
        node.step()
    node.handle(sender.encode("sync", None, time=0), "sync")
    node.handle(sender.encode("command", 1, command=Command.ENABLE, sequence=1), "command")
    assert node.sm.state is NodeState.ENABLED
    positions, errors = [], []
    for k in range(round(duration / 0.005)):
        if k % 20 == 0:
            node.handle(sender.encode("host_heartbeat", None, version=CODEC.version), "host_heartbeat")
        at = (k + lead) * 0.005
        position, velocity = target(at)
        node.handle(
            sender.encode("setpoint", 1, time=wire_time(at), position=position, velocity=velocity), "setpoint"
        )
        node.handle(sender.encode("sync", None, time=wire_time(k * 0.005)), "sync")
        for _ in range(5):
            node.step()
            positions.append(node.true_extension)
            errors.append(node.loop.error)
    assert node.sm.state is NodeState.ENABLED, node.sm.faults
    return positions, errors


@pytest.mark.parametrize("actuator", ["hydraulic", "ballscrew"])
def test_step_response_rise_overshoot_steady_state(actuator):
    config = _config(actuator)
    positions, _ = _drive(config, lambda t: (STEP if t >= START else 0.0, 0.0), 1.0)
    after = positions[round(START * 1000) :]
    t10 = next(i for i, x in enumerate(after) if x >= 0.1 * STEP)
    t90 = next(i for i, x in enumerate(after) if x >= 0.9 * STEP)
    overshoot = (max(after) - STEP) / STEP
    steady = max(abs(x - STEP) for x in positions[-100:])
    assert t90 - t10 <= 40  # ms, documented: 31 (hydraulic), 29 (ball screw)
    assert t10 <= 5  # ms: the points apply at their time (the step is smoothed over one)
    assert overshoot <= 0.05  # documented: 0.5 %, 0.9 %
    assert steady <= 2e-6  # m, documented: < 1 um (quantisation 1 um, noise 0.3 um)


@pytest.mark.parametrize("actuator", ["hydraulic", "ballscrew"])
def test_ramp_following_error_within_goal(actuator):
    config = _config(actuator)
    _, errors = _drive(
        config, lambda t: (max(0.0, t - START) * RAMP_SPEED, RAMP_SPEED if t >= START else 0.0), 1.0
    )
    tracking = errors[round(START * 1000) + 50 :]  # 50 ms after the speed step 0 -> 30 mm/s
    assert max(abs(e) for e in tracking) <= 20e-6  # goal; documented: 4 um (hydraulic), 1 um (ball screw)


@pytest.mark.parametrize("actuator", ["hydraulic", "ballscrew"])
def test_smooth_start_keeps_the_following_error_within_goal_throughout(actuator):
    _, errors = _drive(_config(actuator), _smooth_ramp, 0.6)
    assert max(abs(e) for e in errors) <= 20e-6  # documented: 17.5 um (hydraulic), 4 um (ball screw)


def test_interpolation_modes_all_track_a_ramp():
    for mode in ("cubic", "linear"):
        config = default_config().with_changes(timing={"interpolation": mode})
        positions, _ = _drive(config, lambda t: (t * 0.01, 0.01), 0.5)
        assert positions[-1] == pytest.approx(0.005, abs=1e-4), mode
