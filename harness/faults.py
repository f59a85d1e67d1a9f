"""Fault injectors: bus filters (loss, corruption, duplicates, delay, reordering), a jammed
leg, a faulty camera, and an independent CRC oracle that counts bad-CRC frames a codec
accepted."""

from __future__ import annotations

import random

import can
import numpy as np

from host.vision.sources import StereoFrame
from protocol import default_codec
from protocol.frames import BROADCAST, HOST_TO_NODE, NODE_IDS


class JammedLeg:
    """A leg that no longer moves whatever its valve does (a mechanical jam); `leg` = the real one."""

    def __init__(self, leg) -> None:
        self.leg = leg

    def step(self, u: float) -> None:
        self.leg.hold()

    def __getattr__(self, name):
        return getattr(self.leg, name)


class Reorder:
    """Bus filter: swap each pair of consecutive frames (the second goes out first)."""

    def __init__(self) -> None:
        self.held = None

    def __call__(self, msg):
        if self.held is None:
            self.held = msg
            return ()
        first, self.held = self.held, None
        return (msg, first)


class Delay:
    """Bus filter: a `share` of frames is held back and delivered after the next `by` frames."""

    def __init__(self, share: float, by: int, seed: int = 0) -> None:
        self.share, self.by, self.rng = share, by, random.Random(seed)
        self.held: list[list] = []  # [frames still to pass, msg]

    def __call__(self, msg):
        out = []
        for entry in self.held:
            entry[0] -= 1
        out += [m for left, m in self.held if left <= 0]
        self.held = [e for e in self.held if e[0] > 0]
        if self.rng.random() < self.share:
            self.held.append([self.by, msg])
        else:
            out.insert(0, msg)
        return out


class Duplicate:
    """Bus filter: a `share` of frames goes out twice."""

    def __init__(self, share: float, seed: int = 0) -> None:
        self.share, self.rng = share, random.Random(seed)

    def __call__(self, msg):
        return (msg, msg) if self.rng.random() < self.share else (msg,)


class Corrupt:
    """Bus filter: a `share` of frames gets one payload bit flipped (as a faulty transceiver
    whose CAN CRC happened to match, or a gateway corrupting data)."""

    def __init__(self, share: float, seed: int = 0) -> None:
        self.share, self.rng = share, random.Random(seed)

    def __call__(self, msg):
        if not msg.data or self.rng.random() >= self.share:
            return (msg,)
        data = bytearray(msg.data)
        bit = self.rng.randrange(8 * len(data))
        data[bit // 8] ^= 1 << (bit % 8)
        return (can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False),)


class DropKind:
    """Bus filter: lose every frame of one kind (e.g. the host's heartbeat task died)."""

    def __init__(self, kind: str) -> None:
        self.frame_id = default_codec().frame_id(kind)

    def __call__(self, msg):
        return () if msg.arbitration_id == self.frame_id else (msg,)


class FaultyCamera:
    """A camera source wrapper: `mode` None (normal), "drop" (every `drop_every`-th pair
    comes back black: a lost frame), "freeze" (the driver keeps returning the last pair,
    with fresh timestamps), or another source to switch to (e.g. one that hides a marker).
    Wraps `poll(now)` (simulated cameras, lockstep) as well as `read()`."""

    def __init__(self, source, drop_every: int = 3) -> None:
        self.source, self.drop_every = source, drop_every
        self.mode = None
        self.reads = 0
        self._last = None

    def _current(self):
        return self.mode if self.mode not in (None, "drop", "freeze") else self.source

    def read(self) -> StereoFrame:
        return self._faulty(self._current().read())

    def poll(self, now: float) -> list[StereoFrame]:
        return [self._faulty(frame) for frame in self._current().poll(now)]

    def _faulty(self, frame: StereoFrame) -> StereoFrame:
        self.reads += 1
        if self.mode == "freeze" and self._last is not None:
            return StereoFrame(frame.timestamp, self._last.left, self._last.right)
        self._last = frame
        if self.mode == "drop" and self.reads % self.drop_every == 0:
            return StereoFrame(frame.timestamp, np.zeros_like(frame.left), np.zeros_like(frame.right))
        return frame

    def close(self) -> None:
        self.source.close()


def crc8_reference(data: bytes) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF), bit by bit."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def crc_ok(msg) -> bool:
    """The E2E CRC of a protected frame (byte 0) over the data id = frame id, then bytes 1..7."""
    data = bytes(msg.data)
    frame_id = msg.arbitration_id
    return len(data) >= 1 and data[0] == crc8_reference(bytes((frame_id & 0xFF, frame_id >> 8)) + data[1:])


class CrcOracle:
    """Wraps `codec.decode` on one codec instance: every protected frame it accepts is checked
    against `crc_ok`; `accepted_bad` counts those that should have been refused. `remove()`
    restores the codec."""

    def __init__(self, codec) -> None:
        self.codec = codec
        self.accepted_bad = 0
        self.checked = 0
        original = codec.decode

        def decode(msg):
            frame = original(msg)
            if codec.is_protected(frame.kind):
                self.checked += 1
                if not crc_ok(msg):
                    self.accepted_bad += 1
            return frame

        codec.decode = decode

    def remove(self) -> None:
        self.codec.__dict__.pop("decode", None)


class StrayDevice:
    """A third sender on the bus: random frames at `rate` per second (Poisson), 70 % on the
    identifiers the host sends (the emergency stop aside) with random lengths and bytes, the
    rest on identifiers the protocol does not use. `burst(seconds)` returns the frames of that
    span; `sent` counts them."""

    def __init__(self, rate: float, seed: int = 0) -> None:
        codec = default_codec()
        self.rate, self.rng = rate, random.Random(seed)
        self.host_ids = [codec.frame_id(kind, node) for kind in HOST_TO_NODE for node in NODE_IDS]
        self.host_ids += [codec.frame_id(kind) for kind in BROADCAST if kind != "estop"]
        used = {message.frame_id for message in codec.db.messages}
        self.unused = [i for i in range(0x001, 0x800) if i not in used]
        self.sent = 0

    def frame(self) -> can.Message:
        ids = self.host_ids if self.rng.random() < 0.7 else self.unused
        data = bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(0, 9)))
        return can.Message(arbitration_id=self.rng.choice(ids), data=data, is_extended_id=False)

    def burst(self, seconds: float) -> list[can.Message]:
        count = np.random.default_rng(self.rng.randrange(1 << 30)).poisson(self.rate * seconds)
        self.sent += int(count)
        return [self.frame() for _ in range(count)]
