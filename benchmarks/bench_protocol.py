"""Codec speed per frame, and the worst-case bus load computed from stewart.dbc: the steady
state, the busiest 5 ms window of each situation under the host's pacing, the STATUS reply time."""

from __future__ import annotations

from benchmarks.baseline import print_comparison, side_by_side
from benchmarks.timing import per_call_seconds
from firmware_sim.config import default_config
from harness.signals import ADDRESSES, extreme_signals
from host.loop import link
from protocol import E2ESender, default_codec
from protocol.busload import (
    BITRATE,
    BUDGET,
    NODE_PROCESSING,
    PEAK_BUDGET,
    STATUS_DEADLINE,
    Pacing,
    bus_load,
    busiest_windows,
    load_table,
    node_bits,
    node_periodic_frames,
    status_reply_frames,
    status_reply_worst,
    window_table,
)

#: What the host does per 5 ms cycle: frames of each kind it encodes and decodes.
CYCLE = {"setpoint": (6, 0), "sync": (1, 0), "status": (0, 6)}


def codec_times(repeat: int) -> dict[str, tuple[float, float]]:
    """Encode (with the alive counter, as the senders do) and decode time of one frame of each
    kind (node 1), every signal at the top of its range: kind -> (encode us, decode us), best of 5."""
    codec = default_codec()
    sender = E2ESender(codec)
    out = {}
    for kind, node in ADDRESSES:
        if node not in (None, 1):
            continue
        signals = extreme_signals(kind, node, high=True)
        signals.pop("alive", None)
        msg = sender.encode(kind, node, **signals)
        out[kind] = (
            per_call_seconds(lambda: sender.encode(kind, node, **signals), repeat) * 1e6,
            per_call_seconds(lambda: codec.decode(msg), repeat) * 1e6,
        )
    return out


def _cycle_us(times: dict[str, tuple[float, float]]) -> float:
    """The host's codec time per 5 ms cycle (us), from the per-kind times."""
    return sum(
        encodes * times[kind][0] + decodes * times[kind][1] for kind, (encodes, decodes) in CYCLE.items()
    )


def _codec_times(repeat: int, rounds: int) -> None:
    """The codec's times per kind beside the baseline commit's."""
    now, then = side_by_side(codec_times, repeat, rounds=rounds)
    best = [
        {kind: [min(r[kind][i] for r in runs) for i in (0, 1)] for kind in runs[0]} for runs in (now, then)
    ]
    rows = [
        (f"{kind} {what}", best[1][kind][i], best[0][kind][i], ".1f")
        for kind in best[0]
        for i, what in enumerate(("encode", "decode"))
    ]
    print_comparison(
        f"codec per frame (us; every signal at the top of its range), best of {rounds * 5}",
        rows
        + [
            (
                "host per 5 ms cycle: 6 setpoint encodes + SYNC + 6 status decodes",
                _cycle_us(best[1]),
                _cycle_us(best[0]),
                ".0f",
            )
        ],
    )


def _status_reply() -> None:
    """The STATUS reply time, term by term."""
    print(
        f"\nSTATUS reply, worst case at {BITRATE / 1e6:g} Mbit/s: "
        + " + ".join(f"{name} {bits} bits" for name, bits in status_reply_frames())
        + f" + node processing {NODE_PROCESSING * 1e3:g} ms"
    )
    worst = status_reply_worst()
    print(
        f"= {worst * 1e3:.3f} ms against the stated deadline of {STATUS_DEADLINE * 1e3:g} ms: "
        + ("met" if worst <= STATUS_DEADLINE else f"MISSED by {(worst - STATUS_DEADLINE) * 1e6:.0f} µs")
    )


def run(quick: bool) -> None:
    _codec_times(200 if quick else 5000, 1 if quick else 3)
    db = default_codec().db
    print(
        f"\n(a) steady-state worst-case bus load at {BITRATE / 1e6:g} Mbit/s with bit stuffing "
        f"(budget {BUDGET:.0%})"
    )
    print(load_table(db))
    print(f"total {bus_load(db):.2%} of {BUDGET:.0%}")
    stagger = default_config().timing.heartbeat_stagger
    periodic = node_periodic_frames(stagger)
    print(
        f"\n(b) busiest {link.CONTROL_PERIOD * 1e3:g} ms window of each situation (budget {PEAK_BUDGET:.0%}); "
        f"host pacing: {link.WINDOW_BITS:.0f} bits less {link.NODE_BITS} for the nodes, at most "
        f"{link.POINTS_PER_CYCLE} points per node per cycle; node heartbeats {stagger * 1e3:g} ms apart, "
        f"diagnostics half a heartbeat period after them: up to {periodic} of them in one window, so the nodes "
        f"may send {node_bits(periodic)} bits besides command acks"
    )
    windows = busiest_windows(
        Pacing(link.WINDOW_BITS, link.NODE_BITS, link.POINTS_PER_CYCLE, link.COMMANDS_PER_WINDOW), periodic
    )
    print(window_table(windows))
    over = [w.situation for w in windows if w.load() > PEAK_BUDGET]
    print("every window within the budget" if not over else f"OVER the budget: {', '.join(over)}")
    _status_reply()
