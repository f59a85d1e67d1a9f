"""Motion profiles the node generates itself: homing to a target and the controlled stop.

Pure functions of floats (m, m/s, m/s^2, s), one call per control step.
"""

from __future__ import annotations

import math


def approach(
    position: float, velocity: float, target: float, speed: float, accel: float, dt: float
) -> tuple[float, float, bool]:
    """One step of a trapezoidal move toward target: speed <= `speed`, |dv/dt| <= `accel`.

    Returns (position, velocity, arrived); on arrival position == target and velocity == 0.
    """
    distance = target - position
    reachable = math.sqrt(2.0 * accel * abs(distance))
    wanted = min(speed, reachable)
    if distance < 0.0:
        wanted = -wanted
    dv = accel * dt
    if wanted > velocity + dv:
        velocity += dv
    elif wanted < velocity - dv:
        velocity -= dv
    else:
        velocity = wanted
    step = velocity * dt
    if abs(step) >= abs(distance) and (distance == 0.0 or (step > 0.0) == (distance > 0.0)):
        return target, 0.0, True
    if abs(distance) < 1e-9 and abs(velocity) <= dv:
        return target, 0.0, True
    return position + step, velocity, False


def brake(position: float, velocity: float, decel: float, dt: float) -> tuple[float, float]:
    """One step of a stop at constant deceleration: (position, velocity), velocity -> 0."""
    dv = decel * dt
    if velocity > dv:
        velocity -= dv
    elif velocity < -dv:
        velocity += dv
    else:
        velocity = 0.0
    return position + velocity * dt, velocity
