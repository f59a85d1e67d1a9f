"""The serving controller's desired pose over time: a hold at one pose, then moves appended
one after another as clients ask, each a rest-to-rest trajectory the controller checked whole
(a move, a trajectory with its lead-in, a wave), or a stream (host.serve.stream), last; a
retarget (host.serve.retarget) replaces the moves from a time on. Times are the closed loop's
trajectory time (s); poses home convention (m, rad)."""

from __future__ import annotations

import bisect
import math

import numpy as np

from host.trajectory import Trajectory, hold
from stewart_common.errors import InputError

#: Largest distance (m or rad) between the end of the timeline and a move's start.
JOIN_TOLERANCE = 1e-9


class Timeline(Trajectory):
    """A trajectory without end: at `pose` until the first move, each move starting where
    and after the one before ends, at rest after the last. `sequence` counts the moves."""

    duration = math.inf
    source = "serve"

    def __init__(self, pose) -> None:
        self._starts: list[float] = [0.0]
        self._pieces: list[Trajectory] = [hold(pose, 0.0)]
        self.sequence = 0

    @property
    def end(self) -> np.ndarray:
        """The pose the timeline comes to rest at after its last move."""
        return self._pieces[-1].end

    @property
    def end_time(self) -> float:
        """When the last move ends (s): inf while a stream (host.serve.stream) is open."""
        return self._starts[-1] + self._pieces[-1].duration

    def append(self, move: Trajectory, earliest: float, grid: float | None = None) -> float:
        """Run `move` (checked whole by the caller: host.serve.controller re-checks every move
        it is handed) from the later of `earliest` and the end of the last move (rounded up to
        a whole number of `grid` s, when given: a stream plans on the loop's grid of points);
        returns its start time (s). InputError if it does not start at `end`."""
        jump = float(np.max(np.abs(move.start - self.end)))
        if jump > JOIN_TOLERANCE:
            raise InputError(
                f"move: starts {jump:.3g} away from where the platform comes to rest; plan it again"
            )
        start = max(earliest, self.end_time)
        if grid is not None:
            start = math.ceil(start / grid - 1e-9) * grid
        self._starts.append(start)
        self._pieces.append(move)
        self.sequence += 1
        return start

    def running_from(self, t: float) -> list[Trajectory]:
        """The pieces not ended by time t (s): the one in progress and those queued after it."""
        return [piece for start, piece in zip(self._starts, self._pieces) if start + piece.duration > t]

    def splice(self, move: Trajectory, at: float) -> None:
        """Run `move` from time `at` (s) instead of what the timeline does from then on (a
        retarget, host.serve.retarget: checked whole by the caller, taking over at the speed
        the timeline has there); InputError if it does not start where the timeline is at `at`."""
        jump = float(np.max(np.abs(move.start - self.sample(at))))
        if jump > JOIN_TOLERANCE:
            raise InputError(
                f"move: takes over {jump:.3g} away from where the platform is then; plan it again"
            )
        keep = bisect.bisect_left(self._starts, at)  # the pieces begun before `at`
        del self._starts[keep:], self._pieces[keep:]
        self._starts.append(at)
        self._pieces.append(move)
        self.sequence += 1

    def moving_at(self, t: float) -> bool:
        """Whether a move is in progress or still to come at time t (s); a timeline without
        moves holds (also before its time 0, during the lead after an enable)."""
        return self.sequence > 0 and t < self.end_time

    def forget_before(self, t: float) -> None:
        """Drop the moves that ended before time t (s), so a day of moves does not pile up."""
        keep = max(bisect.bisect_right(self._starts, t) - 1, 0)
        del self._starts[:keep], self._pieces[:keep]

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        out = np.empty((len(times), 6))
        for k, t in enumerate(times):
            index = max(bisect.bisect_right(self._starts, t) - 1, 0)
            local = np.array([t - self._starts[index]])
            piece = self._pieces[index]
            out[k] = piece.sample_many(local)[0] if derivative == 0 else piece.velocity_many(local)[0]
        return out
