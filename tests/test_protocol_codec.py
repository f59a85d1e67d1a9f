"""Codec: round trips of every frame, strict decoding, fuzzing, E2E CRC and alive counters."""

from __future__ import annotations

import math

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.signals import ADDRESSES, KINDS, PROTECTED, extreme_signals
from harness.strategies import frames
from protocol import (
    Codec,
    Command,
    E2EReceiver,
    E2ESender,
    Fault,
    Frame,
    NodeState,
    ProtocolError,
    crc8_sae_j1850,
    dbcgen,
    default_codec,
)
from protocol.crc import e2e_crc
from protocol.enums import fault_code, fault_from_code
from protocol.frames import BROADCAST, HOST_TO_NODE, NODE_TO_HOST, TIME_WRAP, wire_time

CODEC = default_codec()
SETTINGS = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


def test_crc8_check_value():
    assert crc8_sae_j1850(b"123456789") == 0x4B
    assert crc8_sae_j1850(b"") == 0x00


def test_every_frame_kind_and_node_is_addressable():
    assert {k for k, _ in ADDRESSES} == {
        "estop",
        "sync",
        "emcy",
        "setpoint",
        "status",
        "command",
        "command_ack",
        "diagnostic",
        "param_request",
        "param_reply",
        "heartbeat",
        "host_heartbeat",
    }
    assert {n for k, n in ADDRESSES if k == "status"} == set(range(1, 7))
    assert CODEC.frame_id("setpoint", 3) == 0x103 and CODEC.frame_id("estop") == 0
    assert CODEC.frame_id("diagnostic", 6) == 0x486


def test_every_frame_is_protected_but_the_diagnostics():
    assert set(PROTECTED) == set(HOST_TO_NODE + BROADCAST + NODE_TO_HOST) - {"diagnostic"}


@pytest.mark.parametrize("kind", KINDS)
@SETTINGS
@given(data=st.data())
def test_round_trip_every_message(kind, data):
    kind, node, signals = data.draw(frames((kind,)))
    msg = CODEC.encode(kind, node, **signals)
    assert not msg.is_extended_id and msg.dlc == len(msg.data)
    decoded = CODEC.decode(msg)
    assert (decoded.kind, decoded.node) == (kind, node)
    assert set(decoded.signals) == set(signals)
    for spec in CODEC._spec(kind, node).signals:
        if spec.dbc == "CRC":
            continue
        got, want = decoded.signals[spec.name], signals[spec.name]
        tol = abs(want) * 1e-7 if spec.is_float else spec.to_raw_scale.scale * 0.5
        assert math.isclose(got, want, abs_tol=tol + 1e-12), (kind, spec.name, got, want)


@pytest.mark.parametrize("kind", KINDS)
@SETTINGS
@given(data=st.data())
def test_a_decoded_frame_encodes_to_the_same_bytes(kind, data):
    kind, node, signals = data.draw(frames((kind,)))
    msg = CODEC.encode(kind, node, **signals)
    decoded = CODEC.decode(msg)
    assert bytes(CODEC.encode(kind, node, **decoded.signals).data) == bytes(msg.data)


@pytest.mark.parametrize("kind, node", ADDRESSES)
@pytest.mark.parametrize("high", [False, True])
def test_both_ends_of_every_range_round_trip(kind, node, high):
    signals = extreme_signals(kind, node, high)
    decoded = CODEC.decode(CODEC.encode(kind, node, **signals)).signals
    assert {k: float(v) for k, v in decoded.items()} == pytest.approx(
        {k: float(v) for k, v in signals.items()}, rel=1e-7, abs=1e-12
    )
    assert CODEC.encode(kind, node, **decoded).data == CODEC.encode(kind, node, **signals).data


#: (kind, position resolution m, velocity resolution m/s, velocity range m/s)
RESOLUTIONS = {"setpoint": (1e-7, 1e-5, 0.32), "status": (1e-6, 5e-5, 0.4)}


