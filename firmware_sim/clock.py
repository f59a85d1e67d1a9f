"""The node's idea of bus time: its own clock (the control steps it has run) plus an offset
learnt from the SYNC frames, the way NTP and PTP discipline a clock from time stamps.

A SYNC carries the bus time at which the host meant to send it (ms modulo 4096). While the leg
does not follow setpoints (any state but ENABLED and HOMING) nothing the node does depends on
that time, so each SYNC simply sets the clock: bus time at the SYNC's arrival = its time. A
new host, whose clock has a base of its own (a lockstep host starts at 0 every run), is
therefore followed from its first SYNC wherever its time lies from the old host's: its first
SYNCs always find the leg not following setpoints, since the old host's stream ended in a stop
and the new host enables only after bring-up. (No rule by value alone can do this: a new base
0.3 s behind the old one looks exactly like a SYNC 0.3 s late.)

While the leg follows setpoints, the clock must not be pulled by a host that stutters. A SYNC
can only arrive after its time (the host was late, the bus was busy), never before, so every
SYNC gives `bus time - local arrival time` <= the true offset; the estimate follows the largest
of them, decaying by `DRIFT` per SYNC so it tracks a slow crystal drift both ways. A late SYNC
therefore never pulls the clock, a missing one leaves it running on its own crystal, and one
more than RESYNC from the estimate (not this host's time) is ignored. Times in seconds.
"""

from __future__ import annotations

import math

from protocol.frames import TIME_WRAP

#: The estimate decays by this much per SYNC when no earlier-arriving SYNC lifts it (s): 1 us
#: per 5 ms SYNC tracks a crystal 200 ppm off, far beyond any real one.
DRIFT = 1e-6
#: While the leg follows setpoints, a SYNC this far from the estimate is ignored (s).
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

    def now(self, local: float) -> float | None:
        """Bus time (s) at local time `local`, or None without a time base."""
        return None if self.offset is None else local + self.offset

    def sync(self, wire_ms: int, arrival: float, *, following: bool) -> float:
        """Take one SYNC (its time on the wire, its local arrival time, s); returns its full
        bus time. `following`: the leg follows setpoints, so the SYNC only disciplines the
        clock (see the module's docstring); else it sets the clock."""
        if self.offset is None:
            full = wire_ms / 1000.0
            self.offset = full - arrival
            return full
        full = unwrap(wire_ms, arrival + self.offset)
        sample = full - arrival
        if not following:
            self.offset = sample
        elif abs(sample - self.offset) <= RESYNC:
            self.offset = max(self.offset - DRIFT, sample)
        return full

    @property
    def known(self) -> bool:
        return self.offset is not None and math.isfinite(self.offset)
