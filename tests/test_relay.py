"""stewart-relay, the bench's bus without vcan: a python-can-remote server on 127.0.0.1 that
carries frames between its clients as a bus does, at real-time priority where allowed, with
one-line errors and a clean stop on Ctrl-C."""

from __future__ import annotations

import os
import re
import signal
import time

import can
import pytest

from harness.processes import run_module, start_module


def _started(process) -> str:
    """The relay's ws:// URL from its start-up line on stderr."""
    line = process.stderr.readline()
    match = re.search(r"serving (ws://127\.0\.0\.1:\d+/)", line)
    assert match, line
    return match[1]


@pytest.fixture
def relay():
    process = start_module("stewart_common.relay", "--port", "0")
    try:
        yield process, _started(process)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=10)
        process.stderr.close()


def test_frames_go_from_one_client_to_the_others(relay):
    _, url = relay
    sender, receiver = (can.Bus(interface="remote", channel=url) for _ in range(2))
    try:
        sent = [
            can.Message(arbitration_id=0x80 + n, data=bytes([n] * 8), is_extended_id=False) for n in range(5)
        ]
        for message in sent:
            sender.send(message)
        received = [receiver.recv(5.0) for _ in sent]
        assert [(m.arbitration_id, bytes(m.data)) for m in received] == [
            (m.arbitration_id, bytes(m.data)) for m in sent
        ]
        assert sender.recv(0.2) is None  # not echoed to its sender, as on a CAN bus
    finally:
        sender.shutdown()
        receiver.shutdown()


@pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="no SCHED_FIFO on this system")
def test_it_runs_at_real_time_priority_where_allowed(relay):
    process, url = relay
    client = can.Bus(interface="remote", channel=url)  # a connection's threads are started now
    try:
        time.sleep(0.2)
        threads = os.listdir(f"/proc/{process.pid}/task")
        policies = {os.sched_getscheduler(int(tid)) for tid in threads}
    finally:
        client.shutdown()
    if os.sched_getscheduler(process.pid) != os.SCHED_FIFO:
        pytest.skip("real-time scheduling not permitted here")
    assert len(threads) >= 3 and policies == {os.SCHED_FIFO}
    assert os.sched_getparam(process.pid).sched_priority == 5


def test_ctrl_c_stops_it_cleanly(relay):
    process, _ = relay
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=10) == 0


def test_a_taken_port_is_one_line_and_exit_1(relay):
    _, url = relay
    port = url.rsplit(":", 1)[1].rstrip("/")
    result = run_module("stewart_common.relay", "--port", port, timeout=30)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"stewart-relay: error: cannot listen on 127.0.0.1:{port}: Address already in use"
    ]


def test_a_bad_port_is_bad_usage():
    result = run_module("stewart_common.relay", "--port", "70000", timeout=30)
    assert result.returncode == 2 and "--port: 70000 outside 0..65535" in result.stderr
