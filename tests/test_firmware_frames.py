"""The frame side: six nodes on python-can's virtual bus, drops counted by reason, parameters
with acknowledgements, heartbeats, determinism."""

import itertools
import time

import can
import pytest

from firmware_sim.benchhost import in_process
from firmware_sim.config import default_config
from protocol import AckResult, Command, Fault, NodeState, Param, ParamResult
from protocol.frames import wire_time

NODES = (1, 2, 3, 4, 5, 6)


def test_six_nodes_in_process_each_follow_their_own_setpoint():
    targets = {n: 0.002 * n - 0.007 for n in NODES}
    with in_process(NODES) as (runtime, host):
        statuses = host.bring_up()
        assert set(statuses) == set(NODES)
        for k in range(1, 101):
            statuses = host.cycle(positions={n: t * min(1.0, k / 50) for n, t in targets.items()})
        for n in NODES:
            assert runtime.nodes[n].state is NodeState.ENABLED
            assert runtime.nodes[n].true_extension == pytest.approx(targets[n], abs=5e-6)
            assert statuses[n].signals["position"] == pytest.approx(targets[n], abs=5e-6)
        alive = [f.signals["alive"] for f in host.frames["status"] if f.node == 3]
        assert all(b == (a + 1) % 15 for a, b in itertools.pairwise(alive))  # one status per SYNC each
        host.drain(0.05)
        beats = [f for f in host.frames["heartbeat"] if f.node == 6]
        assert len(beats) >= 5 and beats[-1].signals["state"] is NodeState.ENABLED
        assert beats[-1].signals["version"] == host.codec.version


