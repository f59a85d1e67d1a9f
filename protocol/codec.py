"""Encode and decode the frames of stewart.dbc by kind and node id, on top of cantools.

cantools reads the DBC and stays the source of truth: each signal's bit layout, range and
conversion (its own `numeric_scaled_to_raw` / `raw_to_scaled`) are taken from its database at
load time, and this module packs and unpacks a frame itself, all its signals in one
little-endian integer (the DBC's signals are plain little-endian ones, fixed per frame), at
half the cost of going through cantools' encode and decode per frame;
tests/test_protocol_fastpath.py holds the bytes and the decoded values to cantools' own. On
top: the (kind, node) addressing, SI signal names in snake_case, enum conversion, the E2E CRC
and strict checks on decode.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import IntEnum
from functools import lru_cache, partial
from importlib import resources
from types import MappingProxyType
from typing import Any, NamedTuple, cast

import can
import cantools
from cantools.database import Database, Message, Signal
from cantools.database.conversion import BaseConversion, LinearConversion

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
_FLOAT32 = struct.Struct("<f")  # the DBC's float signals: IEEE single, little-endian


class ProtocolError(Exception):
    """A frame could not be encoded or decoded; `.reason` is a short code, e.g. "bad_crc".

    Reasons: unknown_kind, bad_node, missing_signal, unknown_signal, out_of_range,
    unknown_id, bad_frame, wrong_dlc, bad_crc; bad_dbc when the DBC itself cannot be loaded.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class Frame(NamedTuple):
    """A decoded frame: kind ("status", ...), node id (None for broadcast frames), signals in
    SI units by snake_case name (enums as IntEnum/IntFlag), receive timestamp in s. Immutable;
    a NamedTuple: a frozen dataclass cost a quarter of a SETPOINT decode to create."""

    kind: str
    node: int | None
    signals: Mapping[str, Any] = MappingProxyType({})
    timestamp: float = 0.0


def snake(name: str) -> str:
    """DBC signal name to its Python name: FollowingError -> following_error, CRC -> crc."""
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()


def _member(enum: type[IntEnum]) -> Callable[[int], Any]:
    """Converter raw int -> enum member, leaving values the enum does not define as int."""
    members = {m.value: m for m in enum}
    return lambda v: members.get(v, v)


#: Fault words as Fault flags; an enum's constructor costs more than the rest of a decode.
_fault_word = lru_cache(maxsize=4096)(Fault)
_DECODE_BY_SIGNAL: dict[str, Callable[[int], Any]] = {
    "State": _member(NodeState),
    "Command": _member(Command),
    "Param": _member(Param),
    "Reason": _member(EStopReason),
    "Fault": _fault_word,
    "Faults": _fault_word,
    "Causes": _fault_word,
}
_DECODE_BY_KIND: dict[tuple[str, str], Callable[[int], Any]] = {
    ("status", "Fault"): tuple(fault_from_code(code) for code in range(16)).__getitem__,  # a 4-bit code
    ("command_ack", "Result"): _member(AckResult),
    ("param_reply", "Result"): _member(ParamResult),
}
_ENCODE_BY_KIND: dict[tuple[str, str], Callable[[Any], Any]] = {
    ("status", "Fault"): lru_cache(maxsize=4096)(fault_code),
}


@dataclass(frozen=True, slots=True)
class _SignalSpec:
    """What the codec needs of one DBC signal: its names, range and converters, and where it
    lies in the frame read as one little-endian integer (bits start .. start + mask's length)."""

    dbc: str
    name: str
    minimum: float  # declared range, SI
    maximum: float
    raw_min: float
    raw_max: float
    low: float  # what the encoder takes (SI): the declared range and every decoded value
    high: float
    is_float: bool
    to_raw_scale: Any
    to_python: Callable[[Any], Any] | None
    from_python: Callable[[Any], Any] | None
    start: int  # bit of the signal's least significant bit
    mask: int  # (1 << length) - 1
    sign: int  # the sign bit of a signed integer signal (1 << (length - 1)), else 0
    to_raw: Callable[[float], Any]  # cantools' conversion: SI -> raw number
    to_scaled: Callable[[Any, bool], Any]  # raw number -> SI (decode_choices False)
    # how the codec runs that conversion, as cantools computes it: "identity" (raw = SI),
    # "linear" (SI = raw * scale + offset: cantools' LinearConversion, inlined), else "cantools"
    conversion: str
    scale: float
    offset: float