@SETTINGS
@given(
    kind=st.sampled_from(sorted(RESOLUTIONS)),
    node=st.integers(1, 6),
    position=st.floats(-0.5, 0.5),
    speed=st.floats(-1.0, 1.0),
    t=st.floats(0.0, 1e6),
)
def test_round_trip_si_values_within_resolution(kind, node, position, speed, t):
    pos_res, vel_res, vel_range = RESOLUTIONS[kind]
    velocity = speed * vel_range
    extra = (
        {"state": NodeState.ENABLED, "following_error": 0.0, "fault": Fault(0)}
        if kind == "status"
        else {"time": wire_time(t)}
    )
    msg = CODEC.encode(kind, node, alive=3, position=position, velocity=velocity, **extra)
    got = CODEC.decode(msg).signals
    assert abs(got["position"] - position) <= pos_res / 2 + 1e-12
    assert abs(got["velocity"] - velocity) <= vel_res / 2 + 1e-12
    assert got.get("time") == extra.get("time")


@SETTINGS
@given(t=st.floats(0.0, 1e6))
def test_wire_time_is_the_bus_time_in_ms_modulo_4096(t):
    ms = CODEC.decode(CODEC.encode("sync", None, alive=0, time=wire_time(t))).signals["time"]
    assert round(TIME_WRAP * 1000) == 4096 and 0 <= ms < 4096
    assert abs((ms - t * 1000.0 + 2048) % 4096 - 2048) <= 0.5 + 1e-6


def test_enums_come_back_as_enums():
    msg = CODEC.encode(
        "status",
        2,
        alive=0,
        state=NodeState.FAULT,
        position=0.0,
        velocity=0.0,
        following_error=0.0,
        fault=Fault.ESTOP | Fault.ENCODER,
    )
    f = CODEC.decode(msg)
    assert f.signals["state"] is NodeState.FAULT and f.signals["fault"] == Fault.ENCODER
    ack = CODEC.decode(
        CODEC.encode(
            "command_ack",
            1,
            alive=0,
            command=99,
            sequence=1,
            result=2,
            state=1,
            causes=Fault.HOST_HEARTBEAT_TIMEOUT | Fault.ENCODER,
        )
    )
    assert ack.signals["command"] == 99 and ack.signals["state"] is NodeState.DISABLED
    assert ack.signals["causes"] == Fault.HOST_HEARTBEAT_TIMEOUT | Fault.ENCODER
    assert isinstance(ack.signals["causes"], Fault)
    cmd = CODEC.decode(CODEC.encode("command", 1, alive=0, command=Command.HOME, sequence=7))
    assert cmd.signals["command"] is Command.HOME


@pytest.mark.parametrize("bit", [0, 1, 2, 3, 4, 5, 6, 7, 15])
def test_fault_code_names_each_defined_bit(bit):
    assert fault_from_code(fault_code(Fault(1 << bit))) == Fault(1 << bit)
    assert fault_code(Fault(0)) == 0 and fault_from_code(0) == Fault(0)


def _setpoint(**over):
    signals = {"alive": 1, "time": 100, "position": 0.01, "velocity": 0.0} | over
    return CODEC.encode("setpoint", 1, **signals)


def _with_crc(frame_id: int, data: bytes) -> can.Message:
    """A frame of `data` with a correct E2E CRC in byte 0."""
    return can.Message(
        arbitration_id=frame_id, is_extended_id=False, data=bytes([e2e_crc(frame_id, data)]) + data[1:]
    )


