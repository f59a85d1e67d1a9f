"""The node's setpoint buffer: time-stamped points of the leg's path, checked for plausibility
as they arrive and interpolated on the node's own clock (CiA 402's interpolated position
mode, with a time on each point).

A point is (bus time us, position m, velocity m/s): times are whole microseconds, as the node's
clock keeps them (firmware_sim/clock.py). The path runs from the present knot (where
the leg's setpoint is, and when) through the buffered points; a point that is not later than
the last one buffered replaces it and everything after it (a new move, a stop). Between two
knots the setpoint is the cubic Hermite through their positions and velocities (or a straight
line). When the clock passes the last knot the buffer has run dry: the caller stops the leg.

A point is refused (and counted by reason) when it cannot be part of a real path from the knot
before it: too late (its time has passed), too far ahead, faster than the velocity limit, or a
jump in position or velocity beyond what that velocity and the acceleration limit allow in the
time between them. A random frame that happens to pass the CRC is refused that way too.
Plain floats only: `sample` runs once per 1 kHz step.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

#: Reasons a point is refused (the node counts them; DIAGNOSTIC reports their sum).
LATE, AHEAD, FAST, JUMP, FULL = "late", "ahead", "fast", "jump", "full"


@dataclass(frozen=True)
class Plausibility:
    """What a real path allows: speed (m/s), acceleration (m/s^2), a slack on positions (m),
    how far ahead of the clock a point may be (us)."""

    velocity: float
    acceleration: float
    jump: float
    max_lead: int


class SetpointBuffer:
    """`knot` = (t us, p m, v m/s) the present setpoint; `points` the buffered future ones, in
    time order."""

    def __init__(self, capacity: int, limits: Plausibility, cubic: bool = True) -> None:
        self.capacity = capacity
        self.limits = limits
        self.cubic = cubic
        self.points: deque[tuple[int, float, float]] = deque()
        self.knot: tuple[int, float, float] = (0, 0.0, 0.0)
        self.last_time = 0  # us, bus time of the last point of the path (the knot's when none is buffered)
        self.received = False  # a point arrived since the buffer was (re)started

    def start(self, now: int, position: float) -> None:
        """Hold `position` (m) from bus time `now` (us), nothing buffered (ENABLE)."""
        self.points.clear()
        self.knot = (now, position, 0.0)
        self.last_time = now
        self.received = False

    def offer(self, t: int, p: float, v: float, now: int) -> str | None:
        """Buffer the point (t us, p m, v m/s) received at bus time `now` (us); None when
        taken, else the reason it was refused."""
        limits = self.limits
        if t <= now:
            return LATE
        if t > now + limits.max_lead:
            return AHEAD
        if v > limits.velocity or v < -limits.velocity:
            return FAST
        points = self.points
        kept = len(points)
        while kept and points[kept - 1][0] >= t:
            kept -= 1
        before = points[kept - 1] if kept else self.knot
        if t <= before[0]:
            return LATE
        dt = (t - before[0]) * 1e-6  # s
        if (
            abs(p - before[1]) > limits.velocity * dt + limits.jump
            or abs(v - before[2]) > limits.acceleration * dt
        ):
            return JUMP
        if kept == len(points) and len(points) >= self.capacity:
            return FULL
        while len(points) > kept:
            points.pop()
        points.append((t, p, v))
        self.last_time = t
        self.received = True
        return None

    def sample(self, now: int) -> tuple[float, float, float] | None:
        """(position m, velocity m/s, acceleration m/s^2) of the path at bus time `now` (us),
        or None when the buffer has run dry (the clock passed the last point). A segment runs
        from its knot (inclusive) to its point (exclusive): at a point, the acceleration is
        the next segment's."""
        points = self.points
        while points and points[0][0] <= now:
            self.knot = points.popleft()
        if not points:
            return None if now > self.knot[0] else (self.knot[1], self.knot[2], 0.0)
        t0, p0, v0 = self.knot
        t1, p1, v1 = points[0]
        s = (now - t0) / (t1 - t0)  # of two ints: correctly rounded, as in C
        h = (t1 - t0) * 1e-6  # s
        if not self.cubic:
            slope = (p1 - p0) / h
            return p0 + slope * ((now - t0) * 1e-6), slope, 0.0
        # cubic Hermite on [t0, t1]: positions p0, p1 and velocities v0, v1 at its ends
        dp = p1 - p0
        a = 2.0 * (p0 - p1) + h * (v0 + v1)
        b = 3.0 * dp - h * (2.0 * v0 + v1)
        position = p0 + s * (h * v0 + s * (b + s * a))
        velocity = v0 + s * (2.0 * b + 3.0 * s * a) / h
        acceleration = (2.0 * b + 6.0 * s * a) / (h * h)
        return position, velocity, acceleration

    def lead(self, now: int) -> int:
        """How far the buffered path reaches beyond `now` (us, >= 0)."""
        reach = self.last_time - now
        return reach if reach > 0 else 0
