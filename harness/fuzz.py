"""Fuzzing the protocol decoder and the firmware's frame handler (hypothesis, from the test
extra: `pip install -e '.[test]'`).

Properties: only ProtocolError ever escapes `Codec.decode`; `LinkNode.handle` never raises;
no random frame moves a leg: a DISABLED node's actuator stays put whatever it is sent, and
an ENABLED node never accepts a setpoint whose CRC is wrong. The CRC is checked by an
independent bit-by-bit CRC-8 SAE J1850 (`harness.faults.crc8_reference`), not by the codec.

`fuzzers(examples)` builds the hypothesis tests with a given number of examples: CI runs a
few hundred, `python -m benchmarks reliability` runs 10 000 or more each.
"""

from __future__ import annotations

import math

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.direct import NODE, LoneNode
from harness.faults import crc_ok
from protocol import Command, NodeState, ProtocolError, default_codec
from protocol.frames import BROADCAST, HOST_TO_NODE, NODE_IDS, NODE_TO_HOST

CODEC = default_codec()
KNOWN_IDS = sorted(
    {CODEC.frame_id(k, n) for k in HOST_TO_NODE + NODE_TO_HOST for n in NODE_IDS}
    | {CODEC.frame_id(k) for k in BROADCAST}
)


def _valid(kind: str, node, draw) -> can.Message:
    """A well-formed frame of `kind` with drawn signal values (within range)."""
    signals = {}
    for name in CODEC.signal_names(kind):
        low, high = CODEC.limits(kind, name)
        signals[name] = (
            draw(st.floats(low, high, allow_nan=False))
            if not float(low).is_integer() or not float(high).is_integer()
            else draw(st.integers(int(low), int(high)))
        )
    try:
        return CODEC.encode(kind, node, **signals)
    except ProtocolError:  # an enum signal given a value outside its members
        return CODEC.encode(kind, node, **{**signals, **_defaults(kind)})


def _defaults(kind: str) -> dict:
    return {"command": {"command": Command.ENABLE, "sequence": 0}}.get(kind, {})


@st.composite
def raw_frames(draw) -> can.Message:
    """Anything a bus could carry: a known or random id, standard or extended, 0..8 bytes,
    a DLC that may disagree with the data, error/remote flags."""
    extended = draw(st.booleans()) and draw(st.booleans())
    frame_id = draw(st.sampled_from(KNOWN_IDS) | st.integers(0, 0x1FFFFFFF if extended else 0x7FF))
    data = draw(st.binary(min_size=0, max_size=8))
    msg = can.Message(
        arbitration_id=frame_id,
        is_extended_id=extended,
        data=data,
        is_remote_frame=draw(st.booleans()) and draw(st.booleans()) and draw(st.booleans()),
    )
    if draw(st.booleans()) and draw(st.booleans()):
        msg.dlc = draw(st.integers(0, 15))
    return msg


@st.composite
def mutated_frames(draw, kinds=HOST_TO_NODE + BROADCAST + NODE_TO_HOST) -> can.Message:
    """A valid frame with a few bits flipped, a byte replaced or the length changed."""
    kind = draw(st.sampled_from(kinds))
    node = None if kind in BROADCAST else draw(st.sampled_from(NODE_IDS))
    msg = _valid(kind, node, draw)
    data = bytearray(msg.data)
    how = draw(st.sampled_from(("flip", "flip", "byte", "truncate", "extend")))
    if how == "flip":
        for bit in draw(st.lists(st.integers(0, 8 * len(data) - 1), min_size=1, max_size=3)):
            data[bit // 8] ^= 1 << (bit % 8)
    elif how == "byte":
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    elif how == "truncate":
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif len(data) < 8:
        data += bytes(draw(st.binary(min_size=1, max_size=8 - len(data))))
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=bytes(data))


ANY_FRAME = raw_frames() | mutated_frames()


# ------------------------------------------------------------------ a node to fuzz


def _fresh(cache: dict, enabled: bool) -> LoneNode:
    """The cached node if it is still in the state the property needs, else a new one."""
    want = NodeState.ENABLED if enabled else NodeState.DISABLED
    node = cache.get(enabled)
    if node is None or node.node.state is not want or node.runtime.counters["internal_errors"]:
        node = cache[enabled] = LoneNode(enabled)
    return node


# ------------------------------------------------------------------ the properties


def fuzzers(examples: int, derandomize: bool = True) -> dict:
    """name -> a hypothesis test running `examples` examples."""
    config = settings(
        max_examples=examples,
        deadline=None,
        derandomize=derandomize,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    nodes: dict = {}

    @config
    @given(ANY_FRAME)
    def decoder_raises_only_protocol_error(msg):
        try:
            frame = CODEC.decode(msg)
        except ProtocolError as error:
            assert error.reason and str(error)
            return
        assert not msg.is_extended_id and len(msg.data) == msg.dlc
        if CODEC.is_protected(frame.kind):
            assert crc_ok(msg), f"bad CRC accepted: {msg}"
        for value in frame.signals.values():
            assert not isinstance(value, float) or math.isfinite(value)

    @config
    @given(st.lists(ANY_FRAME, min_size=1, max_size=4))
    def disabled_node_never_moves(frames):
        fuzz = _fresh(nodes, enabled=False)
        node = fuzz.node
        before = node.true_extension
        for msg in frames:
            fuzz.deliver(msg)
            fuzz.sync()
            if node.state is NodeState.DISABLED:
                assert node.true_extension == before, f"DISABLED leg moved after {msg}"
            else:  # a frame that was a valid command (e.g. ENABLE): a new node next time
                break
        assert fuzz.runtime.counters["internal_errors"] == 0

    @config
    @given(st.lists(mutated_frames(kinds=("setpoint",)) | raw_frames(), min_size=1, max_size=4))
    def enabled_node_accepts_no_bad_crc_setpoint(frames):
        fuzz = _fresh(nodes, enabled=True)
        node = fuzz.node
        setpoint_id = CODEC.frame_id("setpoint", NODE)
        for msg in frames:
            accepted = node.counters["rx_setpoint"]
            fuzz.deliver(msg)
            if node.counters["rx_setpoint"] != accepted:
                assert msg.arbitration_id == setpoint_id and crc_ok(msg), f"setpoint accepted: {msg}"
        assert fuzz.runtime.counters["internal_errors"] == 0

    return {
        "decoder": decoder_raises_only_protocol_error,
        "disabled node": disabled_node_never_moves,
        "enabled node": enabled_node_accepts_no_bad_crc_setpoint,
    }
