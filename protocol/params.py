"""The parameters a host may read and write over PARAM_REQUEST: unit and the bounds a write
must respect (protocol/SPEC.md's table). The bounds keep a write over CAN from switching a
protection off (a 1e6 s heartbeat timeout, a 1 km following-error limit); a node's
configuration file is held to the same bounds (firmware_sim.config)."""

from __future__ import annotations

from protocol.enums import Param

#: Param -> (unit, lowest, highest value a write may set), SI units.
WRITE_BOUNDS: dict[Param, tuple[str, float, float]] = {
    Param.POSITION_GAIN: ("1/s", 1.0, 1000.0),
    Param.VELOCITY_FEED_FORWARD: ("1", 0.0, 2.0),
    Param.FOLLOWING_ERROR_LIMIT: ("m", 0.0005, 0.05),
    Param.VELOCITY_LIMIT: ("m/s", 0.001, 0.3),  # within SETPOINT.Velocity's +-0.32 m/s
    Param.STROKE_MIN: ("m", -0.524, 0.524),
    Param.STROKE_MAX: ("m", -0.524, 0.524),
    Param.DECELERATION: ("m/s^2", 0.1, 20.0),
    Param.HOMING_SPEED: ("m/s", 0.001, 0.1),
    Param.HOST_HEARTBEAT_TIMEOUT: ("s", 0.15, 1.0),
    Param.SETPOINT_TIMEOUT: ("s", 0.01, 1.0),
    Param.E2E_ERROR_LIMIT: ("frames", 1, 100),
}


def write_allowed(param: Param, value: float) -> bool:
    """True if a write of `value` to `param` is within its bounds."""
    _, low, high = WRITE_BOUNDS[param]
    return low <= value <= high
