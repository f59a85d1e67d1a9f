"""The per-cycle telemetry CSV: columns with their units, a writer that loses nothing on a
stop (flushed at least every second of data and on close, close safe from a signal
handler's path), and a reader for plots and tests."""

from __future__ import annotations

import csv
import math
import os
import threading
from pathlib import Path
from typing import TextIO

import numpy as np

from host.kinematics import POSE_AXES
from stewart_common.errors import InputError

#: Units of the six pose axes in files (SI).
AXIS_UNITS = ("m", "m", "m", "rad", "rad", "rad")
#: Pose groups in the CSV, in column order; "true" only in simulation. "residual": what the
#: correction left uncorrected (host.loop.correction.CorrectionState; NaN in open loop).
POSE_GROUPS = ("desired", "measured", "commanded", "correction", "residual", "true")
#: The column of the measured pose's exposure time (s, the rows' clock).
EXPOSURE_COLUMN = "measured_t_s"
#: Whether the correction's size limit cut its translation and its rotation (1/0; NaN in open loop).
LIMITED_COLUMNS = ("limited_translation", "limited_rotation")
#: Seconds of data between forced flushes of the CSV.
FLUSH_EVERY = 1.0


#: Groups of six extensions (m), one per leg, in column order: commanded, reported (STATUS's
#: 1 um position) and the following error (the setpoint in effect when STATUS read the
#: position, minus it: finer than STATUS's own 10 um FollowingError).
LEG_GROUPS = ("commanded_s", "reported_s", "following_error_s")


def pose_columns(group: str) -> list[str]:
    """A pose group's six column names: desired_x_m, ..., desired_theta_rad."""
    return [f"{group}_{axis}_{unit}" for axis, unit in zip(POSE_AXES, AXIS_UNITS)]


def leg_columns(group: str) -> list[str]:
    """A leg group's six column names: commanded_s1_m, ..., commanded_s6_m."""
    return [f"{group}{i}_m" for i in range(1, 7)]


def telemetry_columns(has_truth: bool) -> list[str]:
    """The CSV header: names carry their units (t_s, desired_x_m, ..., state1). After the
    measured pose, measured_t_s: when its images were exposed (the row's time base, s)."""
    columns = ["t_s"]
    for group in POSE_GROUPS:
        if has_truth or group != "true":
            columns += pose_columns(group) + ([EXPOSURE_COLUMN] if group == "measured" else [])
    columns += LIMITED_COLUMNS
    for group in LEG_GROUPS:
        columns += leg_columns(group)
    columns += [f"state{i}" for i in range(1, 7)]
    return columns


