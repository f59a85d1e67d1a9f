"""The fault matrix (harness.matrix), in lockstep: every row ends safe, within the bounds."""

from __future__ import annotations

import os
import signal

import can
import pytest

from firmware_sim import FirmwareRuntime
from harness.matrix import (
    KEEP_RUNNING,
    REASONS,
    SELF_STOP_BOUND,
    SELF_STOPPING,
    STOP_BOUND,
    scenarios,
)
from host.packaged import paper_cameras, paper_rig
from protocol import NodeState, default_codec

CASES = scenarios(quick=True)
#: Rows with a test of their own below, which checks them further: run once, there.
OWN_TESTS = ("stray_1000", "corrupt_1", "node_hang", "leaves_workspace")


def assert_ends_safe(name, row) -> None:
    """Every row: no bad-CRC frame accepted; a row that keeps running does; any other stops
    for its reason, every node it can reach stopped within the bound and at standstill."""
    assert row.extra.get("bad-CRC frames accepted", 0) == 0
    if name in KEEP_RUNNING:
        assert row.kept_running, row
        return
    assert not row.kept_running, row
    key = "SIG" if name.startswith("SIG") else name
    assert any(part in row.outcome for part in REASONS[key].split("|")), row.outcome
    if name == "process_killed":  # nothing left to stop: the host names the loss and ends
        return
    if name in SELF_STOPPING:  # nodes the host cannot reach stop at the end of their buffers
        assert row.extra["self-stop after the last buffered point, ms (worst)"] <= SELF_STOP_BOUND * 1e3, row
    if name not in ("host_silent", "adapter_gone"):  # the host stops every node it can reach
        assert row.stop_ms is not None and row.stop_ms <= STOP_BOUND * 1e3 + 1e-6, row
    assert row.standstill_ms is not None and row.standstill_ms < 200, row


SHARED = [(name, scenario) for name, scenario in CASES if name not in OWN_TESTS]


@pytest.mark.slow
@pytest.mark.parametrize("name, scenario", SHARED, ids=[name for name, _ in SHARED])
def test_fault_matrix_row_ends_safe(name, scenario):
    assert_ends_safe(name, scenario())


def test_a_stray_device_is_counted_and_never_moves_a_leg():
    row = dict(CASES)["stray_1000"]()
    assert_ends_safe("stray_1000", row)
    assert row.kept_running and row.extra["refused by the nodes"] >= row.extra["stray frames sent"] > 1000
    assert row.extra["largest leg error from the host's path, mm"] < 0.1


def test_corruption_is_counted_and_never_accepted():
    row = dict(CASES)["corrupt_1"]()
    assert_ends_safe("corrupt_1", row)
    assert row.kept_running and row.rejected > 0
    assert row.extra["bad-CRC frames accepted"] == 0 and row.extra["protected frames decoded"] > 1000


def test_hung_node_is_left_to_its_watchdog_and_then_holds():
    row = dict(CASES)["node_hang"]()
    assert_ends_safe("node_hang", row)
    assert row.stop_ms <= STOP_BOUND * 1e3 + 1e-6  # the five others
    assert row.extra["hung leg moves after reset, mm"] < 1e-3


def test_workspace_violation_is_refused_before_the_first_frame():
    row = dict(CASES)["leaves_workspace"]()
    assert_ends_safe("leaves_workspace", row)
    assert "leg_length_max" in row.extra["check_motion"]
    assert row.extra["SYNC periods before the refusal"] == 0
    assert row.extra["largest leg extension reached, mm"] < 320.0  # the nodes' soft stroke limit


def test_signal_before_the_legs_are_enabled_moves_nothing(monkeypatch):
    """SIGINT between bring-up and enable (e.g. while waiting for the cameras): the run ends
    without enabling a leg."""
    from host.cli import DESCRIPTION
    from host.commands import COMMANDS
    from host.loop.closed_loop import StopRequested
    from host.loop.link import LinkManager as Manager
    from stewart_common.cli import build_parser

    channel = f"reliability-signal-{os.getpid()}"
    node_bus = can.Bus(interface="virtual", channel=channel)
    original = Manager.bring_up

    def bring_up_then_signal(self, *args, **kwargs):
        original(self, *args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(Manager, "bring_up", bring_up_then_signal)
    args = build_parser("stewart-host", DESCRIPTION, COMMANDS).parse_args(
        [
            "run",
            "--interface",
            "virtual",
            "--can",
            channel,
            "--lockstep",
            "--geometry",
            str(paper_rig()),
            "--cameras",
            str(paper_cameras()),
            "--camera",
            f"sim:{paper_rig()}",
            "--pose",
            "0.01,0,0,0,0,0",
            "--hold",
            "0.1",
        ]
    )
    try:
        with FirmwareRuntime(node_bus, clock="lockstep") as firmware:
            with pytest.raises(StopRequested, match="SIGINT received before the legs were enabled"):
                args.handler(args)
            assert all(node.counters["rx_command"] == 0 for node in firmware.nodes.values())
            assert all(node.state is NodeState.DISABLED for node in firmware.nodes.values())
    finally:
        node_bus.shutdown()


def test_a_node_stopped_while_booting_still_sends_heartbeats():
    """An emergency stop that reaches a node still in BOOT (it rebooted mid-run) takes it to
    FAULT; once cleared it must announce itself like any other node (the soak found one that
    never sent a heartbeat again)."""
    from protocol import Command, E2ESender

    sent = []
    sink = type(
        "Sink", (), {"send": lambda self, msg, timeout=None: sent.append(msg), "channel_info": "sink"}
    )()
    codec = default_codec()
    host = E2ESender(codec)
    firmware = FirmwareRuntime(sink, node_ids=(2,), clock="lockstep")  # not started: frames handed in below
    node = firmware.nodes[2]
    node.reboot()
    firmware.on_message_received(host.encode("estop", None, reason=0))
    firmware.advance(60)
    assert node.state is NodeState.FAULT
    firmware.on_message_received(host.encode("host_heartbeat", None, version=codec.version))
    firmware.on_message_received(host.encode("sync", None, time=0))
    firmware.on_message_received(host.encode("command", 2, command=Command.CLEAR_FAULT, sequence=1))
    sent.clear()
    firmware.advance(300)
    assert node.state is NodeState.DISABLED
    beats = [m for m in sent if m.arbitration_id == codec.frame_id("heartbeat", 2)]
    assert len(beats) == 3
