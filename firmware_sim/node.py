"""One simulated link controller board: the leg's actuator and encoder models, the faults a
test injects (frames lost or corrupted on the way in, a hung MCU, a lost encoder signal, a
watchdog reset), around the node's firmware (`firmware`: firmware_sim/logic.py's NodeLogic,
or another engine's node with its interface).

The board is the firmware's hardware: it is the `hal` the firmware is given (`send` a frame,
`read_encoder()` in counts, `encoder_ok`), and it drives the actuator with what each
`firmware.step()` returns (u, or None: hold). The firmware's own state (`sm`, `buffer`,
`loop`, `setpoint`, `counters`, `tick`, ...) reads through the board, so a test may ask either.
"""

from __future__ import annotations

import random
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

import can

from firmware_sim.actuator import Encoder, make_leg
from firmware_sim.cengine import CNode
from firmware_sim.config import PARAMETERS, FirmwareConfig
from firmware_sim.logic import NodeLogic
from protocol import Codec, Fault, Frame, NodeState

__all__ = ["PARAMETERS", "LinkNode"]  # PARAMETERS: where the tests have always found it


class LinkNode:
    """A link controller board. Read `state`, `faults`, `true_extension` (m), `measured` (m),
    `counters`; inject faults with the `inject_*`, `freeze`, `reboot` methods."""

    __slots__ = (
        "__weakref__",
        "_codec",
        "_corrupt_share",
        "_drop_share",
        "_lock",
        "_rng",
        "_send",
        "_u",
        "encoder",
        "firmware",
        "frozen",
        "leg",
        "node_id",
        "received",
    )

    def __init__(
        self,
        node_id: int,
        config: FirmwareConfig,
        *,
        codec: Codec,
        send: Callable[[can.Message], None],
        lock: threading.RLock | None = None,
        seed: int = 0,
        initial_extension: float = 0.0,
        engine: Callable[..., NodeLogic | CNode] = NodeLogic,
    ):
        """The board powered on with its leg at `initial_extension` (m); `engine(node_id,
        config, codec=, hal=)` makes the firmware (the board is its hal)."""
        self.node_id = node_id
        self._codec = codec
        self._send = send
        self._lock = lock if lock is not None else threading.RLock()
        self._rng = random.Random(f"{seed}:{node_id}:faults")
        self._drop_share = 0.0
        self._corrupt_share = 0.0
        self.frozen = False
        self.received: Counter[str] = Counter()
        self._u = 0.0  # the last drive command: a hung MCU's valve keeps it
        dt = config.timing.control_period
        self.leg = make_leg(
            config.actuator, config.hydraulic, config.ballscrew, config.stroke, dt, initial_extension
        )
        self.encoder = Encoder(
            config.encoder.resolution, config.encoder.noise, random.Random(f"{seed}:{node_id}:encoder")
        )
        self.firmware = engine(node_id, config, codec=codec, hal=self)

    def __getattr__(self, name: str) -> Any:  # any of the firmware's: NodeLogic's and CNode's differ
        """The firmware's own state (sm, buffer, loop, setpoint, tick, config, ...)."""
        if name == "firmware":  # not set yet: no recursion during __init__
            raise AttributeError(name)
        return getattr(self.firmware, name)

    # -- the firmware's hardware (its hal) ----------------------------------------------------

    def send(self, msg: can.Message) -> None:
        """The CAN controller: put a frame on the bus."""
        self._send(msg)

    def read_encoder(self) -> int:
        """The encoder's reading of the leg now, in counts."""
        return self.encoder.count(self.leg.position)

    @property
    def encoder_ok(self) -> bool:
        """False while the encoder's signal is lost."""
        return self.encoder.ok

    # -- what the host and tests read ---------------------------------------------------------

    @property
    def state(self) -> NodeState:
        """protocol.NodeState."""
        with self._lock:
            return self.firmware.state

    @property
    def faults(self) -> Fault:
        """Latched fault bits (protocol.Fault)."""
        with self._lock:
            return self.firmware.faults

    @property
    def true_extension(self) -> float:
        """The actuator's real extension (m), ground truth for the simulation."""
        with self._lock:
            return self.leg.position

    @property
    def counters(self) -> Counter[str]:
        """The firmware's counts (frames by kind and refusal, ...) and the board's: frames
        `received`, `injected_loss`, `injected_corruption`."""
        with self._lock:
            return self.firmware.counters + self.received

    # -- the runtime's calls ------------------------------------------------------------------

    def step(self) -> None:
        """One control period of the board alone: the firmware's step drives or holds the leg (a
        hung MCU's valve keeps its last opening; its clock runs on). The runtime steps all its
        boards through its engine."""
        if self.frozen:
            self.coast()
            self.firmware.stall()
        else:
            self.actuate(self.firmware.step())

    def actuate(self, u: float | None) -> None:
        """Drive the actuator with the firmware's command u, or hold the leg (None)."""
        if u is None:
            self._u = 0.0
            self.leg.hold()
        else:
            self._u = u
            self.leg.step(u)

    def coast(self) -> None:
        """A period of a hung MCU: the valve keeps its last opening."""
        self.leg.step(self._u)

    def deferrable_steps(self) -> int:
        """Steps that may run late (firmware_sim/logic.py); none while frozen (the valve as it was)."""
        return 0 if self.frozen else self.firmware.deferrable_steps()

    def handle(self, msg: can.Message, kind: str, frame: Frame | None = None, since: int = 0) -> None:
        """A frame of `kind` reaching the node: lost or corrupted here when injected, else the
        firmware's (`frame` = the runtime's decode of a broadcast frame; `since` = us after the
        last step began)."""
        admitted = self.admit(msg, kind)
        if admitted is not None:
            self.firmware.handle(admitted, kind, frame if admitted is msg else None, since)

    def admit(self, msg: can.Message, kind: str) -> can.Message | None:
        """The frame as it reaches the firmware: None when the MCU is hung or the frame is
        lost, a corrupted copy when it is corrupted (injected faults), else `msg` itself."""
        if self.frozen:
            return None
        self.received["received"] += 1
        if self._drop_share and self._rng.random() < self._drop_share:
            self.received["injected_loss"] += 1
            return None
        if self._corrupt_share and self._rng.random() < self._corrupt_share:
            self.received["injected_corruption"] += 1
            return self._corrupted(msg, kind)
        return msg

    def foreign(self) -> None:
        """A frame on an identifier the protocol does not use went by."""
        if not self.frozen:
            self.firmware.foreign()

    def internal_error(self) -> None:
        """The firmware failed handling a frame: it latches INTERNAL and stops."""
        self.firmware.internal_error()

    # -- fault injection ----------------------------------------------------------------------

    def inject_frame_loss(self, share: float) -> None:
        """Lose this share (0..1) of the frames addressed to the node before the handler sees them."""
        with self._lock:
            self._drop_share = _share(share)

    def inject_corruption(self, share: float) -> None:
        """Corrupt this share (0..1) of received frames: a flipped payload bit on E2E-protected
        frames, a truncated DLC on the others (which only CAN's own CRC would protect)."""
        with self._lock:
            self._corrupt_share = _share(share)

    def freeze(self) -> None:
        """Hang the MCU: no frames handled or sent, no control; the valve keeps its last command."""
        with self._lock:
            self.frozen = True

    def unfreeze(self) -> None:
        """Resume a frozen MCU (its watchdogs then see the time it lost)."""
        with self._lock:
            self.frozen = False

    def inject_encoder_fault(self) -> None:
        """Lose the encoder signal (its reading freezes, the firmware sees the loss)."""
        with self._lock:
            self.encoder.ok = False

    def clear_encoder_fault(self) -> None:
        """Restore the encoder signal."""
        with self._lock:
            self.encoder.ok = True

    def reboot(self) -> None:
        """Power-cycle the MCU (watchdog reset): BOOT, faults cleared, leg where it is."""
        with self._lock:
            self.frozen = False
            self.firmware.reboot()

    def _corrupted(self, msg: can.Message, kind: str) -> can.Message:
        data = bytearray(msg.data)
        if len(data) > 1 and self._codec.is_protected(kind):
            bit = self._rng.randrange(8, 8 * len(data))  # a payload bit (byte 0 is the CRC)
            data[bit // 8] ^= 1 << (bit % 8)
        else:
            data = data[:-1] if data else bytearray(b"\0")
        return can.Message(
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            data=data,
            dlc=len(data),
            timestamp=msg.timestamp,
        )


def _share(share: float) -> float:
    share = float(share)
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must be within 0..1, got {share}")
    return share