class TelemetryCsv:
    """One row per control cycle: time (s), desired, measured (NaN when no measurement this
    row) with its exposure time (s, the rows' clock: what it is to be compared with), commanded
    pose, correction, the residual it left, true pose (simulation only), whether the
    correction's size limit cut its translation and its rotation (1/0; NaN in open loop), six
    commanded and six reported extensions and six following errors (m), six node states.
    Usable as a context manager; `write` may be called from several threads; after `close`
    further rows are counted in `dropped`."""

    def __init__(self, path: str | os.PathLike, has_truth: bool):
        self.path = Path(path)
        self.has_truth = has_truth
        self.columns = telemetry_columns(has_truth)
        try:
            self._file: TextIO | None = self.path.open("w", newline="", encoding="utf-8")
            self._writer = csv.writer(self._file)
            self._writer.writerow(self.columns)
            self._file.flush()
        except OSError as exc:
            opened = getattr(self, "_file", None)
            if opened is not None:
                try:
                    opened.close()  # its descriptor is closed even when the last flush fails
                except OSError:
                    pass
            raise InputError(f"{self.path}: cannot write telemetry: {exc.strerror or exc}") from None
        self._lock = threading.RLock()
        self._last_flush: float | None = None
        self._close_pending = False
        self.rows = 0
        self.dropped = 0

    def write(
        self,
        t: float,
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
        """Append one row. measured / its exposure time measured_at (s) / true /
        reported_extensions / following (errors, m) / correction_state (a CorrectionState)
        may be None (written as NaN); states are six names or numbers."""
        self.write_row(
            self.format_row(
                t,
                desired,
                measured,
                commanded,
                correction,
                commanded_extensions,
                reported_extensions,
                states,
                true,
                measured_at,
                following,
                correction_state,
            )
        )

    def format_row(
        self,
        t: float,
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
    ) -> list[str]:
        """One row as text, from values that may change after the call (write's arguments)."""
        state = correction_state
        values = [float(t), *_values(desired, 6), *_values(measured, 6)]
        values.append(math.nan if measured_at is None else float(measured_at))
        residual = None if state is None else state.residual
        for pose in [commanded, correction, residual] + ([true] if self.has_truth else []):
            values += _values(pose, 6)
        values += _limited_values(state)
        values += _values(commanded_extensions, 6) + _values(reported_extensions, 6) + _values(following, 6)
        row = [repr(v) if math.isfinite(v) else "nan" for v in values]  # one pass: a call per value costs
        row += [str(s) for s in (list(states) + [""] * 6)[:6]]
        return row

    def write_row(self, row: list[str]) -> None:
        """Append a row made by format_row; flushed at least every FLUSH_EVERY s of data."""
        t = float(row[0])
        with self._lock:
            handle = self._file
            if handle is None or self._close_pending:
                self.dropped += 1
                return
            try:
                self._writer.writerow(row)
                self.rows += 1
                if self._last_flush is None or not t - self._last_flush < FLUSH_EVERY:
                    handle.flush()
                    self._last_flush = t
            except ValueError:  # closed underneath us (a signal handler's close)
                self.dropped += 1
            if self._close_pending:  # a signal handler asked to close in the middle of this row
                self.close()

    def close(self) -> None:
        """Flush and close; idempotent. Safe from a signal handler: it takes no lock, and when
        the signal lands inside a buffered write (the file cannot be flushed re-entrantly) the
        close is finished by that write as soon as its row is complete; later rows are dropped."""
        handle = self._file
        if handle is None:
            return
        try:
            handle.flush()
        except RuntimeError:  # re-entrant call inside the interrupted write
            self._close_pending = True
            return
        except (OSError, ValueError):
            pass
        self._file = None
        try:
            os.fsync(handle.fileno())
        except (OSError, ValueError):
            pass
        handle.close()

    @property
    def closed(self) -> bool:
        return self._file is None or self._close_pending

    def __enter__(self) -> TelemetryCsv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _values(values, count: int) -> list[float]:
    """`count` plain floats (NaN for None): float() of a numpy scalar costs more."""
    if values is None:
        return [math.nan] * count
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape != (count,):
        raise ValueError(f"telemetry: expected {count} values, got {values.shape[0]}")
    return values.tolist()


def _limited_values(state) -> list[float]:
    """The LIMITED_COLUMNS of a CorrectionState (1.0/0.0), NaN for None (open loop)."""
    if state is None:
        return [math.nan, math.nan]
    return [float(state.limited_translation), float(state.limited_rotation)]


def telemetry_header(path: str | os.PathLike) -> list[str]:
    """The column names of a telemetry CSV (its first row), read alone."""
    with Path(path).open(newline="", encoding="utf-8", errors="replace") as handle:
        return next(csv.reader(handle), [])


def recording_csv(data: dict) -> str:
    """A recording ({column: array}, t_s first, the telemetry's names) as the text of a CSV
    that read_telemetry reads: numbers as repr (every bit kept), NaN as nan, states as names."""
    columns = list(data)
    cells = [
        [str(v) for v in data[name]]
        if name.startswith("state")
        else ["nan" if not math.isfinite(v) else repr(v) for v in np.asarray(data[name], float).tolist()]
        for name in columns
    ]
    lines = [",".join(columns)] + [",".join(row) for row in zip(*cells)]
    return "\n".join(lines) + "\n"


def incomplete_rows(path: str | os.PathLike) -> list[int]:
    """Line numbers of the rows of a telemetry CSV that read_telemetry leaves out: fields
    not as many as the header's (a file cut off mid-row)."""
    with Path(path).open(newline="", encoding="utf-8", errors="replace") as handle:
        reader = csv.reader(handle)
        header = next(reader, [])
        return [reader.line_num for row in reader if len(row) != len(header)]


def read_telemetry(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A telemetry CSV back as {column: array}; pose groups also as (N, 6) under their group
    name ("desired", ...), extensions as "commanded_s" / "reported_s" / "following_error_s"
    (N, 6); rows with too
    few or too many fields are left out (incomplete_rows names them)."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    if not rows or rows[0][:1] != ["t_s"]:
        raise InputError(f"{path}: row 1: expected a telemetry header starting with t_s")
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    columns = list(zip(*body)) or [()] * len(header)  # transposed in one pass
    data: dict[str, np.ndarray] = {}
    for name, cells in zip(header, columns):
        if name.startswith("state"):
            data[name] = np.array(cells, dtype=object)
            continue
        try:
            data[name] = np.array(cells, dtype=float)
        except ValueError:
            raise InputError(f"{path}: column {name}: expected numbers") from None
    groups = [(g, pose_columns(g)) for g in POSE_GROUPS] + [(g, leg_columns(g)) for g in LEG_GROUPS]
    for group, names in groups:
        if all(n in data for n in names):
            data[group] = np.column_stack([data[n] for n in names]) if body else np.zeros((0, 6))
    return data
