"""Streamed target poses (a motion simulator's, a lab program's, at 10-200 Hz): the timeline
piece that follows them, in the control process.

Each point a client streams becomes the target once checked against the reachability model
(one out of reach ends the stream: the platform comes to rest at the last target). The
desired pose follows the newest target one control period at a time, each axis within the
move's speed and acceleration limits (`follow`: the fastest approach that can still stop on
the target), planned a lead ahead of the legs like every other point. Every pose it plans is
checked against the model, and the legs' speed and acceleration between setpoints, before it
is sent: a smoothed pose that fails stops the platform like any refused setpoint. A stream
ends when its client closes it, when no point came for `timeout` s (a client gone), or when a
point is out of reach; its piece then comes to rest at the last target, and its `duration`
becomes finite."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from host.kinematics import leg_lengths
from host.loop.link import CONTROL_PERIOD
from host.reach import Reachability
from host.trajectory import DEFAULT_MAX_LEG_ACCELERATION, DEFAULT_MAX_LEG_VELOCITY, Trajectory
from stewart_common.errors import InputError, JobError

#: Seconds without a point after which a stream ends (the client is taken to be gone).
TIMEOUT = 0.5
TIMEOUT_RANGE = (0.1, 10.0)
#: The rates a client may stream at (Hz).
RATE_RANGE = (10.0, 200.0)
#: Planned poses kept for looking back (s of them: CONTROL_PERIOD each): more than a lead.
HISTORY = 1024
#: Within this (m, rad) of the target and this slow (m/s, rad/s), an axis is at rest on it.
REST_DISTANCE, REST_SPEED = 1e-12, 1e-9


def follow(position, velocity, target, max_velocity, max_acceleration, period: float):
    """One period of each axis's approach to `target`: the velocity changes by at most
    max_acceleration * period toward the fastest speed (at most max_velocity) from which the
    axis can still stop on the target, decelerating at max_acceleration one period at a time
    (the last step lands on it). Returns (position, velocity) a period later; arrays (6,)."""
    error = target - position
    step = max_acceleration * period  # the speed one period's acceleration changes (m/s)
    distance = np.abs(error) / (step * period)  # in units of a * period²
    # at speed u steps it moves u this period, then u-1, u-2, ... to a stop: in all
    # (n+1) u - n(n+1)/2 for n = floor(u); the largest u whose total is `distance`:
    n = np.floor((np.sqrt(1.0 + 8.0 * distance) - 1.0) / 2.0)
    stopping = step * (distance + n * (n + 1) / 2) / (n + 1)
    wanted = np.sign(error) * np.minimum(max_velocity, stopping)
    change = max_acceleration * period
    velocity = np.clip(wanted, velocity - change, velocity + change)
    position = position + velocity * period
    rest = (np.abs(target - position) <= REST_DISTANCE) & (np.abs(velocity) <= REST_SPEED)
    return np.where(rest, target, position), np.where(rest, 0.0, velocity)


class Stream(Trajectory):
    """A timeline piece from `start_pose` (where the timeline rests, s 0 on the control grid)
    following the targets given to `point`, checked with `model`; `max_velocity` and
    `max_acceleration` (6,) per axis. `ended` is '' while it is open, then why it ended;
    `duration` is inf until it has come to rest after that."""

    source = "stream"

    def __init__(self, number: int, start_pose, model: Reachability, max_velocity, max_acceleration) -> None:
        self.number, self.model = number, model
        self.max_velocity, self.max_acceleration = np.asarray(max_velocity), np.asarray(max_acceleration)
        self.duration = math.inf
        self.target = np.asarray(start_pose, dtype=float).copy()
        self.points = 0
        self.ended = ""
        self._first_pose = self.target.copy()
        self._poses: deque[np.ndarray] = deque([self.target.copy()], maxlen=HISTORY)
        self._velocities: deque[np.ndarray] = deque([np.zeros(6)], maxlen=HISTORY)
        self._count = 1  # poses planned: pose k is at time k * CONTROL_PERIOD
        self._legs = deque([leg_lengths(model.geometry, self.target)] * 2, maxlen=2)

    @property
    def start(self) -> np.ndarray:
        return self._first_pose.copy()

    @property
    def end(self) -> np.ndarray:
        """Where it comes to rest if no other point comes: the newest target."""
        return self.target.copy()

    def point(self, pose) -> None:
        """A new target (6,), home convention; InputError if it is out of reach (the stream is
        left as it was: the caller ends it)."""
        pose = np.asarray(pose, dtype=float)
        found = self.model.check(pose)
        if not found:
            raise InputError(f"stream: point {self.points + 1}: out of reach: {found}")
        self.target = pose
        self.points += 1

    def finish(self, reason: str) -> None:
        """No more targets: it comes to rest at the newest one."""
        self.ended = self.ended or reason

    @property
    def at_rest(self) -> bool:
        """Whether it has ended and its last planned pose rests on the target."""
        return math.isfinite(self.duration)

    def _plan_until(self, count: int) -> None:
        """Plan poses up to index count - 1, each checked before it can be sent."""
        while self._count < count and not self.at_rest:
            position, velocity = follow(
                self._poses[-1],
                self._velocities[-1],
                self.target,
                self.max_velocity,
                self.max_acceleration,
                CONTROL_PERIOD,
            )
            self._check(position)
            self._poses.append(position)
            self._velocities.append(velocity)
            self._count += 1
            if self.ended and np.array_equal(position, self.target) and not velocity.any():
                self.duration = (self._count - 1) * CONTROL_PERIOD

    def _check(self, pose: np.ndarray) -> None:
        """The pose planned next against the model, and the legs' speed and acceleration from
        the two planned before it; JobError (the platform stops) if a limit is broken."""
        t = self._count * CONTROL_PERIOD
        found = self.model.check(pose)
        if not found:
            raise JobError(f"stream: t={t:.3f} s: the smoothed pose leaves the workspace: {found}")
        lengths = leg_lengths(self.model.geometry, pose)
        before, last = self._legs
        speed = np.abs(lengths - last) / CONTROL_PERIOD
        acceleration = np.abs(lengths - 2 * last + before) / CONTROL_PERIOD**2
        for name, values, bound, unit in (
            ("velocity", speed, DEFAULT_MAX_LEG_VELOCITY, "m/s"),
            ("acceleration", acceleration, DEFAULT_MAX_LEG_ACCELERATION, "m/s²"),
        ):
            if values.max() > bound * (1 + 1e-9):
                leg = int(np.argmax(values))
                raise JobError(
                    f"stream: t={t:.3f} s: leg {leg + 1} {name} {values[leg]:.4g} {unit} beyond "
                    f"max_leg_{name} {bound:.4g} {unit}"
                )
        self._legs.append(lengths)

    def _sample(self, index: int, derivative: int) -> np.ndarray:
        """Planned pose (or rate) `index`, planning up to it; the oldest kept for earlier ones."""
        self._plan_until(index + 1)
        index = min(index, self._count - 1)
        kept = self._poses if derivative == 0 else self._velocities
        return kept[max(0, index - (self._count - len(kept)))]

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        out = np.empty((len(times), 6))
        for row, t in enumerate(times):
            steps = t / CONTROL_PERIOD
            below = math.floor(steps + 1e-6)
            share = steps - below
            if share < 1e-6 or derivative == 1:
                out[row] = self._sample(below, derivative)
            else:
                low, high = self._sample(below, 0), self._sample(below + 1, 0)
                out[row] = low + share * (high - low)
        return out


def stream_settings(rate, timeout) -> tuple[float, float]:
    """(rate Hz, timeout s) of a stream a client opens, checked: InputError naming the field."""
    for name, value in (("rate", rate), ("timeout", timeout)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{name}: expected a number, got {value!r}")
    if not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:
        raise InputError(f"rate: expected {RATE_RANGE[0]:g}..{RATE_RANGE[1]:g} Hz, got {rate:g}")
    if not TIMEOUT_RANGE[0] <= timeout <= TIMEOUT_RANGE[1]:
        raise InputError(f"timeout: expected {TIMEOUT_RANGE[0]:g}..{TIMEOUT_RANGE[1]:g} s, got {timeout:g}")
    if timeout < 2.0 / rate:
        raise InputError(f"timeout: {timeout:g} s is less than two periods of the rate {rate:g} Hz")
    return float(rate), float(timeout)
