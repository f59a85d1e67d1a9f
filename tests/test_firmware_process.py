"""`firmware_sim` as its own process: on a python-can-remote server bound to 127.0.0.1 that the
test starts and stops, driven by a test host through the codec; and its usage errors."""

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from firmware_sim.benchhost import BenchHost
from harness.bench import free_port
from protocol import AckResult, Command, Fault, NodeState

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def firmware(*args, **options):
    return subprocess.Popen(
        [sys.executable, "-m", "firmware_sim", *args],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **options,
    )


def finish(process, sig=signal.SIGINT):
    process.send_signal(sig)
    _out, err = process.communicate(timeout=20)
    return process.returncode, err


@pytest.fixture
def host_on(remote_url):
    buses = []

    def connect(node_ids, realtime=False):
        bus = can.Bus(interface="remote", channel=remote_url)
        buses.append(bus)
        # in real time this test host stutters like any Python process: a 100 ms lead as the host's
        return BenchHost(bus, node_ids=node_ids, timeout=5.0, realtime=realtime, lead=20 if realtime else 4)

    yield connect
    for bus in buses:
        bus.shutdown()


def test_lockstep_process_bring_up_enable_move_fault_clear(remote_url, host_on):
    process = firmware("--interface", "remote", "--can", remote_url, "--nodes", "1-6", "--lockstep")
    try:
        host = host_on((1, 2, 3, 4, 5, 6))
        host.wait_ready()
        statuses = host.bring_up()
        assert all(s.signals["state"] is NodeState.DISABLED for s in statuses.values())
        for k in range(1, 101):  # a move: 0 -> 6 mm on every leg at 30 mm/s, then 300 ms at 6 mm
            statuses = host.cycle(positions=min(k, 40) * 0.03 * 0.005)
        for status in statuses.values():
            assert status.signals["state"] is NodeState.ENABLED
            assert status.signals["position"] == pytest.approx(0.006, abs=5e-6)
        for _ in range(8):  # a fault: node 4 gets no more setpoints
            statuses = host.cycle(positions=dict.fromkeys((1, 2, 3, 5, 6), 0.006))
        assert statuses[4].signals["state"] is NodeState.FAULT
        assert statuses[4].signals["fault"] == Fault.SETPOINT_TIMEOUT
        host.drain(0.1)
        assert [(f.node, f.signals["fault"]) for f in host.frames["emcy"]] == [(4, Fault.SETPOINT_TIMEOUT)]
        assert host.command(4, Command.CLEAR_FAULT).signals["result"] is AckResult.ACCEPTED
        assert host.command(4, Command.ENABLE).signals["result"] is AckResult.ACCEPTED
        statuses = host.cycle(positions=0.006)
        assert all(s.signals["state"] is NodeState.ENABLED for s in statuses.values())
    finally:
        code, err = finish(process)
    assert code == 0, err
    assert "Traceback" not in err
    assert "node 4: ENABLED -> STOPPING" in err and "node 4: fault SETPOINT_TIMEOUT" in err


@pytest.mark.realtime
def test_realtime_process_follows_the_wall_clock(remote_url, host_on, tmp_path):
    config = tmp_path / "fw.yaml"  # generous watchdogs: this test host is not a real-time one
    config.write_text("timing:\n  setpoint_timeout: 0.5\n  host_heartbeat_timeout: 1.0\n")
    process = firmware(
        "--interface", "remote", "--can", remote_url, "--nodes", "2,5", "--config", str(config)
    )
    try:
        host = host_on((2, 5), realtime=True)
        host.wait_ready()
        host.bring_up()
        for _ in range(1, 61):  # paced at about the SYNC period: the nodes run on the wall clock
            statuses = host.cycle(positions=0.002)
            time.sleep(0.005)
        assert all(s.signals["position"] == pytest.approx(0.002, abs=5e-6) for s in statuses.values())
        host.drain(0.35)
        beats = [f for f in host.frames["heartbeat"] if f.node == 5]
        uptimes = [f.signals["uptime"] for f in beats]
        assert len(beats) >= 3 and all(abs(b - a - 0.1) < 1e-9 for a, b in itertools.pairwise(uptimes)), (
            uptimes
        )
    finally:
        code, err = finish(process, signal.SIGTERM)
    assert code == 0 and "Traceback" not in err, err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--nodes", "0-3"], "firmware_sim: error: --nodes: node 0 outside 1..6"),
        (["--nodes", "1,x"], "firmware_sim: error: --nodes: '1,x': expected ids like 1-6 or 1,3,5"),
        (["--nodes", "5-2"], "firmware_sim: error: --nodes: '5-2': range runs backwards"),
    ],
)
def test_bad_nodes_are_one_line_exit_2(args, message):
    process = firmware("--interface", "virtual", "--can", "x", *args)
    _out, err = process.communicate(timeout=30)
    assert process.returncode == 2 and err.strip() == message


def test_bad_config_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "fw.yaml"
    bad.write_text("limits:\n  velocity: fast\n")
    process = firmware("--interface", "virtual", "--can", "x", "--config", str(bad))
    _out, err = process.communicate(timeout=30)
    assert process.returncode == 2
    assert err.strip() == f"firmware_sim: error: {bad}: limits.velocity: expected a number, got 'fast'"


def test_a_bus_that_cannot_be_opened_is_one_line_exit_1():
    process = firmware("--interface", "remote", "--can", "ws://127.0.0.1:9/")
    _out, err = process.communicate(timeout=30)
    assert process.returncode == 1
    assert err.startswith("firmware_sim: error: cannot open CAN bus") and err.count("\n") == 1


def test_losing_the_bus_is_one_line_exit_1():
    port = free_port()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "can_remote",
            "-i",
            "virtual",
            "-c",
            "lost",
            "-H",
            "127.0.0.1",
            "-p",
            str(port),
        ],
        cwd=ROOT,
        env=ENV,
        stderr=subprocess.DEVNULL,
    )
    try:
        url = f"ws://127.0.0.1:{port}/"
        deadline = time.monotonic() + 20
        while True:  # wait for the server to listen
            try:
                can.Bus(interface="remote", channel=url).shutdown()
                break
            except Exception:
                assert time.monotonic() < deadline, "python-can-remote server did not start"
                time.sleep(0.1)
        process = firmware("--interface", "remote", "--can", url, "--nodes", "1")
        for line in process.stderr:  # until it is on the bus (or has died)
            if "firmware_sim: nodes 1 on" in line:
                break
    finally:
        server.kill()
        server.wait()
    _out, err = process.communicate(timeout=30)
    assert process.returncode == 1 and "Traceback" not in err
    assert err.splitlines()[-1] == f"firmware_sim: error: CAN bus lost: {url}"
