"""Logs that a day of serving cannot let fill the disk: the telemetry CSV and the CAN log
written in numbered parts (telemetry-0001.csv, can-0001.log, ...), a new part after a number
of rows or frames, only the newest parts kept."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Generic, TypeVar

import can

from host.telemetry.canlog import open_can_log
from host.telemetry.csvlog import TelemetryCsv

#: Telemetry rows per part: 5 min at 200 Hz (about 35 MB).
TELEMETRY_PART_ROWS = 60_000
#: CAN frames per part: about 5 min of steady holding (about 40 MB).
CAN_PART_FRAMES = 1_000_000
#: Parts kept of each log: the last hour.
PARTS_KEPT = 12

Part = TypeVar("Part")


class Parts(Generic[Part]):
    """Numbered files directory/stem-NNNN.suffix opened by `open_part(path)`; `next()` closes
    the current one with `close_part`, opens the next and deletes all but the newest `keep`."""

    def __init__(
        self,
        directory: Path,
        stem: str,
        suffix: str,
        open_part: Callable[[Path], Part],
        close_part: Callable[[Part], None],
        keep: int = PARTS_KEPT,
    ) -> None:
        self.directory, self.stem, self.suffix, self.keep = Path(directory), stem, suffix, keep
        self._open, self._close = open_part, close_part
        self.number = 0
        self.current: Part | None = None
        self.next()

    def path(self, number: int) -> Path:
        return self.directory / f"{self.stem}-{number:04d}{self.suffix}"

    def next(self) -> None:
        if self.current is not None:
            self._close(self.current)
        self.number += 1
        self.current = self._open(self.path(self.number))
        old = self.path(self.number - self.keep)
        if self.number > self.keep and old.exists():
            old.unlink()

    def close(self) -> None:
        if self.current is not None:
            self._close(self.current)
            self.current = None


class RotatingTelemetry:
    """TelemetryCsv's `write` over parts of `part_rows` rows; `rows` counts them all."""

    def __init__(
        self,
        directory: Path,
        has_truth: bool = False,
        part_rows: int = TELEMETRY_PART_ROWS,
        keep: int = PARTS_KEPT,
    ) -> None:
        self.part_rows = part_rows
        self.rows = 0
        self._parts = Parts(
            directory,
            "telemetry",
            ".csv",
            lambda path: TelemetryCsv(path, has_truth),
            TelemetryCsv.close,
            keep,
        )

    def write(self, *row, **columns) -> None:
        self.write_row(self.format_row(*row, **columns))

    def format_row(self, *row, **columns) -> list[str] | None:
        """TelemetryCsv.format_row (None once closed), for host.telemetry.offthread."""
        part = self._parts.current
        return None if part is None else part.format_row(*row, **columns)

    def write_row(self, row: list[str] | None) -> None:
        """Append a row made by format_row; the next part after `part_rows` rows."""
        part = self._parts.current
        if part is None or row is None:
            return
        part.write_row(row)
        self.rows += 1
        if part.rows >= self.part_rows:
            self._parts.next()

    def close(self) -> None:
        self._parts.close()


class RotatingCanLog(can.Listener):
    """A can.Listener writing the CAN log (candump .log) in parts of `part_frames` frames."""

    def __init__(
        self,
        directory: Path,
        channel: str = "can0",
        part_frames: int = CAN_PART_FRAMES,
        keep: int = PARTS_KEPT,
    ) -> None:
        self.part_frames = part_frames
        self._lock = threading.Lock()
        self._parts = Parts(
            directory, "can", ".log", lambda path: open_can_log(path, channel), lambda log: log.stop(), keep
        )

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            part = self._parts.current
            if part is None:
                return
            part.on_message_received(msg)
            if part.frames >= self.part_frames:
                self._parts.next()

    def stop(self) -> None:
        with self._lock:
            self._parts.close()
