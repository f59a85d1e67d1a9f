"""The link controller's position loop through its own frame handler, one node fed SYNC and
time-stamped setpoints, sampled every 1 ms step of simulated time: the step and ramp figures
that tests/test_firmware_loop.py bounds and `python -m benchmarks firmware` prints."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from firmware_sim.config import default_config
from firmware_sim.node import LinkNode
from protocol import Command, E2ESender, NodeState, default_codec
from protocol.frames import wire_time

CODEC = default_codec()
ACTUATORS = ("hydraulic", "ballscrew")
STEP = 0.001  # m
RAMP_SPEED = 0.03  # m/s, the goal's tracking speed
START = 0.1  # s, when the step / ramp begins
SMOOTH_ACCELERATION = 0.5  # m/s², the smooth start's
GOAL = 20e-6  # m, the following error's goal at 30 mm/s
KAFF = {"hydraulic": 0.006, "ballscrew": 0.002}  # s, acceleration feed-forward = the actuator's lag


def config(actuator: str):
    """The default firmware configuration on `actuator`, its acceleration feed-forward set to
    the actuator's lag."""
    return default_config().with_changes(actuator=actuator, control={"kaff": KAFF[actuator]})


def smooth_ramp(t: float) -> tuple[float, float]:
    """0 -> 30 mm/s at SMOOTH_ACCELERATION from START, then constant speed: (m, m/s)."""
    if t < START:
        return 0.0, 0.0
    ramp_up, since = RAMP_SPEED / SMOOTH_ACCELERATION, t - START
    if since < ramp_up:
        return 0.5 * SMOOTH_ACCELERATION * since * since, SMOOTH_ACCELERATION * since
    return 0.5 * SMOOTH_ACCELERATION * ramp_up * ramp_up + RAMP_SPEED * (since - ramp_up), RAMP_SPEED


def step(t: float) -> tuple[float, float]:
    """A STEP at START: (m, m/s)."""
    return (STEP if t >= START else 0.0), 0.0


def instant_ramp(t: float) -> tuple[float, float]:
    """0 -> 30 mm/s at once at START: (m, m/s)."""
    return max(0.0, t - START) * RAMP_SPEED, (RAMP_SPEED if t >= START else 0.0)


def drive(
    firmware_config, target: Callable[[float], tuple[float, float]], duration: float, lead: int = 4
) -> tuple[list[float], list[float]]:
    """One node fed SYNC every 5 ms (bus time k x 5 ms, heartbeat every 100 ms) and, with each,
    the time-stamped point `lead` SYNC periods ahead from target(t) -> (m, m/s); returns per
    1 ms step (the step ending at bus time i + 1 ms) the true extension and the firmware's
    following error (m). Raises AssertionError if the node leaves ENABLED."""
    node = LinkNode(1, firmware_config, codec=CODEC, send=lambda msg: None)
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


@dataclass(frozen=True)
class StepResponse:
    """A STEP's response: 10 % reached (s after START), rise time 10-90 % (s), overshoot (a
    share of the step) and steady-state error over the last 0.1 s (m)."""

    t10: float
    rise: float
    overshoot: float
    steady: float


def step_response(actuator: str) -> StepResponse:
    positions, _ = drive(config(actuator), step, 1.0)
    after = positions[round(START * 1000) :]
    t10 = next(i for i, x in enumerate(after) if x >= 0.1 * STEP)
    t90 = next(i for i, x in enumerate(after) if x >= 0.9 * STEP)
    return StepResponse(
        t10=t10 * 1e-3,
        rise=(t90 - t10) * 1e-3,
        overshoot=(max(after) - STEP) / STEP,
        steady=max(abs(x - STEP) for x in positions[-100:]),
    )


@dataclass(frozen=True)
class RampErrors:
    """Following errors at 30 mm/s (m) after an instant start: the largest over the last 0.5 s
    of a 1 s run (`settled`) and from 50 ms after the start on (`from_50ms`), and how long the
    error stays above GOAL (`above_goal`, s); the largest throughout a smooth start
    (`smooth_start`)."""

    settled: float
    from_50ms: float
    above_goal: float
    smooth_start: float


def ramp_errors(actuator: str) -> RampErrors:
    _, instant = drive(config(actuator), instant_ramp, 1.0)
    _, smooth = drive(config(actuator), smooth_ramp, 0.6)
    after = instant[round(START * 1000) :]
    above = [i for i, e in enumerate(after) if abs(e) > GOAL]
    return RampErrors(
        settled=max(abs(e) for e in instant[-500:]),
        from_50ms=max(abs(e) for e in after[50:]),
        above_goal=(above[-1] + 1) * 1e-3 if above else 0.0,
        smooth_start=max(abs(e) for e in smooth),
    )