@pytest.mark.parametrize(
    "make, reason",
    [
        (lambda: can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\0" * 8), "unknown_id"),
        (lambda: can.Message(arbitration_id=0x101, is_extended_id=True, data=b"\0" * 8), "unknown_id"),
        (
            lambda: can.Message(arbitration_id=0x101, is_extended_id=False, data=bytes(_setpoint().data[:7])),
            "wrong_dlc",
        ),
        (
            lambda: can.Message(arbitration_id=0x101, is_extended_id=False, is_remote_frame=True, dlc=8),
            "bad_frame",
        ),
        (
            lambda: can.Message(
                arbitration_id=0x101,
                is_extended_id=False,
                data=bytes([_setpoint().data[0] ^ 1]) + bytes(_setpoint().data[1:]),
            ),
            "bad_crc",
        ),
        (
            lambda: can.Message(arbitration_id=0x102, is_extended_id=False, data=bytes(_setpoint().data)),
            "bad_crc",
        ),
        (
            lambda: can.Message(arbitration_id=0x080, is_extended_id=False, data=bytes(_setpoint().data[:3])),
            "bad_crc",
        ),
        (lambda: _with_crc(0x000, b"\x00\x50"), "out_of_range"),  # reason 5
        (lambda: can.Message(arbitration_id=0x000, is_extended_id=False, data=b"\x00"), "wrong_dlc"),
    ],
)
def test_decode_errors(make, reason):
    with pytest.raises(ProtocolError) as err:
        CODEC.decode(make())
    assert err.value.reason == reason
    assert "0x" in str(err.value) and "\n" not in str(err.value)


def test_out_of_range_alive_is_refused_even_with_a_good_crc():
    data = bytearray(_setpoint().data)
    data[1] = (data[1] & 0xF0) | 15
    data[0] = e2e_crc(0x101, bytes(data))
    with pytest.raises(ProtocolError) as err:
        CODEC.decode(can.Message(arbitration_id=0x101, is_extended_id=False, data=bytes(data)))
    assert err.value.reason == "out_of_range" and "alive" in str(err.value)


@pytest.mark.parametrize(
    "call, reason",
    [
        (lambda: CODEC.encode("nope", 1), "unknown_kind"),
        (lambda: CODEC.encode("setpoint", 7, alive=0, time=0, position=0, velocity=0), "bad_node"),
        (lambda: CODEC.encode("setpoint", None, alive=0, time=0, position=0, velocity=0), "bad_node"),
        (lambda: CODEC.encode("sync", 1, alive=0, time=0), "bad_node"),
        (lambda: CODEC.encode("setpoint", 1, alive=0, time=0, position=0), "missing_signal"),
        (lambda: CODEC.encode("sync", None, time=0), "missing_signal"),
        (
            lambda: CODEC.encode("setpoint", 1, alive=0, time=0, position=0, velocity=0, crc=3),
            "unknown_signal",
        ),
        (lambda: CODEC.encode("sync", None, alive=0, time=0, tick=1), "unknown_signal"),
        (lambda: CODEC.encode("setpoint", 1, alive=0, time=0, position=0.9, velocity=0), "out_of_range"),
        (lambda: CODEC.encode("setpoint", 1, alive=0, time=0, position=0, velocity=0.33), "out_of_range"),
        (lambda: CODEC.encode("setpoint", 1, alive=0, time=4096, position=0, velocity=0), "out_of_range"),
        (lambda: CODEC.encode("setpoint", 1, alive=15, time=0, position=0, velocity=0), "out_of_range"),
        (lambda: CODEC.encode("setpoint", 1, alive=0, time=0, position=math.nan, velocity=0), "out_of_range"),
        (lambda: CODEC.encode("setpoint", 1, alive=0, time=0, position="x", velocity=0), "out_of_range"),
        (lambda: CODEC.encode("command", 1, alive=0, command=16, sequence=0), "out_of_range"),
        (lambda: CODEC.encode("param_request", 1, alive=0, param=1, write=1, value=math.inf), "out_of_range"),
    ],
)
def test_encode_errors(call, reason):
    with pytest.raises(ProtocolError) as err:
        call()
    assert err.value.reason == reason


@settings(max_examples=1000, deadline=None, derandomize=True)
@given(
    fid=st.one_of(st.sampled_from(sorted(CODEC._by_id)), st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF)),
    extended=st.booleans(),
    data=st.binary(min_size=0, max_size=8),
)
def test_fuzz_decoder_raises_only_protocol_error(fid, extended, data):
    if not extended and fid > 0x7FF:
        fid &= 0x7FF
    msg = can.Message(arbitration_id=fid, is_extended_id=extended, data=data)
    try:
        frame = CODEC.decode(msg)
    except ProtocolError as err:
        assert err.reason in {"unknown_id", "wrong_dlc", "bad_crc", "out_of_range", "bad_frame"}
    else:
        assert isinstance(frame, Frame)


