"""The data recorder, in the control process: rows of chosen telemetry columns (the names and
units of run's telemetry CSV, host.telemetry.csvlog) at up to the control rate, for a window of
the timeline's time (a move's, a wave's, or `duration` s from now), handed to the web process
through the channel in chunks (host.serve.recordings keeps them there).

The 200 Hz loop does no I/O for it: each cycle fills one row of a preallocated array per
recording (a few microseconds); a full chunk is copied onto the channel's queue, whose
feeder thread sends it. Node states are recorded as their NodeState numbers (NaN unknown)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from host.telemetry.csvlog import LEG_GROUPS, POSE_GROUPS, leg_columns, pose_columns, telemetry_columns
from protocol.enums import NodeState
from protocol.frames import SYNC_RATE
from stewart_common.errors import InputError

#: Every column a recording may hold, in the telemetry CSV's order (true_* with serve --sim).
COLUMNS = telemetry_columns(has_truth=True)
#: Rows a chunk holds before it is sent (1 s at 200 Hz); the rest is sent when the window ends.
CHUNK_ROWS = 200
#: Recordings that may run at once.
MAX_RECORDINGS = 4
#: The most values (rows times columns) one recording may hold: 240 MB in the web process;
#: 10 min of every column at 200 Hz is 8.8 M.
MAX_VALUES = 30_000_000
#: Seconds a recording made with a motion goes on after it ends (the platform settling).
TAIL = 0.5
STATE_CODES = {state.name: float(state.value) for state in NodeState}


def _slot(first: str, count: int = 6) -> slice:
    start = COLUMNS.index(first)
    return slice(start, start + count)


#: Where each of write's values goes in a row of COLUMNS, in write's order.
SLOTS = [
    _slot(name, {"t_s": 1, "measured_t_s": 1, "limited_translation": 2}.get(name, 6))
    for name in ("t_s", "desired_x_m", "measured_x_m", "measured_t_s", "commanded_x_m", "correction_x_m")
    + ("residual_x_m", "limited_translation", "true_x_m", "commanded_s1_m", "reported_s1_m")
    + ("following_error_s1_m", "state1")
]


def columns_of(signals, has_truth: bool, field: str = "signals") -> list[str]:
    """The columns a list of signals names: t_s first, then each column name (desired_x_m) or
    group (desired, measured with measured_t_s, reported_s or reported, following_error,
    state: its columns), in the telemetry's order;
    None or [] means every column. InputError naming an unknown signal or true_* without
    the simulated truth."""
    available = [c for c in COLUMNS if has_truth or not c.startswith("true_")]
    if not signals:
        return available
    if isinstance(signals, str) or not all(isinstance(s, str) for s in signals):
        raise InputError(f"{field}: expected a list of column or group names, got {signals!r}")
    groups = {g: pose_columns(g) for g in POSE_GROUPS} | {g: leg_columns(g) for g in LEG_GROUPS}
    groups["measured"].append("measured_t_s")
    groups["state"] = [f"state{i}" for i in range(1, 7)]
    chosen = {"t_s"}
    for signal in signals:
        names = groups.get(signal) or groups.get(f"{signal}_s") or [signal]
        for name in names:
            if name not in COLUMNS:
                raise InputError(
                    f"{field}: {signal}: unknown (a telemetry column such as desired_x_m, or a group: "
                    f"{', '.join(groups)})"
                )
            if name not in available:
                raise InputError(
                    f"{field}: {signal}: the true pose is known only in simulation (serve --sim)"
                )
        chosen.update(names)
    return [c for c in COLUMNS if c in chosen]


def decimation(rate, field: str = "rate") -> int:
    """Cycles per recorded row for `rate` Hz (None: every cycle); InputError unless the
    control rate divided by a whole number."""
    if rate is None:
        return 1
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate <= SYNC_RATE:
        raise InputError(f"{field}: expected (0, {SYNC_RATE:g}] Hz, got {rate!r}")
    every = round(SYNC_RATE / rate)
    if not math.isclose(SYNC_RATE / every, rate, rel_tol=1e-6):
        raise InputError(
            f"{field}: expected the control rate {SYNC_RATE:g} Hz divided by a whole number "
            f"({', '.join(f'{SYNC_RATE / k:g}' for k in (1, 2, 4, 5, 10, 20))}, ...), got {rate:g}"
        )
    return every


class Recording:
    """One recording: `columns`, one row every `every` cycles of the loop for timeline times
    in [start, end) (s); `rows` taken so far."""

    def __init__(self, number: int, columns: list[str], every: int, start: float, end: float) -> None:
        rows = math.ceil((end - start) * SYNC_RATE / every) + 1
        if rows * len(columns) > MAX_VALUES:
            raise InputError(
                f"record: {rows} rows of {len(columns)} columns is more than {MAX_VALUES:,} values; "
                "record fewer signals, at a lower rate or for less time"
            )
        self.number, self.columns, self.every, self.start, self.end = number, columns, every, start, end
        self.index = np.array([COLUMNS.index(c) for c in columns])
        self.rows = 0
        self.cycles = 0  # loop cycles seen within the window
        self.buffer = np.empty((CHUNK_ROWS, len(columns)))  # the chunk being filled
        self.filled = 0

    def describe(self) -> dict:
        return {
            "recording": self.number,
            "columns": self.columns,
            "rate": SYNC_RATE / self.every,
            "start": self.start,
            "end": self.end,
        }


class Recorder:
    """The telemetry sink of serve's recordings (ClosedLoop.recorder): `write` takes a row as
    the telemetry CSV does; `start(...)` begins a recording, `stop_all(reason)` ends every
    one. `publish(kind, data)` sends chunks: {"recording", "first", "rows"} and, at the end,
    {"recording", "done": True, "rows", "cycles", "reason"}."""

    def __init__(self, publish, has_truth: bool) -> None:
        self.publish, self.has_truth = publish, has_truth
        self.active: list[Recording] = []
        self._numbers = itertools.count(1)
        self._row = np.full(len(COLUMNS), np.nan)

    def check(self, signals, rate, duration: float) -> Recording:
        """The recording `start` would begin for `duration` s (not started); InputError if it
        cannot (a signal unknown, a rate, too many values, too many recordings)."""
        if len(self.active) >= MAX_RECORDINGS:
            raise InputError(f"record: {MAX_RECORDINGS} recordings are running already; wait for one to end")
        return Recording(0, columns_of(signals, self.has_truth), decimation(rate), 0.0, duration)

    def start(self, signals, rate, start: float, end: float) -> Recording:
        """A recording of `signals` at `rate` Hz over timeline times [start, end) (s)."""
        checked = self.check(signals, rate, end - start)
        recording = Recording(next(self._numbers), checked.columns, checked.every, start, end)
        self.active.append(recording)
        self.publish("recording", {**recording.describe(), "begin": True})
        return recording

    def write(
        self,
        t,
        desired,
        measured,
        commanded,
        correction,
        commanded_extensions,
        reported_extensions,
        states,
        true=None,
        measured_at=None,
        following=None,
        correction_state=None,
    ) -> None:
        if not self.active:
            return
        row = self._row
        state = correction_state
        values = (
            t,
            desired,
            measured,
            measured_at,
            commanded,
            correction,
            None if state is None else state.residual,
            None if state is None else (state.limited_translation, state.limited_rotation),
            true,
            commanded_extensions,
            reported_extensions,
            following,
            [STATE_CODES.get(s, np.nan) for s in states],
        )
        for slot, value in zip(SLOTS, values):
            row[slot] = np.nan if value is None else value
        for recording in list(self.active):
            if t >= recording.end - 1e-9:
                self._finish(recording, "")
            elif t >= recording.start - 1e-9:
                if recording.cycles % recording.every == 0:
                    recording.buffer[recording.filled] = row[recording.index]
                    recording.filled += 1
                    recording.rows += 1
                    if recording.filled == CHUNK_ROWS:
                        self._send(recording)
                recording.cycles += 1

    def stop_all(self, reason: str) -> None:
        """End every recording (the platform stopped: the loop records nothing more)."""
        for recording in list(self.active):
            self._finish(recording, reason)

    def _send(self, recording: Recording) -> None:
        rows = recording.buffer[: recording.filled].copy()
        self.publish(
            "recording", {"recording": recording.number, "first": recording.rows - len(rows), "rows": rows}
        )
        recording.filled = 0

    def _finish(self, recording: Recording, reason: str) -> None:
        if recording.filled:
            self._send(recording)
        self.active.remove(recording)
        self.publish(
            "recording",
            {
                "recording": recording.number,
                "done": True,
                "rows": recording.rows,
                "cycles": recording.cycles,
                "reason": reason,
            },
        )
