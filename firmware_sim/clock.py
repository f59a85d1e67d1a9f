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
more than RESYNC from the estimate (not this host's time) is ignored.

Times are whole microseconds (Python ints), as the C firmware keeps them: exact however long
the node runs (a float32 of seconds loses a millisecond after a few hours), and every
comparison of two times means the same in both.
"""

from __future__ import annotations

from protocol.frames import TIME_WRAP

#: The estimate decays by this much per SYNC when no earlier-arriving SYNC lifts it (us): 1 us
#: per 5 ms SYNC tracks a crystal 200 ppm off, far beyond any real one.
DRIFT = 1
#: While the leg follows setpoints, a SYNC this far from the estimate is ignored (us).
RESYNC = 500_000
#: The wire's time wraps after this (us).
WRAP = round(TIME_WRAP * 1e6)


def unwrap(wire_ms: int, near: int) -> int:
    """The bus time (us) whose value on the wire (ms modulo 4096) is `wire_ms` and which lies
    nearest to `near` (us; halfway: the later one)."""
    base = wire_ms * 1000
    return base + (near - base + WRAP // 2) // WRAP * WRAP


class BusClock:
    """`offset` (us) with bus time = local time + offset; None until the first SYNC."""

    def __init__(self) -> None:
        self.offset: int | None = None

    def now(self, local: int) -> int | None:
        """Bus time (us) at local time `local` (us), or None without a time base."""
        return None if self.offset is None else local + self.offset

    def sync(self, wire_ms: int, arrival: int, *, following: bool) -> int:
        """Take one SYNC (its time on the wire, its local arrival time, us); returns its full
        bus time (us). `following`: the leg follows setpoints, so the SYNC only disciplines the
        clock (see the module's docstring); else it sets the clock."""
        if self.offset is None:
            full = wire_ms * 1000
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
        return self.offset is not None
