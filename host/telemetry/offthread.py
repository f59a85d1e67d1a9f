"""Log files written off the control thread. A real-time run or serve writes its telemetry and
CAN log through these: the 200 Hz loop only queues a row or a frame, and one writer thread puts
them in the files every 50 ms. A disk that stalls (writeback throttling on a busy machine holds a
write for hundreds of milliseconds) then delays the writer, never the SYNC loop nor the bus
receive thread, which before shared the CAN log's lock with it.

A write that fails (a full disk) or a writer that falls MAX_QUEUED writes behind stops the
logging, said once in `LogWriter.failure`; the control loop is told by the next telemetry row,
which raises LogFailed (the loop then stops the platform, as for any fault). The queue never
grows past MAX_QUEUED."""

from __future__ import annotations

import queue
import threading

import can

from stewart_common.errors import JobError, StewartError

#: Seconds between the writer thread's turns.
WRITE_PERIOD = 0.05
#: Seconds close() waits for the writer to finish what is queued.
CLOSE_TIMEOUT = 10.0
#: Writes queued at most: about 20 s of serving's CAN frames and telemetry rows (some 5000 a
#: second); a writer that far behind has a disk that no longer keeps up.
MAX_QUEUED = 100_000


class LogFailed(JobError):
    """A log could not be written: logging stopped."""


class LogWriter:
    """The writer thread: `call(function, *args)` queues a write, `close()` writes what is
    queued, then ends the thread (idempotent). `failure`: why logging stopped ('' while it
    goes on); what is queued after it is dropped."""

    def __init__(self, max_queued: int = MAX_QUEUED) -> None:
        self.max_queued = max_queued
        self.failure = ""
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._run, name="log-writer", daemon=True)
        self._thread.start()

    def call(self, function, *args) -> None:
        if self.failure:
            return
        if self._queue.qsize() >= self.max_queued:
            self.failure = f"the log writer fell {self.max_queued} writes behind (a disk that stalls)"
            return
        self._queue.put((function, args))

    def _drain(self) -> None:
        while True:
            try:
                function, args = self._queue.get_nowait()
            except queue.Empty:
                return
            if self.failure:
                continue
            try:
                function(*args)
            except (OSError, StewartError) as exc:  # a full disk, a part that cannot be opened
                self.failure = f"cannot write the logs: {getattr(exc, 'strerror', None) or exc}"

    def _run(self) -> None:
        while not self._closing.wait(WRITE_PERIOD):
            self._drain()
        self._drain()

    def close(self) -> None:
        self._closing.set()
        if self._thread is not threading.current_thread():
            self._thread.join(CLOSE_TIMEOUT)


class OffThreadCanLog(can.Listener):
    """A CAN log (host.telemetry.canlog, or rotation's) fed through a LogWriter; `stop` writes
    what is queued, then closes the log. A failed writer drops the frames (the bus receive
    thread is not the one to be told: the telemetry's rows tell the loop)."""

    def __init__(self, log, writer: LogWriter) -> None:
        self.log, self._writer = log, writer

    def on_message_received(self, msg: can.Message) -> None:
        self._writer.call(self.log.on_message_received, msg)

    def stop(self) -> None:
        self._writer.close()
        _closing_quietly(self.log.stop, self._writer)


class OffThreadTelemetry:
    """A TelemetryCsv (or rotation's RotatingTelemetry) fed through a LogWriter: `write`
    formats the row at once (its arguments may change after the call) and queues it, or
    raises LogFailed once the writer has failed; `close` writes what is queued, then closes."""

    def __init__(self, telemetry, writer: LogWriter) -> None:
        self.telemetry, self._writer = telemetry, writer
        self.rows = 0

    def write(self, *values, **named) -> None:
        if self._writer.failure:
            raise LogFailed(f"{self._writer.failure}: logging stopped")
        self.rows += 1
        self._writer.call(self.telemetry.write_row, self.telemetry.format_row(*values, **named))

    def close(self) -> None:
        self._writer.close()
        _closing_quietly(self.telemetry.close, self._writer)


def _closing_quietly(close, writer: LogWriter) -> None:
    """Close a log; after a failed write its last flush fails too, already said."""
    try:
        close()
    except OSError:
        if not writer.failure:
            raise
