"""The node's idea of bus time: its own clock (the control steps it has run) plus an offset
learnt from the SYNC frames, the way NTP and PTP discipline a clock from time stamps.

A SYNC carries the bus time at which the host meant to send it (ms modulo 4096). It can only
arrive after that (the host was late, the bus was busy), never before, so every SYNC gives
`bus time - local arrival time` <= the true offset; the estimate follows the largest of them,
decaying by `DRIFT` per SYNC so it tracks a slow crystal drift both ways. A late SYNC (a host
that stutters) therefore never pulls the node's clock; a missing one leaves it running on its
own crystal. Times in seconds.
"""

from __future__ import annotations

import math

from protocol.frames import TIME_WRAP

#: The estimate decays by this much per SYNC when no earlier-arriving SYNC lifts it (s): 1 us
#: per 5 ms SYNC tracks a crystal 200 ppm off, far beyond any real one.
DRIFT = 1e-6
#: A SYNC this far from the estimate is a new time base (the host restarted), not a sample (s).
RESYNC = 0.5


def unwrap(wire_ms: int, near: float) -> float:
    """The bus time (s) whose value on the wire (ms modulo 4096) is `wire_ms` and which lies
    nearest to `near` (s)."""
    base = wire_ms / 1000.0
    turns = round((near - base) / TIME_WRAP)
    return base + turns * TIME_WRAP


class BusClock:
    """`offset` (s) with bus time = local time + offset; None until the first SYNC."""

    def __init__(self) -> None:
        self.offset: float | None = None
        self.resyncs = 0

    def now(self, local: float) -> float | None:
        """Bus time (s) at local time `local`, or None without a time base."""
        return None if self.offset is None else local + self.offset

    def sync(self, wire_ms: int, arrival: float, allow_resync: bool = True) -> float:
        """Take one SYNC (its time on the wire, its local arrival time, s); returns its full
        bus time. A SYNC that disagrees by more than RESYNC starts a new time base when
        `allow_resync` (not while the leg follows setpoints), else it is ignored."""
        predicted = arrival + (self.offset if self.offset is not None else 0.0)
        full = unwrap(wire_ms, predicted) if self.offset is not None else wire_ms / 1000.0
        sample = full - arrival
        if self.offset is None or abs(sample - self.offset) > RESYNC:
            if self.offset is None or allow_resync:
                self.offset = sample
                self.resyncs += 1
            return full
        self.offset = max(self.offset - DRIFT, sample)
        return full

    @property
    def known(self) -> bool:
        return self.offset is not None and math.isfinite(self.offset)