@pytest.mark.parametrize("kind", PROTECTED)
@SETTINGS
@given(data=st.data())
def test_any_single_bit_flip_of_a_protected_frame_is_caught(kind, data):
    kind, node, signals = data.draw(frames((kind,)))
    payload = bytearray(CODEC.encode(kind, node, **signals).data)
    bit = data.draw(st.integers(0, 8 * len(payload) - 1))
    payload[bit // 8] ^= 1 << (bit % 8)
    with pytest.raises(ProtocolError) as err:
        CODEC.decode(
            can.Message(arbitration_id=CODEC.frame_id(kind, node), is_extended_id=False, data=bytes(payload))
        )
    assert err.value.reason == "bad_crc"


def test_saturate_and_limits():
    assert CODEC.limits("status", "following_error") == (-0.00512, 0.00511)
    out = CODEC.saturate("status", velocity=3.0, following_error=-1.0)
    assert out == {"velocity": 0.40955, "following_error": -0.00512}


def _status_with_alive(alive):
    return Frame("status", 4, {"alive": alive})


def test_receiver_accepts_fresh_drops_repeated_and_stale():
    rx = E2EReceiver(max_delta=3)
    verdicts = [rx.check(_status_with_alive(a)) for a in (3, 4, 4, 7, 12, 13, 0, 0)]
    assert verdicts == [True, True, False, True, False, True, True, False]
    assert rx.counts["repeated"] == 2 and rx.counts["stale"] == 1 and rx.counts["lost"] == 3
    assert rx.check(Frame("heartbeat", 4, {"version": 2}))  # not protected: always fresh
    rx.reject(ProtocolError("bad_crc", "x"))
    assert rx.counts["bad_crc"] == 1 and rx.dropped == 4


def test_receiver_keeps_one_counter_per_kind_and_node():
    rx = E2EReceiver()
    assert rx.check(Frame("status", 1, {"alive": 5})) and rx.check(Frame("status", 2, {"alive": 5}))
    assert rx.check(Frame("setpoint", 1, {"alive": 5}))
    assert not rx.check(Frame("status", 1, {"alive": 5}))
    rx.reset("status", 1)
    assert rx.check(Frame("status", 1, {"alive": 5}))


def test_sender_counts_0_to_14_per_kind_and_node():
    sender, rx = E2ESender(CODEC), E2EReceiver(max_delta=1)
    seen = []
    for _ in range(16):
        f = CODEC.decode(sender.encode("setpoint", 2, time=0, position=0.0, velocity=0.0))
        assert rx.check(f)
        seen.append(f.signals["alive"])
    assert seen == list(range(15)) + [0]
    assert (
        CODEC.decode(sender.encode("setpoint", 3, time=0, position=0.0, velocity=0.0)).signals["alive"] == 0
    )
    assert CODEC.decode(sender.encode("sync", None, time=1)).signals == {"alive": 0, "time": 1}
    assert CODEC.decode(sender.encode("host_heartbeat", None, version=2)).signals == {
        "alive": 0,
        "version": 2,
    }
    assert CODEC.decode(
        sender.encode("diagnostic", 1, **dict.fromkeys(CODEC.signal_names("diagnostic"), 0))
    ).signals == dict.fromkeys(CODEC.signal_names("diagnostic"), 0)


def test_codec_loads_a_dbc_from_a_path(tmp_path):
    path = tmp_path / "copy.dbc"
    path.write_text(dbcgen.render(), encoding="ascii")
    assert Codec(str(path)).version == CODEC.version == dbcgen.PROTOCOL_VERSION


def test_codec_refuses_a_missing_dbc_in_one_line(tmp_path):
    with pytest.raises(ProtocolError) as err:
        Codec(str(tmp_path / "none.dbc"))
    assert err.value.reason == "bad_dbc" and "none.dbc" in str(err.value)


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda dbc: "\n".join(line for line in dbc.splitlines() if "ProtocolVersion" not in line),
            "no ProtocolVersion attribute",
        ),
        (
            lambda dbc: dbc.replace(
                "SG_ Version : 16|8@1+ (1,0) [0|255]", "SG_ Version : 16|8@1+ (1,0) [0|0]", 1
            ),
            "HOST_HEARTBEAT: Version: no declared range",
        ),
    ],
    ids=["no version", "no range"],
)
def test_codec_refuses_a_dbc_it_cannot_check_frames_with_in_one_line(tmp_path, edit, message):
    path = tmp_path / "edited.dbc"
    path.write_text(edit(dbcgen.render()), encoding="ascii")
    with pytest.raises(ProtocolError, match=message) as err:
        Codec(str(path))
    assert err.value.reason == "bad_dbc"
