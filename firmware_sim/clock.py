"""The node's idea of bus time: its own clock (the control steps it has run) plus an offset
learnt from the SYNC frames, the way NTP and PTP discipline a clock from time stamps.

A SYNC carries the bus time at which the host meant to send it (ms modulo 4096). It can only
arrive after that (the host was late, the bus was busy), never before, so every SYNC gives
`bus time - local arrival time` <= the true offset; the estimate follows the largest of them,
decaying by `DRIFT` per SYNC so it tracks a slow crystal drift both ways. A late SYNC (a host
that stutters) therefore never pulls the node's clock; a missing one leaves it running on its
own crystal.

Times are whole microseconds (Python ints), as the C firmware keeps them: exact however long
the node runs (a float32 of seconds loses a millisecond after a few hours), and every
comparison of two times means the same in both.
"""

from __future__ import annotations

from protocol.frames import TIME_WRAP

#: The estimate decays by this much per SYNC when no earlier-arriving SYNC lifts it (us): 1 us
#: per 5 ms SYNC tracks a crystal 200 ppm off, far beyond any real one.
DRIFT = 1
#: A SYNC this far from the estimate is a new time base (the host restarted), not a sample (us).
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
        self.resyncs = 0

    def now(self, local: int) -> int | None:
        """Bus time (us) at local time `local` (us), or None without a time base."""
        return None if self.offset is None else local + self.offset

    def sync(self, wire_ms: int, arrival: int, allow_resync: bool = True) -> int:
        """Take one SYNC (its time on the wire, its local arrival time, us); returns its full
        bus time (us). A SYNC that disagrees by more than RESYNC starts a new time base when
        `allow_resync` (not while the leg follows setpoints), else it is ignored."""
        offset = self.offset
        full = unwrap(wire_ms, arrival + offset) if offset is not None else wire_ms * 1000
        sample = full - arrival
        if offset is None or abs(sample - offset) > RESYNC:
            if offset is None or allow_resync:
                self.offset = sample
                self.resyncs += 1
            return full
        self.offset = max(offset - DRIFT, sample)
        return full

    @property
    def known(self) -> bool:
        return self.offset is not None
