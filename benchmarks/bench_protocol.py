"""Codec speed per frame and the worst-case bus load computed from stewart.dbc."""

from __future__ import annotations

import time

from protocol import E2ESender, Fault, NodeState, default_codec
from protocol.busload import BITRATE, BUDGET, bus_load, load_table

CASES = {
    "setpoint": dict(position=0.0123456, velocity=-0.0123),
    "status": dict(state=NodeState.ENABLED, position=0.012345, velocity=0.0123, following_error=1e-5,
                   fault=Fault(0)),
    "sync": dict(tick=1234),
    "heartbeat": dict(state=NodeState.ENABLED, version=1, faults=Fault(0), uptime=12.5, dropped=0),
}


def _per_call_us(fn, repeat: int) -> float:
    """Best of 5 runs of `repeat` calls, in µs per call."""
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, time.perf_counter() - start)
    return best / repeat * 1e6


def run(quick: bool) -> None:
    codec = default_codec()
    sender = E2ESender(codec)
    repeat = 200 if quick else 5000
    print("codec per frame (µs; reference: a 5 ms cycle has 13 frames, the host encodes 7 and decodes 6)")
    print(f"{'kind':<10} {'encode':>8} {'decode':>8}")
    cycle = 0.0
    for kind, signals in CASES.items():
        node = None if kind == "sync" else 1
        msg = sender.encode(kind, node, **signals)
        enc = _per_call_us(lambda: sender.encode(kind, node, **signals), repeat)
        dec = _per_call_us(lambda: codec.decode(msg), repeat)
        cycle += {"setpoint": 6 * enc, "status": 6 * dec, "sync": enc}.get(kind, 0.0)
        print(f"{kind:<10} {enc:>8.1f} {dec:>8.1f}")
    print(f"host codec time per 5 ms cycle (6 setpoint encodes + SYNC + 6 status decodes): {cycle:.0f} µs "
          f"= {cycle / 5000:.1%} of the cycle")
    print(f"\nworst-case bus load at {BITRATE / 1e6:g} Mbit/s with bit stuffing (budget {BUDGET:.0%}; "
          f"the first design estimate was about 35%)")
    print(load_table(codec.db))
    print(f"total {bus_load(codec.db):.2%} of {BUDGET:.0%}")
