"""End-to-end protection after AUTOSAR E2E profile 1: CRC-8 SAE J1850 and a 4-bit alive counter."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any

import can

from protocol.codec import Codec, Frame, ProtocolError, default_codec

ALIVE_MODULO = 15  # counter runs 0..14 then 0 (profile 1: 15 is never sent)
MAX_DELTA = 3  # a jump of up to this many counts is accepted (frames were lost)


def next_alive(counter: int) -> int:
    """The alive counter that follows `counter`."""
    return (counter + 1) % ALIVE_MODULO


class E2ESender:
    """Keeps one alive counter per (kind, node) and stamps it on every protected frame.

    `sender.encode(kind, node, **signals)` is `codec.encode` with `alive` filled in.
    """

    def __init__(self, codec: Codec | None = None) -> None:
        self.codec = codec or default_codec()
        self._alive: dict[tuple[str, int | None], int] = {}

    def next(self, kind: str, node: int | None) -> int:
        """The alive counter for the next frame of (kind, node), starting at 0."""
        key = (kind, node)
        last = self._alive.get(key)
        value = 0 if last is None else next_alive(last)
        self._alive[key] = value
        return value

    def encode(self, kind: str, node: int | None, **signals: Any) -> can.Message:
        """Encode a frame of `kind`, adding the alive counter when the kind is protected."""
        if self.codec.is_protected(kind):
            signals["alive"] = self.next(kind, node)
        return self.codec.encode(kind, node, **signals)

    def encoder(self, kind: str, node: int | None) -> Callable[..., can.Message]:
        """`encode` of one (kind, node) for a frame sent over and over (STATUS at every SYNC):
        a function of its signals but `alive` by name, on the same counter, looked up once."""
        pack, alive = self.codec.encoder(kind, node), self.next
        if not self.codec.is_protected(kind):
            return lambda **signals: pack(signals)

        def stamped(**signals: Any) -> can.Message:
            signals["alive"] = alive(kind, node)
            return pack(signals)

        return stamped


class E2EReceiver:
    """Alive-counter check per (kind, node), after profile 1 with MaxDeltaCounter = max_delta.

    `check(frame)` returns True for a fresh frame (the first one, the next counter, or a jump
    of up to `max_delta`) and False for a repeated one (same counter) or a stale one (further
    jump, e.g. an old frame replayed); a stale frame re-synchronises the counter so the next
    frame in sequence is accepted again. `counts` holds: ok, initial, lost (frames missing
    before an accepted one), repeated, stale, and the reason of every ProtocolError passed to
    `reject`.
    """

    def __init__(self, max_delta: int = MAX_DELTA) -> None:
        if not 1 <= max_delta < ALIVE_MODULO:
            raise ValueError(f"max_delta: must be 1..{ALIVE_MODULO - 1}, got {max_delta}")
        self.max_delta = max_delta
        self.counts: Counter[str] = Counter()
        self._last: dict[tuple[str, int | None], int] = {}

    def check(self, frame: Frame) -> bool:
        """True if the decoded frame is fresh; frames without an alive counter always are."""
        alive = frame.signals.get("alive")
        if alive is None:
            return True
        key = (frame.kind, frame.node)
        last = self._last.get(key)
        if last is None:
            self._last[key] = alive
            self.counts["initial"] += 1
            return True
        delta = (alive - last) % ALIVE_MODULO
        if delta == 0:
            self.counts["repeated"] += 1
            return False
        self._last[key] = alive
        if delta > self.max_delta:
            self.counts["stale"] += 1
            return False
        self.counts["ok"] += 1
        if delta > 1:
            self.counts["lost"] += delta - 1
        return True

    def reject(self, error: ProtocolError) -> None:
        """Count a frame the codec refused (a ProtocolError), by its reason."""
        self.counts[error.reason] += 1

    def reset(self, kind: str | None = None, node: int | None = None) -> None:
        """Forget the counters (all, or one (kind, node)), e.g. after a node reboots."""
        if kind is None:
            self._last.clear()
        else:
            self._last.pop((kind, node), None)

    @property
    def dropped(self) -> int:
        """Frames refused so far (repeated, stale and codec errors)."""
        return sum(n for reason, n in self.counts.items() if reason not in ("ok", "initial", "lost"))
