"""The CAN log of a run: every frame, both directions, through python-can's own writers."""

from __future__ import annotations

import copy
import os
import re
import threading
from pathlib import Path

import can
from can.io.generic import MessageWriter

from host.telemetry.csvlog import FLUSH_EVERY
from stewart_common.errors import InputError


class CanLog(can.Listener):
    """A python-can Listener writing every frame through `can.Logger` (the format from the
    file's suffix). Frames are written under one channel name made of letters and digits so
    candump-format readers (cantools decode, SavvyCAN) accept the lines; the file is flushed
    at least once a second of frame time (text formats; .blf writes whole
    compressed containers) and on stop. `stop` is idempotent."""

    def __init__(self, path: Path, channel: str):
        self.path = path
        self.channel = channel
        # the candump writer names frames that have no channel (all of a simulated bus's) by
        # its own `channel`: they need no renamed copy
        self._writer_names_unnamed = path.suffix.lower() == ".log"
        self._writer: MessageWriter | None = can.Logger(
            str(path), **({"channel": channel} if self._writer_names_unnamed else {})
        )
        self._lock = threading.RLock()
        self._last_flush: float | None = None
        self._stop_pending = False
        self.frames = 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.channel != self.channel and (msg.channel is not None or not self._writer_names_unnamed):
            msg = copy.copy(msg)
            msg.channel = self.channel
        with self._lock:
            writer = self._writer
            if writer is None or self._stop_pending:
                return
            try:
                writer.on_message_received(msg)
                self.frames += 1
                stamp = msg.timestamp or 0.0
                if self._last_flush is None or not stamp - self._last_flush < FLUSH_EVERY:
                    handle = getattr(writer, "file", None)
                    if handle is not None:
                        handle.flush()
                    self._last_flush = stamp
            except ValueError:  # stopped underneath us
                pass
            if self._stop_pending:  # a signal handler asked to stop in the middle of this frame
                self.stop()

    def stop(self) -> None:
        """Flush and close the log; idempotent. Safe from a signal handler: when the signal
        lands inside a buffered write of this thread, the stop is finished by that write."""
        with self._lock:
            writer = self._writer
            if writer is None:
                return
            try:
                writer.stop()
            except RuntimeError:  # re-entrant call inside the interrupted write
                self._stop_pending = True
                return
            self._writer = None


def open_can_log(path: str | os.PathLike, channel: str = "can0") -> CanLog:
    """A can.Listener logging every frame to `path`, to attach to a can.Notifier: candump
    `.log` (also when the name has no suffix: `.log` is appended) or Vector `.blf` by suffix,
    or any other format python-can writes (.asc, .csv, .trc, .mf4). The `.log` file is read by
    ``python -m cantools decode protocol/stewart.dbc < run.log`` and by can.LogReader."""
    path = Path(path)
    if not path.suffix:
        path = path.with_suffix(".log")
    if not re.fullmatch(r"[A-Za-z0-9]+", channel):
        raise InputError(f"{path}: channel: expected letters and digits only, got {channel!r}")
    try:
        return CanLog(path, channel)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot write the CAN log: {exc.strerror or exc}") from None
