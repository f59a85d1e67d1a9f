"""The live one-line status of a run on stderr."""

from __future__ import annotations

import math
import sys
import time


class StatusLine:
    """A live one-line status: node states, pose error (mm, mrad), loop rates (Hz) and a note
    when there is something to say (the correction is limited). On a terminal it is rewritten
    in place at most `max_rate` times a second; otherwise a plain line is printed every
    `plain_every` seconds. Rates are counted between two lines shown
    (none on the first line: there is no period yet to measure them over). `finish()` ends
    the line."""

    def __init__(self, stream=None, max_rate: float = 5.0, plain_every: float = 5.0, clock=time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.interval = 1.0 / max_rate if self.tty else plain_every
        self.clock = clock
        self._last: float | None = None
        self._counted: tuple[float, dict] | None = None  # (run time s, counts) at the last line shown
        self._drawn = False
        self._width = 0

    def update(
        self,
        states,
        translation_error: float,
        rotation_error: float,
        counts: dict[str, int],
        t: float,
        force: bool = False,
        note: str = "",
    ) -> bool:
        """Show the status if it is time (or `force`); errors in m and rad, `counts` of events
        so far by name (SYNC periods, vision measurements), t the run time in s (the clock the
        counts run on), `note` the last part ('' for none). Returns whether anything was written."""
        now = self.clock()
        if not (force or self._due(now)):
            return False
        self._last = now
        rates = {}
        if self._counted is not None and t > self._counted[0]:
            span = t - self._counted[0]
            rates = {name: (count - self._counted[1].get(name, 0)) / span for name, count in counts.items()}
        self._counted = (t, dict(counts))
        text = format_status(states, translation_error, rotation_error, rates, t, note)
        if self.tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
            self._drawn = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        return True

    def due(self) -> bool:
        """Whether `update` would show the status now: a caller can leave the figures it
        takes uncomputed until then."""
        return self._due(self.clock())

    def _due(self, now: float) -> bool:
        return self._last is None or now - self._last >= self.interval - 1e-9

    def finish(self) -> None:
        """End the in-place line (a newline on a terminal); idempotent."""
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


def format_status(
    states,
    translation_error: float,
    rotation_error: float,
    rates: dict[str, float],
    t: float | None = None,
    note: str = "",
) -> str:
    """'t 12.3 s | nodes OP OP OP OP OP OP | error 0.084 mm 0.12 mrad | sync 200 Hz vision 30 Hz'
    and ' | ' + note when there is one."""
    parts = [] if t is None else [f"t {t:6.1f} s"]
    parts.append("nodes " + " ".join(str(s) for s in states))
    parts.append(f"error {_shown(translation_error * 1e3)} mm {_shown(rotation_error * 1e3)} mrad")
    if rates:
        parts.append(" ".join(f"{name} {value:.0f} Hz" for name, value in rates.items()))
    if note:
        parts.append(note)
    return " | ".join(parts)


def _shown(value: float) -> str:
    return f"{value:.3f}" if math.isfinite(value) else "—"
