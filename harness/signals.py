"""The frames of stewart.dbc for the protocol tests and benchmarks: every (kind, node) of the
DBC, each signal at the ends of its declared range, and the conversion of a signal between
the codec's value and the wire's number (the STATUS fault: a Fault in Python, a 4-bit code
on the wire). Needs nothing from the test extra; harness.strategies draws random frames.
"""

from __future__ import annotations

from protocol import default_codec
from protocol.codec import CRC_SIGNAL
from protocol.enums import fault_code, fault_from_code

CODEC = default_codec()
#: Every (kind, node) of the DBC, node None for a broadcast kind.
ADDRESSES = tuple(sorted(CODEC._by_address, key=lambda a: (a[0], a[1] or 0)))
KINDS = tuple(sorted({kind for kind, _ in ADDRESSES}))
PROTECTED = tuple(kind for kind in KINDS if CODEC.is_protected(kind))


def to_codec(kind: str, name: str, wire: float):
    """A signal's wire number as the codec takes it (STATUS fault: code -> Fault)."""
    return fault_from_code(int(wire)) if (kind, name) == ("status", "fault") else wire


def to_wire(kind: str, name: str, value) -> float:
    """A signal's codec value as the wire's number (STATUS fault: Fault -> code)."""
    return float(fault_code(value) if (kind, name) == ("status", "fault") else value)


def specs(kind: str, node: int | None):
    """The codec's signal specs of (kind, node) without the CRC (which the codec sets)."""
    return [s for s in CODEC._spec(kind, node).signals if s.dbc != CRC_SIGNAL]


def extreme_signals(kind: str, node: int | None, high: bool) -> dict:
    """Every signal of (kind, node) at the top (`high`) or bottom of its declared range."""
    return {s.name: to_codec(kind, s.name, s.maximum if high else s.minimum) for s in specs(kind, node)}
