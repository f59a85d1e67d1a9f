"""A stray device as its own process on its own bus connection (the multi-process bench):
`harness.faults.StrayDevice` frames at RATE per second until SIGINT/SIGTERM.

    python -m harness.stray --can ws://127.0.0.1:PORT/ --rate 1000 [--seed 0] [--summary F.json] [--refusable]

Frames go out in 10 ms bursts on a fixed schedule (`StrayDevice.burst(0.01)` per tick, late
ticks caught up), so the frames sent are the same sequence for a seed whatever the load; only
how many of them go out before the stop depends on the run. Frames the bus delivers to this
connection are read and dropped (an unread connection would pile them up in the server). On
the stop it writes a JSON summary: frames sent, send errors, and every sent frame the
protocol's codec decodes (a CRC that happens to match: kind, node, signals), i.e. the frames
that only the alive counter and the receiver's plausibility checks stand against.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections import Counter

import can

from harness.faults import StrayDevice
from protocol import ProtocolError, default_codec
from stewart_common.canbus import close_bus, open_bus
from stewart_common.errors import StewartError

TICK = 0.01  # s, one burst
MAX_CATCH_UP = 50  # ticks sent at once after a stall, at most


def decodable(frames, codec=None) -> list[dict]:
    """The frames of `frames` (index, can.Message) that the codec decodes: kind, node, id,
    signals (plain numbers)."""
    codec = codec or default_codec()
    found = []
    for index, msg in frames:
        try:
            frame = codec.decode(msg)
        except ProtocolError:
            continue
        found.append(
            {
                "index": index,
                "id": msg.arbitration_id,
                "kind": frame.kind,
                "node": frame.node,
                "signals": {
                    k: float(v) if isinstance(v, float) else int(v) for k, v in frame.signals.items()
                },
            }
        )
    return found


def frames_for(rate: float, seed: int, ticks: int) -> list[can.Message]:
    """The first `ticks` bursts this process sends for (rate, seed), for checking a seed."""
    device = StrayDevice(rate, seed)
    return [msg for _ in range(ticks) for msg in device.burst(TICK)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m harness.stray", description=__doc__.splitlines()[0])
    parser.add_argument("--can", required=True, help="python-can-remote URL, ws://127.0.0.1:PORT/")
    parser.add_argument("--rate", type=float, required=True, help="frames per second (Poisson)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--summary", help="write the JSON summary here on the stop")
    parser.add_argument("--refusable", action="store_true", help="leave out the frames the codec decodes")
    args = parser.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        bus = open_bus(args.can, "remote")
    except StewartError as exc:
        print(f"harness.stray: error: {exc}", file=sys.stderr)
        return 1
    device = StrayDevice(args.rate, args.seed)
    counts, errors, sent_frames = Counter(), 0, []
    codec = default_codec()

    def decodes(msg) -> bool:
        try:
            codec.decode(msg)
        except ProtocolError:
            return False
        return True

    def drain() -> None:
        while not stop.is_set():
            try:
                bus.recv(0.1)
            except Exception:  # the bus went away: the sender notices too
                if stop.wait(0.1):
                    return

    reader = threading.Thread(target=drain, name="drain", daemon=True)
    reader.start()
    print(
        f"harness.stray: sending {args.rate:g} frames/s (seed {args.seed}{', refusable only' if args.refusable else ''}) "
        f"on {args.can}",
        file=sys.stderr,
        flush=True,
    )
    index = 0
    due = time.monotonic()
    try:
        while not stop.is_set():
            behind = 0
            while time.monotonic() >= due and behind < MAX_CATCH_UP:
                for msg in device.burst(TICK):
                    if args.refusable and decodes(msg):
                        counts["left_out"] += 1
                        continue
                    try:
                        bus.send(msg)
                        counts["sent"] += 1
                    except (can.CanError, OSError):
                        errors += 1
                    sent_frames.append((index, msg))
                    index += 1
                due += TICK
                behind += 1
            if behind >= MAX_CATCH_UP:
                due = time.monotonic()
            stop.wait(max(0.0, due - time.monotonic()))
    finally:
        stop.set()
        reader.join(1.0)
        close_bus(bus)
        if args.summary:
            passed = decodable(sent_frames, codec)
            summary = {
                "rate": args.rate,
                "seed": args.seed,
                "sent": counts["sent"],
                "send_errors": errors,
                "left_out": counts["left_out"],
                "refusable": args.refusable,
                "decodable": passed,
                "decodable_by_kind": dict(Counter(p["kind"] for p in passed)),
            }
            with open(args.summary, "w", encoding="utf-8") as handle:
                json.dump(summary, handle, indent=1)
    print(f"harness.stray: sent {counts['sent']} frames ({errors} send errors)", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
