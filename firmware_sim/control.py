"""The leg's position loop: PID on the encoder reading with velocity and acceleration
feed-forward, anti-windup and output saturation (docs/firmware.md has the law and its figures)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ControlParams:
    """Gains and limits of the position loop (SI)."""

    kp: float  # 1/s, position error -> velocity demand
    ki: float  # 1/s^2
    kd: float  # 1 (m/s per m/s), on the velocity error
    kff: float  # velocity feed-forward gain (1 = full)
    kaff: float  # s, acceleration feed-forward (about the actuator's lag)
    max_velocity: float  # m/s, velocity demand limit
    u_max: float  # output saturation of the normalised drive command
    integral_limit: float  # m/s, integrator clamp
    integral_band: float  # m, the integrator runs only while |error| is below this
    velocity_filter: float  # s, time constant of the encoder-derivative filter


class PositionLoop:
    """`update(setpoint m, setpoint velocity m/s, measured m) -> u`; `velocity` = estimate, m/s."""

    __slots__ = (
        "_alpha",
        "_dt",
        "_iband",
        "_ilim",
        "_inv_dt",
        "_inv_vr",
        "_kaff",
        "_kd",
        "_kff",
        "_ki_dt",
        "_kp",
        "_last",
        "_umax",
        "_vmax",
        "error",
        "integral",
        "saturated",
        "velocity",
    )

    def __init__(self, params: ControlParams, rated_velocity: float, dt: float, measured: float = 0.0):
        self._dt = dt
        self._inv_dt = 1.0 / dt
        self.velocity = 0.0
        self.integral = 0.0
        self.error = 0.0
        self.saturated = False
        self._last = measured
        self.configure(params, rated_velocity)

    def configure(self, params: ControlParams, rated_velocity: float) -> None:
        """Take new gains/limits without disturbing the loop's state."""
        self._kp = params.kp
        self._ki_dt = params.ki * self._dt
        self._kd = params.kd
        self._kff = params.kff
        self._kaff = params.kaff
        self._vmax = params.max_velocity
        self._umax = params.u_max
        self._ilim = params.integral_limit
        self._iband = params.integral_band
        self._inv_vr = 1.0 / rated_velocity
        self._alpha = 1.0 - math.exp(-self._dt / params.velocity_filter)

    def reset(self, measured: float) -> None:
        """Bumpless start at the measured position: no integral, no velocity history."""
        self.integral = 0.0
        self.error = 0.0
        self.saturated = False
        self.velocity = 0.0
        self._last = measured

    def observe(self, measured: float) -> None:
        """Track the velocity estimate while the loop is not driving (disabled, stopping to rest)."""
        self.velocity += ((measured - self._last) * self._inv_dt - self.velocity) * self._alpha
        self._last = measured

    def update(
        self, setpoint: float, setpoint_velocity: float, measured: float, setpoint_acceleration: float = 0.0
    ) -> float:
        """One control step (m, m/s, m, m/s^2): the drive command u in [-u_max, u_max]."""
        vel = self.velocity
        vel += ((measured - self._last) * self._inv_dt - vel) * self._alpha
        self.velocity = vel
        self._last = measured
        e = setpoint - measured
        self.error = e
        integral = self.integral
        v_cmd = (
            self._kp * e
            + integral
            + self._kd * (setpoint_velocity - vel)
            + self._kff * setpoint_velocity
            + self._kaff * setpoint_acceleration
        )
        vmax = self._vmax
        if v_cmd > vmax:
            v_cmd = vmax
        elif v_cmd < -vmax:
            v_cmd = -vmax
        u = v_cmd * self._inv_vr
        umax = self._umax
        if u > umax:
            u = umax
        elif u < -umax:
            u = -umax
        high = v_cmd >= vmax or u >= umax
        low = v_cmd <= -vmax or u <= -umax
        if -self._iband < e < self._iband and not ((high and e > 0.0) or (low and e < 0.0)):
            integral += self._ki_dt * e
            ilim = self._ilim
            if integral > ilim:
                integral = ilim
            elif integral < -ilim:
                integral = -ilim
            self.integral = integral
        self.saturated = high or low  # a clamped u is at +-umax: high or low
        return u
