"""A move that retargets the motion in progress instead of queuing after it (the dashboard's
jog: twenty quick clicks must not leave the platform climbing after the last one).

The control process names a time `at` a lead and SPLICE_MARGIN ahead (on the control grid)
and the setpoints there; the web process plans an Approach from that pose, at the speed the
setpoints have there, to rest at the new goal, each axis within the move's speed and
acceleration limits (host.serve.stream.follow, the smoothing a stream uses), and checks it
whole. The control process checks that it takes over exactly where its own timeline is at
`at`, re-checks it like every move, and splices it in only if `at` has not been planned yet.
A relative retarget is added to where the platform can come to rest from `at`: a click moves
the goal one step beyond where the platform could stop, never further."""

from __future__ import annotations

import numpy as np

from host.loop.link import CONTROL_PERIOD
from host.serve.stream import follow
from host.trajectory import MAX_DURATION, Trajectory
from stewart_common.errors import InputError

#: Seconds between the first point not yet planned and the time a retarget takes over: a
#: hop to the web process and back, its planning and check (a jog: 5-15 ms), and the control
#: process's re-check (a few cycles). A retarget checked too late for it is planned again
#: with twice the margin (a loaded machine, a long approach), up to MAX_SPLICE_MARGIN.
SPLICE_MARGIN = 0.15
MAX_SPLICE_MARGIN = 2.4
#: How the control process's refusal of a retarget checked too late begins.
TOO_LATE = "move: retarget checked too late to take over"
#: The motions a retarget may replace while they run (a wave, a trajectory or a stream runs
#: to its end): moves and earlier retargets.
RETARGETABLE = ("move", "retarget")


class Approach(Trajectory):
    """From `start`, moving as the setpoint before it (`previous`, one control period
    earlier) says, to rest at `goal`: the poses of host.serve.stream.follow one control period
    apart, straight lines between. Its times run from -CONTROL_PERIOD (`previous`), so the
    motion check (host.trajectory.motion_checks) sees the legs' speed and acceleration across
    the junction with the motion it takes over from."""

    source = "retarget"

    def __init__(self, previous, start, goal, max_velocity, max_acceleration) -> None:
        self.previous = np.asarray(previous, dtype=float).copy()
        position = np.asarray(start, dtype=float).copy()
        goal = np.asarray(goal, dtype=float)
        velocity = (position - self.previous) / CONTROL_PERIOD
        poses = [self.previous, position]
        for _ in range(int(MAX_DURATION / CONTROL_PERIOD)):
            if np.array_equal(position, goal) and not velocity.any():
                break
            position, velocity = follow(
                position, velocity, goal, max_velocity, max_acceleration, CONTROL_PERIOD
            )
            poses.append(position)
        else:
            raise InputError(f"move: retarget: does not come to rest within {MAX_DURATION:g} s")
        self.duration = (len(poses) - 2) * CONTROL_PERIOD
        # row k at t = (k - 1) * CONTROL_PERIOD, and the goal once more: the end is exact
        self._poses = np.array([*poses, position])

    def _clamp(self, times) -> np.ndarray:
        return np.clip(np.asarray(times, dtype=float).reshape(-1), -CONTROL_PERIOD, self.duration)

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        steps = times / CONTROL_PERIOD + 1.0
        below = np.minimum(np.floor(steps + 1e-9).astype(int), len(self._poses) - 2)
        low, high = self._poses[below], self._poses[below + 1]
        if derivative == 1:
            return (high - low) / CONTROL_PERIOD
        return low + (steps - below)[:, None] * (high - low)


def stopping_point(previous, start, max_acceleration) -> np.ndarray:
    """Where each axis comes to rest from `start`, moving as from `previous` one control period
    before, braking at max_acceleration (6,): start + v|v| / 2a."""
    velocity = (np.asarray(start, dtype=float) - np.asarray(previous, dtype=float)) / CONTROL_PERIOD
    return np.asarray(start, dtype=float) + velocity * np.abs(velocity) / (2.0 * np.asarray(max_acceleration))


def splice_time(earliest: float, margin=SPLICE_MARGIN) -> float:
    """The time (timeline s) a retarget asked for now takes over: `margin` s (SPLICE_MARGIN ..
    MAX_SPLICE_MARGIN) after the first point not yet planned (`earliest`), rounded up to the
    control grid; InputError naming the margin out of range."""
    if (
        isinstance(margin, bool)
        or not isinstance(margin, (int, float))
        or not SPLICE_MARGIN <= margin <= MAX_SPLICE_MARGIN
    ):
        raise InputError(f"margin: expected {SPLICE_MARGIN:g}..{MAX_SPLICE_MARGIN:g} s, got {margin!r}")
    return float(np.ceil((earliest + margin) / CONTROL_PERIOD - 1e-9) * CONTROL_PERIOD)