@dataclass(frozen=True)
class _MessageSpec:
    """One DBC message with its (kind, node) address; `fields` are its signals but the CRC."""

    kind: str
    node: int | None
    message: Message
    signals: tuple[_SignalSpec, ...]
    protected: bool
    frame_id: int
    length: int
    fields: tuple[_SignalSpec, ...]

    @property
    def label(self) -> str:
        return f"frame 0x{self.message.frame_id:03X} {self.message.name}"


def _signal_spec(kind: str, message: Message, sig: Signal) -> _SignalSpec:
    """Pre-computed limits (scaled and raw), converters and bit position of a signal."""
    if (
        sig.byte_order != "little_endian"
        or sig.multiplexer_ids
        or sig.is_multiplexer
        or (sig.is_float and sig.length != 32)
    ):
        raise ProtocolError(
            "bad_dbc",
            f"frame 0x{message.frame_id:03X} {message.name}: {sig.name}: the codec "
            "packs plain little-endian signals only (floats of 32 bits)",
        )
    lo, hi = sig.minimum, sig.maximum
    if lo is None or hi is None:
        raise ProtocolError(
            "bad_dbc",
            f"frame 0x{message.frame_id:03X} {message.name}: {sig.name}: no declared range "
            "(the codec checks every value against it)",
        )
    accepted: tuple[float, float]
    if sig.is_float:
        raw_lo, raw_hi = lo, hi
        accepted = (lo, hi)
    else:
        raw_lo = sig.conversion.numeric_scaled_to_raw(lo)
        raw_hi = sig.conversion.numeric_scaled_to_raw(hi)
        # raw * scale may land a rounding error past the declared bound (511 * 1e-5 > 0.00511):
        # the encoder takes back whatever the decoder returns.
        # (a number: without decode_choices cantools returns no choice names)
        scaled = [cast(float, sig.conversion.raw_to_scaled(raw, False)) for raw in (raw_lo, raw_hi)]
        accepted = (min(lo, scaled[0]), max(hi, scaled[1]))
    return _SignalSpec(
        sig.name,
        snake(sig.name),
        lo,
        hi,
        raw_lo,
        raw_hi,
        *accepted,
        sig.is_float,
        sig.conversion,
        _DECODE_BY_KIND.get((kind, sig.name), _DECODE_BY_SIGNAL.get(sig.name)),
        _ENCODE_BY_KIND.get((kind, sig.name)),
        sig.start,
        (1 << sig.length) - 1,
        1 << (sig.length - 1) if sig.is_signed and not sig.is_float else 0,
        sig.conversion.numeric_scaled_to_raw,
        sig.conversion.raw_to_scaled,
        _conversion(sig.conversion),
        sig.conversion.scale,
        sig.conversion.offset,
    )


def _conversion(conversion: BaseConversion) -> str:
    """How a cantools conversion is run per signal: "identity" for scale 1 and offset 0 (what
    cantools' own factory makes an IdentityConversion of, choices or not), "linear" for its
    LinearConversion, "cantools" (a call to the conversion object) for anything else."""
    if conversion.scale == 1 and conversion.offset == 0:
        return "identity"
    return "linear" if type(conversion) is LinearConversion else "cantools"


def _address(name: str) -> tuple[str, int | None]:
    """Message name to (kind, node): STATUS_3 -> ("status", 3), SYNC -> ("sync", None)."""
    head, _, tail = name.rpartition("_")
    if head and tail.isdigit():
        return head.lower(), int(tail)
    return name.lower(), None


