"""Encode and decode the frames of stewart.dbc by kind and node id; a thin layer on cantools.

cantools packs and unpacks every byte; this module adds the (kind, node) addressing, SI
signal names in snake_case, enum conversion, the E2E CRC and strict checks on decode.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Any, Callable

import can
import cantools

from protocol.crc import e2e_crc
from protocol.enums import (
    AckResult,
    Command,
    EStopReason,
    Fault,
    NodeState,
    Param,
    ParamResult,
    fault_code,
    fault_from_code,
)
from protocol.frames import NODE_IDS

CRC_SIGNAL = "CRC"


class ProtocolError(Exception):
    """A frame could not be encoded or decoded; `.reason` is a short code, e.g. "bad_crc".

    Reasons: unknown_kind, bad_node, missing_signal, unknown_signal, out_of_range,
    unknown_id, bad_frame, wrong_dlc, bad_crc; bad_dbc when the DBC itself cannot be loaded.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class Frame:
    """A decoded frame: kind ("status", ...), node id (None for broadcast frames), signals in
    SI units by snake_case name (enums as IntEnum/IntFlag), receive timestamp in s."""

    kind: str
    node: int | None
    signals: dict[str, Any] = field(default_factory=dict)
    timestamp: float = 0.0


def snake(name: str) -> str:
    """DBC signal name to its Python name: FollowingError -> following_error, CRC -> crc."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()


def _member(enum: type) -> Callable[[int], Any]:
    """Converter raw int -> enum member, leaving values the enum does not define as int."""
    return lambda v: enum(v) if v in enum._value2member_map_ else v


_DECODE_BY_SIGNAL: dict[str, Callable[[int], Any]] = {
    "State": _member(NodeState), "Command": _member(Command), "Param": _member(Param),
    "Reason": _member(EStopReason), "Fault": Fault, "Faults": Fault, "Causes": Fault,
}
_DECODE_BY_KIND: dict[tuple[str, str], Callable[[int], Any]] = {
    ("status", "Fault"): fault_from_code,
    ("command_ack", "Result"): _member(AckResult),
    ("param_reply", "Result"): _member(ParamResult),
}
_ENCODE_BY_KIND: dict[tuple[str, str], Callable[[Any], Any]] = {("status", "Fault"): fault_code}


@dataclass(frozen=True)
class _SignalSpec:
    """What the codec needs of one DBC signal."""

    dbc: str
    name: str
    minimum: float  # declared range, SI
    maximum: float
    raw_min: float
    raw_max: float
    accepted: tuple[float, float]  # what the encoder takes (SI): the declared range and every decoded value
    is_float: bool
    to_raw_scale: Any
    to_python: Callable[[Any], Any] | None
    from_python: Callable[[Any], Any] | None


@dataclass(frozen=True)
class _MessageSpec:
    """One DBC message with its (kind, node) address."""

    kind: str
    node: int | None
    message: Any
    signals: tuple[_SignalSpec, ...]
    protected: bool

    @property
    def label(self) -> str:
        return f"frame 0x{self.message.frame_id:03X} {self.message.name}"


def _signal_spec(kind: str, sig) -> _SignalSpec:
    """Pre-computed limits (scaled and raw) and converters of a signal."""
    lo, hi = sig.minimum, sig.maximum
    if sig.is_float:
        raw_lo, raw_hi = lo, hi
        accepted = (lo, hi)
    else:
        raw_lo = sig.conversion.numeric_scaled_to_raw(lo)
        raw_hi = sig.conversion.numeric_scaled_to_raw(hi)
        # raw * scale may land a rounding error past the declared bound (511 * 1e-5 > 0.00511):
        # the encoder takes back whatever the decoder returns.
        scaled = [sig.conversion.raw_to_scaled(raw, decode_choices=False) for raw in (raw_lo, raw_hi)]
        accepted = (min(lo, scaled[0]), max(hi, scaled[1]))
    return _SignalSpec(sig.name, snake(sig.name), lo, hi, raw_lo, raw_hi, accepted, sig.is_float, sig.conversion,
                       _DECODE_BY_KIND.get((kind, sig.name), _DECODE_BY_SIGNAL.get(sig.name)),
                       _ENCODE_BY_KIND.get((kind, sig.name)))


def _address(name: str) -> tuple[str, int | None]:
    """Message name to (kind, node): STATUS_3 -> ("status", 3), SYNC -> ("sync", None)."""
    head, _, tail = name.rpartition("_")
    if head and tail.isdigit():
        return head.lower(), int(tail)
    return name.lower(), None


def _load(path: str):
    """The cantools database of a DBC file, loaded strictly; ProtocolError("bad_dbc") if unreadable."""
    try:
        return cantools.database.load_file(path, database_format="dbc", strict=True)
    except (OSError, ValueError, cantools.database.UnsupportedDatabaseFormatError) as err:
        raise ProtocolError("bad_dbc", f"{path}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None


class Codec:
    """The packaged stewart.dbc (or `dbc_path`), loaded strictly once, with encode/decode."""

    def __init__(self, dbc_path: str | None = None) -> None:
        if dbc_path is None:
            with resources.as_file(resources.files("protocol") / "stewart.dbc") as path:
                self.db = _load(str(path))
        else:
            self.db = _load(dbc_path)
        self._by_address: dict[tuple[str, int | None], _MessageSpec] = {}
        self._by_id: dict[int, _MessageSpec] = {}
        for message in self.db.messages:
            kind, node = _address(message.name)
            spec = _MessageSpec(kind, node, message, tuple(_signal_spec(kind, s) for s in message.signals),
                                any(s.name == CRC_SIGNAL for s in message.signals))
            if spec.protected:
                crc = message.get_signal_by_name(CRC_SIGNAL)
                if (crc.start, crc.length) != (0, 8):
                    raise ProtocolError("bad_dbc", f"{spec.label}: the E2E CRC must be byte 0 (CRC : 0|8), "
                                        f"got {crc.start}|{crc.length}")
            self._by_address[(kind, node)] = spec
            self._by_id[message.frame_id] = spec
        self.kinds = tuple(sorted({k for k, _ in self._by_address}))
        self.version = int(self.db.dbc.attributes["ProtocolVersion"].value)

    # -- addressing -------------------------------------------------------------------------

    def _spec(self, kind: str, node: int | None) -> _MessageSpec:
        spec = self._by_address.get((kind, node))
        if spec is not None:
            return spec
        if kind not in self.kinds:
            raise ProtocolError("unknown_kind", f"unknown frame kind {kind!r}; known: {', '.join(self.kinds)}")
        broadcast = (kind, None) in self._by_address
        want = "None (broadcast frame)" if broadcast else f"a node id {NODE_IDS[0]}..{NODE_IDS[-1]}"
        raise ProtocolError("bad_node", f"{kind}: node {node!r}: must be {want}")

    def is_protected(self, kind: str) -> bool:
        """True if frames of `kind` carry an alive counter and a CRC."""
        node = None if (kind, None) in self._by_address else NODE_IDS[0]
        return self._spec(kind, node).protected

    def frame_id(self, kind: str, node: int | None = None) -> int:
        """The 11-bit arbitration id of (kind, node)."""
        return self._spec(kind, node).message.frame_id

    def signal_names(self, kind: str) -> tuple[str, ...]:
        """The signals a caller passes to `encode` for `kind` (the CRC is the codec's)."""
        node = None if (kind, None) in self._by_address else NODE_IDS[0]
        return tuple(s.name for s in self._spec(kind, node).signals if s.dbc != CRC_SIGNAL)

    def limits(self, kind: str, signal: str) -> tuple[float, float]:
        """Declared (min, max) of a signal in SI units."""
        node = None if (kind, None) in self._by_address else NODE_IDS[0]
        for s in self._spec(kind, node).signals:
            if s.name == signal:
                return s.minimum, s.maximum
        raise ProtocolError("unknown_signal", f"{kind}: no signal {signal!r}")

    def saturate(self, kind: str, **signals: float) -> dict[str, float]:
        """`signals` with each number clamped to its declared range (for saturating fields
        such as STATUS velocity and following error)."""
        out = {}
        for name, value in signals.items():
            lo, hi = self.limits(kind, name)
            out[name] = min(max(value, lo), hi)
        return out

    # -- encode -----------------------------------------------------------------------------

    def encode(self, kind: str, node: int | None = None, **signals: Any) -> can.Message:
        """A can.Message of (kind, node) from SI signals by snake_case name; the CRC of a
        protected kind is computed here, its `alive` counter is the caller's."""
        spec = self._spec(kind, node)
        values: dict[str, Any] = {}
        for s in spec.signals:
            if s.dbc == CRC_SIGNAL:
                values[s.dbc] = 0
                continue
            if s.name not in signals:
                raise ProtocolError("missing_signal", f"{spec.label}: signal {s.name!r} missing")
            value = signals[s.name]
            if s.from_python is not None:
                value = s.from_python(value)
            values[s.dbc] = self._checked(spec, s, value)
        extra = set(signals) - {s.name for s in spec.signals if s.dbc != CRC_SIGNAL}
        if extra:
            raise ProtocolError("unknown_signal", f"{spec.label}: unknown signal(s) {', '.join(sorted(extra))}; "
                                f"it has {', '.join(self.signal_names(kind))}")
        fid = spec.message.frame_id
        # Every value was range-checked above, so cantools packs once without its own
        # (costly) strict checks; the CRC of a protected frame is its byte 0 (CRC : 0|8).
        data = bytearray(spec.message.encode(values, scaling=True, padding=False, strict=False))
        if spec.protected:
            data[0] = e2e_crc(fid, data)
        return can.Message(arbitration_id=fid, is_extended_id=False, data=data, dlc=len(data))

    @staticmethod
    def _checked(spec: _MessageSpec, s: _SignalSpec, value: Any) -> float:
        """`value` if it is a finite number within the signal's declared range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ProtocolError("out_of_range", f"{spec.label}: {s.name}: not a number: {value!r}") from None
        if not (math.isfinite(value) and s.accepted[0] <= value <= s.accepted[1]):
            raise ProtocolError("out_of_range",
                                f"{spec.label}: {s.name}: {value!r} outside [{s.minimum}, {s.maximum}]")
        return value

    # -- decode -----------------------------------------------------------------------------

    def decode(self, msg: can.Message) -> Frame:
        """The Frame of a received message; ProtocolError for an unknown id, a wrong DLC, a
        bad CRC or a value outside its declared range (alive counters: see E2EReceiver)."""
        fid = msg.arbitration_id
        if msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
            raise ProtocolError("bad_frame", f"frame 0x{fid:X}: error, remote or FD frame")
        spec = None if msg.is_extended_id else self._by_id.get(fid)
        if spec is None:
            kind = "extended" if msg.is_extended_id else "standard"
            raise ProtocolError("unknown_id", f"frame 0x{fid:X}: unknown {kind} id")
        data = bytes(msg.data)
        if len(data) != spec.message.length or msg.dlc != len(data):
            raise ProtocolError("wrong_dlc", f"{spec.label}: DLC {msg.dlc} with {len(data)} data bytes, "
                                f"expected {spec.message.length}")
        if spec.protected:
            expected = e2e_crc(fid, data)
            if data[0] != expected:
                raise ProtocolError("bad_crc", f"{spec.label}: bad CRC 0x{data[0]:02X}, expected 0x{expected:02X}")
        raw = self.db.decode_message(fid, data, decode_choices=False, scaling=False)
        signals: dict[str, Any] = {}
        for s in spec.signals:
            if s.dbc == CRC_SIGNAL:
                continue
            value = raw[s.dbc]
            if not (s.raw_min <= value <= s.raw_max):  # NaN fails too
                scaled = s.to_raw_scale.raw_to_scaled(value, decode_choices=False)
                raise ProtocolError("out_of_range",
                                    f"{spec.label}: {s.name}: {scaled!r} outside [{s.minimum}, {s.maximum}]")
            value = s.to_raw_scale.raw_to_scaled(value, decode_choices=False)
            signals[s.name] = s.to_python(value) if s.to_python is not None else value
        return Frame(spec.kind, spec.node, signals, float(msg.timestamp))


@lru_cache(maxsize=1)
def default_codec() -> Codec:
    """The shared Codec of the packaged stewart.dbc (loaded on first use)."""
    return Codec()
