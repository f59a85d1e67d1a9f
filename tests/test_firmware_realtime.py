"""The real-time runtime sleeps to the next step that must run on time: while the legs are held
it runs the steps in between late, in a batch, and they must be exactly the steps it would have
run one per millisecond, each frame sent at the same time (on a simulated monotonic clock, so
nothing here depends on the machine's timing)."""

from __future__ import annotations

import pytest

import firmware_sim.runtime as runtime_module
from firmware_sim.benchhost import in_process
from firmware_sim.runtime import FirmwareRuntime
from protocol import Command, E2ESender, NodeState, default_codec
from protocol.frames import wire_time

CODEC = default_codec()
DT = 0.001


class _Sink:
    """A bus that keeps what the nodes send, and when (the runtime's clock)."""

    channel_info = "sink"

    def __init__(self):
        self.sent = []

    def send(self, msg, timeout=None):
        self.sent.append((runtime_module.time.monotonic(), msg.arbitration_id, bytes(msg.data)))


@pytest.fixture
def clock(monkeypatch):
    """The runtime's monotonic clock, set by the test (s)."""
    now = [0.0]
    monkeypatch.setattr(runtime_module.time, "monotonic", lambda: now[0])
    return now


def _runtime(engine: str) -> FirmwareRuntime:
    return FirmwareRuntime(
        _Sink(),
        clock="realtime",
        seed=7,
        initial_extensions=[0.0, 0.01, 0.0, -0.02, 0.0, 0.03],
        engine=engine,
    )


def _state(runtime: FirmwareRuntime):
    return (
        runtime.bus.sent,
        [
            (n.tick, n.state, n.measured, n.velocity, n.leg.position, n.leg.velocity)
            for n in runtime.nodes.values()
        ],
    )


def _run(runtime: FirmwareRuntime, clock, steps: int, deferring: bool, frames=()) -> int:
    """Run `steps` steps as the runtime's thread does (each on time, or deferring where it
    may), handing it the (time s, message) `frames` on the way; returns the wake-ups."""
    frames = sorted(frames, key=lambda f: f[0])
    wakes = 0
    while runtime._steps < steps:
        runtime._on_time = min(runtime._next_on_time() if deferring else runtime._steps, steps - 1)
        wake = runtime._epoch + runtime._on_time * DT
        if frames and frames[0][0] < wake:
            clock[0], msg = frames.pop(0)
            runtime.on_message_received(msg)
        else:
            clock[0] = wake
            wakes += 1
        runtime._run_due(clock[0])
    return wakes


@pytest.mark.parametrize("engine", ["python", "c"])
def test_held_legs_step_late_exactly_as_on_time(clock, engine, request):
    if engine == "c":
        request.getfixturevalue("c_library")
    sender = E2ESender(CODEC)
    frames = [
        (0.2003 + 0.1 * k, sender.encode("host_heartbeat", None, version=CODEC.version)) for k in range(5)
    ]
    frames += [(0.4507, sender.encode("sync", None, time=wire_time(0.45)))]
    frames += [(0.6002, sender.encode("command", 4, command=Command.REBOOT, sequence=1))]
    each, lazy = _runtime(engine), _runtime(engine)
    on_time = _run(each, clock, 1000, deferring=False, frames=frames)
    deferred = _run(lazy, clock, 1000, deferring=True, frames=frames)
    assert _state(lazy) == _state(each)
    assert any(kind == CODEC.frame_id("status", 4) for _, kind, _ in each.bus.sent)  # the SYNC was answered
    assert deferred < on_time / 10  # some 60 wake-ups a second instead of a thousand


def test_no_step_is_deferred_while_a_leg_may_move():
    with in_process((1, 2)) as (runtime, host):
        host.bring_up(enable=False)
        host.command(1, Command.ENABLE)
        host.cycle()
        assert runtime.nodes[1].state is NodeState.ENABLED and runtime.nodes[1].deferrable_steps() == 0
        host.command(1, Command.DISABLE)
        assert runtime.nodes[1].state is NodeState.STOPPING and runtime.nodes[1].deferrable_steps() == 0
        runtime.nodes[2].freeze()
        assert runtime.nodes[2].deferrable_steps() == 0
