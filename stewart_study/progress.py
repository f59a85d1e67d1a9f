"""The progress line of a study on stderr: samples done, the rate, the time left."""

from __future__ import annotations

import time


class Progress:
    """Samples done of `total` (`before` of them by an earlier run, which the rate leaves
    out), rewritten in place on a terminal, one line per sample elsewhere."""

    def __init__(self, stream, total: int, before: int) -> None:
        self.stream, self.total, self.before = stream, total, before
        self.started = time.monotonic()
        self.tty = stream.isatty()
        self.shown = False

    def update(self, done: int) -> None:
        elapsed = time.monotonic() - self.started
        rate = (done - self.before) / elapsed * 60.0 if elapsed > 0 else 0.0
        left = (self.total - done) / rate * 60.0 if rate > 0 else float("inf")
        line = f"{done}/{self.total} samples, {rate:.1f}/min, {_duration(left)} left"
        self.stream.write(f"\r{line}\033[K" if self.tty else f"{line}\n")
        self.stream.flush()
        self.shown = True

    def finish(self) -> None:
        if self.tty and self.shown:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    """'1 h 05 min', '12 min', '40 s' or '?'."""
    if seconds == float("inf"):
        return "?"
    if seconds >= 3600:
        return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"
    return f"{seconds / 60:.0f} min" if seconds >= 120 else f"{seconds:.0f} s"