def _load(path: str) -> tuple[Database, int]:
    """The cantools database of a DBC file, loaded strictly, and its ProtocolVersion;
    ProtocolError("bad_dbc") if unreadable."""
    try:
        db = cantools.database.load_file(path, database_format="dbc", strict=True)
    except (OSError, ValueError, cantools.database.UnsupportedDatabaseFormatError) as err:
        raise ProtocolError(
            "bad_dbc", f"{path}: {str(err).splitlines()[0] if str(err) else type(err).__name__}"
        ) from None
    if not isinstance(db, Database) or db.dbc is None or "ProtocolVersion" not in db.dbc.attributes:
        raise ProtocolError("bad_dbc", f"{path}: no ProtocolVersion attribute")
    return db, int(db.dbc.attributes["ProtocolVersion"].value)


class Codec:
    """The packaged stewart.dbc (or `dbc_path`), loaded strictly once, with encode/decode."""

    def __init__(self, dbc_path: str | None = None) -> None:
        if dbc_path is None:
            with resources.as_file(resources.files("protocol") / "stewart.dbc") as path:
                self.db, version = _load(str(path))
        else:
            self.db, version = _load(dbc_path)
        self._by_address: dict[tuple[str, int | None], _MessageSpec] = {}
        self._by_id: dict[int, _MessageSpec] = {}
        for message in self.db.messages:
            kind, node = _address(message.name)
            signals = tuple(_signal_spec(kind, message, s) for s in message.signals)
            spec = _MessageSpec(
                kind,
                node,
                message,
                signals,
                any(s.dbc == CRC_SIGNAL for s in signals),
                message.frame_id,
                message.length,
                tuple(s for s in signals if s.dbc != CRC_SIGNAL),
            )
            if spec.protected:
                crc = message.get_signal_by_name(CRC_SIGNAL)
                if (crc.start, crc.length) != (0, 8):
                    raise ProtocolError(
                        "bad_dbc",
                        f"{spec.label}: the E2E CRC must be byte 0 (CRC : 0|8), got {crc.start}|{crc.length}",
                    )
            self._by_address[(kind, node)] = spec
            self._by_id[message.frame_id] = spec
        self.kinds = tuple(sorted({k for k, _ in self._by_address}))
        self._protected = {spec.kind: spec.protected for spec in self._by_address.values()}
        self.version = version

    # -- addressing -------------------------------------------------------------------------

    def _spec(self, kind: str, node: int | None) -> _MessageSpec:
        spec = self._by_address.get((kind, node))
        if spec is not None:
            return spec
        if kind not in self.kinds:
            raise ProtocolError(
                "unknown_kind", f"unknown frame kind {kind!r}; known: {', '.join(self.kinds)}"
            )
        broadcast = (kind, None) in self._by_address
        want = "None (broadcast frame)" if broadcast else f"a node id {NODE_IDS[0]}..{NODE_IDS[-1]}"
        raise ProtocolError("bad_node", f"{kind}: node {node!r}: must be {want}")

    def is_protected(self, kind: str) -> bool:
        """True if frames of `kind` carry an alive counter and a CRC."""
        if kind not in self._protected:
            self._spec(kind, None)  # raises unknown_kind
        return self._protected[kind]

    def frame_id(self, kind: str, node: int | None = None) -> int:
        """The 11-bit arbitration id of (kind, node)."""
        return self._spec(kind, node).message.frame_id

    def signal_names(self, kind: str) -> tuple[str, ...]:
        """The signals a caller passes to `encode` for `kind` (the CRC is the codec's)."""
        node = None if (kind, None) in self._by_address else NODE_IDS[0]
        return tuple(s.name for s in self._spec(kind, node).fields)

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
        return self._pack(self._spec(kind, node), signals)

    def encoder(self, kind: str, node: int | None = None) -> Callable[[dict[str, Any]], can.Message]:
        """`encode` of one (kind, node) taking its signals as one dict, the address looked up
        once: for a frame sent over and over (STATUS at every SYNC), without a second copy of
        its keyword arguments."""
        return partial(self._pack, self._spec(kind, node))

    def _pack(self, spec: _MessageSpec, signals: dict[str, Any]) -> can.Message:
        packed = 0
        for s in spec.fields:
            try:
                value = signals[s.name]
            except KeyError:
                raise ProtocolError("missing_signal", f"{spec.label}: signal {s.name!r} missing") from None
            if s.from_python is not None:
                value = s.from_python(value)
            if not (
                (type(value) is float or (isinstance(value, int) and type(value) is not bool))
                and s.low <= value <= s.high
            ):
                value = self._checked(spec, s, value)  # the rest: other types, and every refusal
            if s.conversion != "identity":
                value = (value - s.offset) / s.scale if s.conversion == "linear" else s.to_raw(value)
            if s.is_float:
                packed |= int.from_bytes(_FLOAT32.pack(value), "little") << s.start
            else:
                packed |= (round(value) & s.mask) << s.start
        if len(signals) > len(spec.fields):
            extra = set(signals) - {s.name for s in spec.fields}
            raise ProtocolError(
                "unknown_signal",
                f"{spec.label}: unknown signal(s) {', '.join(sorted(extra))}; "
                f"it has {', '.join(self.signal_names(spec.kind))}",
            )
        data = bytearray(packed.to_bytes(spec.length, "little"))  # the CRC byte (CRC : 0|8) still 0
        if spec.protected:
            data[0] = e2e_crc(spec.frame_id, data)
        return can.Message(arbitration_id=spec.frame_id, is_extended_id=False, data=data, dlc=spec.length)

    @staticmethod
    def _checked(spec: _MessageSpec, s: _SignalSpec, value: Any) -> float:
        """`value` if it is a finite number within the signal's declared range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ProtocolError(
                    "out_of_range", f"{spec.label}: {s.name}: not a number: {value!r}"
                ) from None
        if not (math.isfinite(value) and s.low <= value <= s.high):
            raise ProtocolError(
                "out_of_range", f"{spec.label}: {s.name}: {value!r} outside [{s.minimum}, {s.maximum}]"
            )
        return float(value)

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
        if len(data) != spec.length or msg.dlc != len(data):
            raise ProtocolError(
                "wrong_dlc",
                f"{spec.label}: DLC {msg.dlc} with {len(data)} data bytes, expected {spec.length}",
            )
        if spec.protected:
            expected = e2e_crc(fid, data)
            if data[0] != expected:
                raise ProtocolError(
                    "bad_crc", f"{spec.label}: bad CRC 0x{data[0]:02X}, expected 0x{expected:02X}"
                )
        packed = int.from_bytes(data, "little")
        signals: dict[str, Any] = {}
        for s in spec.fields:
            bits = (packed >> s.start) & s.mask
            raw: float
            if s.is_float:
                raw = _FLOAT32.unpack(bits.to_bytes(4, "little"))[0]
            else:
                raw = bits - s.mask - 1 if bits & s.sign else bits
            if not (s.raw_min <= raw <= s.raw_max):  # NaN fails too
                raise ProtocolError(
                    "out_of_range",
                    f"{spec.label}: {s.name}: {s.to_scaled(raw, False)!r} outside [{s.minimum}, {s.maximum}]",
                )
            if s.conversion != "identity":
                raw = raw * s.scale + s.offset if s.conversion == "linear" else s.to_scaled(raw, False)
            signals[s.name] = s.to_python(raw) if s.to_python is not None else raw
        return Frame(spec.kind, spec.node, signals, float(msg.timestamp))


@lru_cache(maxsize=1)
def default_codec() -> Codec:
    """The shared Codec of the packaged stewart.dbc (loaded on first use)."""
    return Codec()
