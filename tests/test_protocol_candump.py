"""A candump log written by python-can's Logger decodes with `python -m cantools decode` to the
values the codec put in (protocol/SPEC.md's way of watching a bus)."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import can

from harness.signals import KINDS, to_wire
from protocol import (
    AckResult,
    Command,
    E2ESender,
    EStopReason,
    Fault,
    NodeState,
    Param,
    ParamResult,
    default_codec,
)
from protocol.codec import snake
from protocol.frames import wire_time

ROOT = Path(__file__).resolve().parents[1]
CODEC = default_codec()


def _one_cycle(sender: E2ESender, t: float) -> list[can.Message]:
    """The frames of one 5 ms control cycle at bus time t (s) with its host heartbeat, then one
    frame of every other kind."""
    msgs = [sender.encode("host_heartbeat", None, version=CODEC.version)]
    msgs += [
        sender.encode("setpoint", n, time=wire_time(t + 0.1), position=0.01 * n - 0.03, velocity=0.001 * n)
        for n in range(1, 7)
    ]
    msgs.append(sender.encode("sync", None, time=wire_time(t)))
    msgs += [
        sender.encode(
            "status",
            n,
            state=NodeState.ENABLED,
            position=0.01 * n - 0.03,
            velocity=0.0005 * n,
            following_error=-2e-5 * n,
            fault=Fault(0),
        )
        for n in range(1, 7)
    ]
    msgs += [
        sender.encode("command", 2, command=Command.ENABLE, sequence=5),
        sender.encode(
            "command_ack",
            2,
            command=Command.ENABLE,
            sequence=5,
            result=AckResult.CAUSE_ACTIVE,
            state=NodeState.DISABLED,
            causes=Fault.ENCODER,
        ),
        sender.encode("param_request", 3, write=1, param=Param.VELOCITY_LIMIT, value=0.25),
        sender.encode(
            "param_reply", 3, param=Param.VELOCITY_LIMIT, write=1, result=ParamResult.OK, value=0.25
        ),
        sender.encode(
            "heartbeat",
            4,
            state=NodeState.FAULT,
            version=CODEC.version,
            faults=Fault.ESTOP | Fault.ENCODER,
            uptime=12.5,
        ),
        sender.encode(
            "diagnostic",
            5,
            bad_crc=1,
            bad_counter=2,
            implausible=3,
            malformed=4,
            foreign=5,
            lead=100,
            lead_min=95,
            sync_gap=6,
        ),
        sender.encode(
            "emcy",
            4,
            fault=Fault.ESTOP,
            faults=Fault.ESTOP | Fault.ENCODER,
            state=NodeState.STOPPING,
            position=0.01,
        ),
        sender.encode("estop", None, reason=EStopReason.OPERATOR),
    ]
    return msgs


def test_candump_log_decodes_with_cantools_decode(tmp_path):
    log = tmp_path / "bus.log"
    sender = E2ESender(CODEC)
    logger = can.Logger(str(log))
    sent = []
    for cycle in range(3):
        for i, msg in enumerate(_one_cycle(sender, 4.0 + 0.005 * cycle)):
            msg.timestamp, msg.channel = 100.0 + 0.005 * cycle + 1e-5 * i, "vcan0"
            logger(msg)
            sent.append(msg)
    logger.stop()
    assert [m.arbitration_id for m in can.LogReader(str(log))] == [m.arbitration_id for m in sent]
    assert {CODEC.decode(m).kind for m in sent} == set(KINDS)

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "cantools",
            "decode",
            "--single-line",
            "--no-decode-choices",
            str(ROOT / "protocol" / "stewart.dbc"),
        ],
        input=log.read_text(),
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env=env,
    ).stdout.splitlines()
    assert len(out) == len(sent)
    for msg, line in zip(sent, out):
        name, body = re.search(r":: (\w+)\((.*)\)$", line).groups()
        frame = CODEC.decode(msg)
        assert name == CODEC.db.get_message_by_frame_id(msg.arbitration_id).name
        fields = dict(re.match(r"(\w+): (\S+)", part).groups() for part in body.split(", "))
        crc = fields.pop("CRC", None)
        assert (crc is not None) == CODEC.is_protected(frame.kind) and (
            crc is None or int(crc) == msg.data[0]
        ), line
        assert {snake(k) for k in fields} == set(frame.signals), line
        for key, text in fields.items():
            want = to_wire(frame.kind, snake(key), frame.signals[snake(key)])
            assert math.isclose(float(text), want, rel_tol=1e-12, abs_tol=1e-12), line
