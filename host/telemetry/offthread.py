"""Log files written off the control thread. A real-time run writes its telemetry and CAN log
through these: the 200 Hz loop only queues a row or a frame, and one writer thread puts them
in the files every 50 ms. A disk that stalls (writeback throttling on a busy machine holds a
write for hundreds of milliseconds) then delays the writer, never the SYNC loop nor the bus
receive thread, which before shared the CAN log's lock with it."""

from __future__ import annotations

import queue
import threading

import can

#: Seconds between the writer thread's turns.
WRITE_PERIOD = 0.05
#: Seconds close() waits for the writer to finish what is queued.
CLOSE_TIMEOUT = 10.0


class LogWriter:
    """The writer thread: `call(function, *args)` queues a write, `close()` writes what is
    queued, then ends the thread (idempotent)."""

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._run, name="log-writer", daemon=True)
        self._thread.start()

    def call(self, function, *args) -> None:
        self._queue.put((function, args))

    def _drain(self) -> None:
        while True:
            try:
                function, args = self._queue.get_nowait()
            except queue.Empty:
                return
            function(*args)

    def _run(self) -> None:
        while not self._closing.wait(WRITE_PERIOD):
            self._drain()
        self._drain()

    def close(self) -> None:
        self._closing.set()
        if self._thread is not threading.current_thread():
            self._thread.join(CLOSE_TIMEOUT)


class OffThreadCanLog(can.Listener):
    """A CAN log (host.telemetry.canlog) fed through a LogWriter; `stop` writes what is
    queued, then closes the log."""

    def __init__(self, log, writer: LogWriter) -> None:
        self.log, self._writer = log, writer

    def on_message_received(self, msg: can.Message) -> None:
        self._writer.call(self.log.on_message_received, msg)

    def stop(self) -> None:
        self._writer.close()
        self.log.stop()


class OffThreadTelemetry:
    """A TelemetryCsv fed through a LogWriter: `write` formats the row at once (its arguments
    may change after the call) and queues it; `close` writes what is queued, then closes."""

    def __init__(self, telemetry, writer: LogWriter) -> None:
        self.telemetry, self._writer = telemetry, writer
        self.rows = 0

    def write(self, *values, **named) -> None:
        self.rows += 1
        self._writer.call(self.telemetry.write_row, self.telemetry.format_row(*values, **named))

    def close(self) -> None:
        self._writer.close()
        self.telemetry.close()
