"""The codec packs and unpacks the frames itself, from the layout cantools reads out of the DBC
(protocol/codec.py); cantools' own encode and decode are the reference: for every kind, random
in-range signals give the same bytes, and any payload decodes to the same values or is
refused for the same reason."""

from __future__ import annotations

from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.signals import ADDRESSES, KINDS, to_wire
from harness.strategies import frames, signals_of
from protocol import Codec, ProtocolError, default_codec
from protocol.crc import e2e_crc

CODEC = default_codec()
SETTINGS = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


def _with_crc(spec, data: bytes) -> bytes:
    """`data` with the E2E CRC in byte 0 where the kind is protected."""
    return bytes([e2e_crc(spec.frame_id, data)]) + data[1:] if spec.protected else data


@pytest.mark.parametrize("kind", KINDS)
@SETTINGS
@given(data=st.data())
def test_encode_gives_cantools_bytes(kind, data):
    kind, node, signals = data.draw(frames((kind,)))
    spec = CODEC._spec(kind, node)
    wire = {s.dbc: to_wire(kind, s.name, signals[s.name]) for s in spec.fields}
    if spec.protected:
        wire["CRC"] = 0
    reference = spec.message.encode(wire, scaling=True, padding=False, strict=True)
    assert bytes(CODEC.encode(kind, node, **signals).data) == _with_crc(spec, reference)


def _cantools_decode(spec, data: bytes):
    """What the codec must make of `data` (CRC good), by cantools: the out-of-range signal
    first in the frame, or the signals converted as the codec converts them."""
    raw = CODEC.db.decode_message(spec.frame_id, data, decode_choices=False, scaling=False)
    scaled = CODEC.db.decode_message(spec.frame_id, data, decode_choices=False, scaling=True)
    for s in spec.fields:
        if not s.raw_min <= raw[s.dbc] <= s.raw_max:
            return s.name
    return {s.name: s.to_python(scaled[s.dbc]) if s.to_python else scaled[s.dbc] for s in spec.fields}


@pytest.mark.parametrize("kind, node", [a for a in ADDRESSES if a[1] in (None, 1, 6)])
@SETTINGS
@given(data=st.data())
def test_decode_gives_cantools_values_or_the_same_refusal(kind, node, data):
    spec = CODEC._spec(kind, node)
    valid = signals_of(kind, node).map(lambda signals: bytes(CODEC.encode(kind, node, **signals).data))
    data = _with_crc(spec, data.draw(st.one_of(valid, st.binary(min_size=spec.length, max_size=spec.length))))
    want = _cantools_decode(spec, data)
    msg = can.Message(arbitration_id=spec.frame_id, is_extended_id=False, data=data)
    if isinstance(want, str):
        with pytest.raises(ProtocolError) as err:
            CODEC.decode(msg)
        assert err.value.reason == "out_of_range" and f": {want}: " in str(err.value)
        return
    got = CODEC.decode(msg).signals
    assert got == want
    assert {k: type(v) for k, v in got.items()} == {k: type(v) for k, v in want.items()}


def test_a_conversion_the_codec_does_not_inline_is_cantools_own(tmp_path):
    """An integer scale and offset (cantools' LinearIntegerConversion; the packaged DBC has
    none) goes through cantools' conversion object, both ways."""
    text = (Path(__file__).parents[1] / "protocol" / "stewart.dbc").read_text()
    dbc = tmp_path / "scaled.dbc"
    dbc.write_text(text.replace(" SG_ BadCrc : 0|8@1+ (1,0) [0|255]", " SG_ BadCrc : 0|8@1+ (2,10) [10|520]"))
    codec = Codec(str(dbc))
    spec = codec._spec("diagnostic", 1)
    assert {s.name: s.conversion for s in spec.fields}["bad_crc"] == "cantools"
    others = {s.name: 0 for s in spec.fields if s.name != "bad_crc"}
    for value in (10, 11, 13.0, 251.5, 520):
        msg = codec.encode("diagnostic", 1, bad_crc=value, **others)
        wire = {s.dbc: 0 for s in spec.fields} | {"BadCrc": value}
        assert bytes(msg.data) == spec.message.encode(wire, scaling=True, padding=False, strict=True)
        want = codec.db.decode_message(spec.frame_id, bytes(msg.data), decode_choices=False)["BadCrc"]
        got = codec.decode(msg).signals["bad_crc"]
        assert got == want and type(got) is type(want)


@pytest.mark.parametrize("kind, node", [("status", 3), ("setpoint", 1), ("sync", None)])
@SETTINGS
@given(data=st.data())
def test_encoder_of_an_address_is_encode(kind, node, data):
    signals = data.draw(signals_of(kind, node))
    assert bytes(CODEC.encoder(kind, node)(signals).data) == bytes(CODEC.encode(kind, node, **signals).data)