def test_same_seed_same_run_other_seed_other_noise():
    def run(seed):
        with in_process((1,), seed=seed) as (runtime, host):
            host.bring_up()
            return [
                host.cycle(positions=0.00031 * k)[1].signals["position"] for k in range(40)
            ], runtime.nodes[1].true_extension

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_repeated_and_corrupt_frames_are_dropped_and_counted():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        node = runtime.nodes[1]
        at = wire_time(host.now() + 0.02)
        message = host.sender.encode("setpoint", 1, time=at, position=0.0, velocity=0.0)
        host.bus.send(message)
        host.bus.send(message)  # repeated
        damaged = host.sender.encode("setpoint", 1, time=at, position=0.0, velocity=0.0)
        damaged.data[5] ^= 0x40  # bad CRC
        host.bus.send(damaged)
        short = can.Message(
            arbitration_id=message.arbitration_id, is_extended_id=False, data=bytes(message.data[:7])
        )  # wrong DLC
        host.bus.send(short)
        host.bus.send(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\x01"))  # not ours
        host.cycle()
        assert node.counters["dropped_alive"] == 1 and node.e2e.counts["repeated"] == 1
        assert node.counters["dropped_bad_crc"] == 1 and node.counters["dropped_wrong_dlc"] == 1
        assert node.counters["dropped"] == 3 and node.counters["rx_setpoint"] == 1
        assert runtime.counters["foreign"] >= 1
        assert node.state is NodeState.ENABLED  # 3 drops: under the E2E limit
        for _ in range(120):
            host.cycle(positions=0.0)
        host.drain(0.05)
        diagnostics = [f.signals for f in host.frames["diagnostic"] if f.node == 1]
        assert sum(d["bad_counter"] for d in diagnostics) == 1 and sum(d["bad_crc"] for d in diagnostics) == 1
        assert sum(d["malformed"] for d in diagnostics) == 1 and sum(d["foreign"] for d in diagnostics) == 1


def _unanswered_cycles(node, host, cycles):
    """SYNC cycles without waiting for STATUS (a lost or corrupt SYNC gets none); returns once
    the node has handled every frame sent."""
    before = node.counters["received"]
    for _ in range(cycles):
        host.cycle(positions=0.0, velocities=0.0, wait_for=(), heartbeat=False)
    deadline = time.monotonic() + 10
    while node.counters["received"] < before + 2 * cycles and time.monotonic() < deadline:
        time.sleep(0.005)


def test_injected_loss_and_corruption_are_counted_by_reason():
    with in_process((1,), seed=1) as (runtime, host):
        host.bring_up()
        node = runtime.nodes[1]
        node.inject_corruption(0.3)
        _unanswered_cycles(node, host, 40)
        node.inject_corruption(0.0)
        node.inject_frame_loss(0.5)
        _unanswered_cycles(node, host, 40)
        node.inject_frame_loss(0.0)
        host.host_heartbeat()
        host.cycle(positions=0.0)
        counts = node.counters
        assert counts["injected_corruption"] > 10 and counts["injected_loss"] > 20
        # each corrupt frame is caught by its CRC (every frame a host sends is protected); long
        # gaps from the losses make stale counters (also dropped)
        assert counts["dropped"] == counts["injected_corruption"] + node.e2e.counts["stale"]
        assert counts["injected_corruption"] == counts["dropped_bad_crc"]


def test_parameters_read_write_with_acknowledgement():
    with in_process((1,)) as (runtime, host):
        host.bring_up(enable=False)
        reply = host.param(1, Param.POSITION_GAIN)
        assert reply.signals["result"] is ParamResult.OK and reply.signals["write"] == 0
        assert reply.signals["value"] == pytest.approx(default_config().control.kp)
        for param, value, result in [
            (Param.POSITION_GAIN, 80.0, ParamResult.OK),
            (Param.FOLLOWING_ERROR_LIMIT, 0.004, ParamResult.OK),
            (Param.E2E_ERROR_LIMIT, 5.0, ParamResult.OK),
            (Param.E2E_ERROR_LIMIT, 2.5, ParamResult.OUT_OF_RANGE),
            (Param.VELOCITY_LIMIT, -0.1, ParamResult.OUT_OF_RANGE),
            (Param.STROKE_MIN, 0.4, ParamResult.OUT_OF_RANGE),  # above stroke_max
            (Param.SETPOINT_TIMEOUT, 0.0001, ParamResult.OUT_OF_RANGE),  # below one control period
        ]:
            reply = host.param(1, param, value)
            assert reply.signals["result"] is result, (param, value)
            assert reply.signals["write"] == 1
        node = runtime.nodes[1]
        assert node.config.control.kp == 80.0 and node.loop._kp == 80.0
        assert node.config.limits.e2e_error_limit == 5
        assert host.param(1, Param.VELOCITY_LIMIT).signals["value"] == pytest.approx(0.18)
        unknown = host.param(1, 200)
        assert unknown.signals["result"] is ParamResult.UNKNOWN_PARAM
        host.command(1, Command.ENABLE)
        assert host.param(1, Param.POSITION_GAIN, 90.0).signals["result"] is ParamResult.WRONG_STATE
        assert host.param(1, Param.POSITION_GAIN).signals["value"] == 80.0  # reads work in any state
        assert host.command(1, Command.REBOOT).signals["result"] is AckResult.WRONG_STATE  # not while enabled
        host.command(1, Command.DISABLE)
        for _ in range(10):
            host.cycle()
        assert (
            host.command(1, Command.REBOOT).signals["result"] is AckResult.ACCEPTED
        )  # parameters live in RAM
        assert node.config.control.kp == default_config().control.kp


def test_command_ack_echoes_sequence_and_counts_rejections():
    with in_process((1,)) as (runtime, host):
        host.bring_up(enable=False)
        acks = [host.command(1, c) for c in (Command.HOME, Command.DISABLE, Command.ENABLE)]
        assert [a.signals["sequence"] for a in acks] == [1, 2, 3]
        assert runtime.nodes[1].counters["rejected_commands"] == 2
        assert runtime.nodes[1].faults == Fault(0)


def test_a_host_of_another_protocol_version_is_not_a_host():
    with in_process((1,)) as (runtime, host):
        for _ in range(12):
            host.cycle(heartbeat=False)
        host.send("host_heartbeat", None, version=host.codec.version + 1)
        ack = host.command(1, Command.ENABLE)
        assert ack.signals["result"] is AckResult.CAUSE_ACTIVE
        assert ack.signals["causes"] == Fault.HOST_HEARTBEAT_TIMEOUT  # the ack names the cause
        assert runtime.nodes[1].counters["host_version_mismatch"] == 1


def test_a_firmware_error_latches_internal_and_stops(monkeypatch):
    with in_process((1, 2)) as (runtime, host):
        host.bring_up()
        host.cycle(positions=0.0)

        def broken(frame, arrival):
            raise ZeroDivisionError("firmware bug")

        monkeypatch.setitem(runtime.nodes[1]._handlers, "setpoint", broken)
        for _ in range(8):
            statuses = host.cycle(positions=0.0)
        assert runtime.counters["internal_errors"] >= 1
        for n in (1, 2):  # the runtime cannot tell which node's state is damaged: all stop
            assert statuses[n].signals["state"] is NodeState.FAULT
            assert runtime.nodes[n].faults & Fault.INTERNAL


def test_an_unknown_command_is_answered_unknown_command():
    with in_process((1,)) as (runtime, host):
        host.bring_up(enable=False)
        ack = host.command(1, 9)
        assert ack.signals["result"] is AckResult.UNKNOWN_COMMAND and ack.signals["command"] == 9
        assert runtime.nodes[1].state is NodeState.DISABLED
