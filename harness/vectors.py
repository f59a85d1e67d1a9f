"""The differential test's vectors for the target: streams (harness/differential.py) played on
the Python reference, written as C (every event, every frame the reference sent after it, its
drive command), so the core built for a Cortex-M4 can be checked against them without Python
(firmware/qemu/check.c, `make -C firmware qemu-check`).

    python -m harness.vectors OUT.c [STREAMS [PERIODS]]

Besides the seeded streams, one scenario built for the cost measurement: a node ENABLED with
its setpoint buffer full and more refused frames in its window than the limit, then the
heaviest millisecond: a SYNC and a SETPOINT that replaces all but the first buffered point
arrive, and the step samples the path, runs the loop and every protection, checks the stream
and sends its DIAGNOSTIC. The check measures that millisecond's instructions (its events are
marked) and every other one's.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from firmware_sim.cengine import frame_arguments
from firmware_sim.cgen import initializer, scaled_signals
from firmware_sim.config import FirmwareConfig, default_config
from firmware_sim.logic import NodeLogic
from harness.differential import (
    CODEC,
    FLOAT32_DRIVE,
    FLOAT32_FRAMES,
    PERIOD_US,
    STEPS,
    Frame,
    InternalError,
    RandomChoices,
    Step,
    Stream,
    StreamHal,
    play,
)
from protocol import Command, E2ESender, NodeState
from protocol.frames import wire_time
from stewart_common.files import atomic_write_text

FIRST_SEED = 5000  # the check's streams are seeds FIRST_SEED.. (the tests use others)
#: event kinds in the C (firmware/qemu/check.c)
FRAME, STEP, STALL, INTERNAL = 0, 1, 2, 3


class _Recorder:
    """Plays events on a reference node and keeps them with what it did, as C initializers."""

    def __init__(self, node_id: int, config: FirmwareConfig) -> None:
        self.config = config
        self.hal = StreamHal()
        self.node = NodeLogic(node_id, config, codec=CODEC, hal=self.hal)
        self.events: list[str] = []
        self.outputs: list[str] = []
        self.hal.sent.clear()  # nothing is sent at power-on

    def play(self, event, measured: bool = False) -> None:
        drive = play(self.node, self.hal, event)
        first = len(self.outputs)
        for msg in self.hal.sent:
            data = ", ".join(str(b) for b in bytes(msg.data)) or "0"
            self.outputs.append(f"{{0x{msg.arbitration_id:03X}, {len(msg.data)}, {{{data}}}}}")
        self.hal.sent.clear()
        if isinstance(event, Frame):
            ident, flags, dlc, data = frame_arguments(event.message)
            body = ", ".join(str(b) for b in data[:8]) or "0"
            fields = f"{FRAME}, 0x{ident:X}, {flags}, {dlc}, {{{body}}}, {event.since}, 0, 0, 0.0f"
        elif isinstance(event, InternalError):
            fields = f"{INTERNAL}, 0, 0, 0, {{0}}, 0, 0, 0, 0.0f"
        elif event.lost:
            fields = f"{STALL}, 0, 0, 0, {{0}}, 0, 0, 0, 0.0f"
        else:
            hold = drive is None
            fields = (
                f"{STEP}, 0, 0, 0, {{0}}, 0, {event.counts}, {int(event.ok) | (2 if hold else 0)}, "
                f"{0.0 if hold else drive!r}f"
            )
        self.events.append(f"{{{fields}, {first}, {len(self.outputs) - first}, {int(measured)}}}")


def _stream(seed: int, periods: int) -> _Recorder:
    stream = Stream(RandomChoices(seed), periods)
    recorder = _Recorder(stream.node_id, stream.config)
    for event in stream.events(recorder.node):
        recorder.play(event)
    return recorder


def worst_case(node_id: int = 6) -> _Recorder:
    """The cost scenario (module docstring); the heaviest millisecond's events are marked."""
    config = default_config()
    recorder = _Recorder(node_id, config)
    node, sender = recorder.node, E2ESender(CODEC)
    resolution = config.encoder.resolution
    host, last = 0, None  # us: the host's bus time, the last point's time

    def step():
        recorder.play(Step(round(node.setpoint / resolution), True))

    def frame(kind, node_id_=None, measured=False, **signals):
        recorder.play(Frame(sender.encode(kind, node_id_, **signals), 0), measured)

    def point(t, measured=False):
        frame("setpoint", node_id, measured, time=wire_time(t * 1e-6), position=0.0, velocity=0.0)

    period = 0
    while True:
        if period % 20 == 0:
            frame("host_heartbeat", version=CODEC.version)
        state = node.state
        due = node._next_diagnostic - node.tick if node._next_diagnostic is not None else None
        ready = state is NodeState.ENABLED and period > 80 and due is not None and 1 <= due <= STEPS
        if not ready:
            frame("sync", time=wire_time(host * 1e-6))
        if state is NodeState.DISABLED:
            frame("command", node_id, command=Command.ENABLE, sequence=period % 256)
        elif state is NodeState.ENABLED:
            if last is None:  # fill the buffer
                for k in range(1, config.timing.buffer_points + 1):
                    point(host + k * PERIOD_US)
                last = host + config.timing.buffer_points * PERIOD_US
            else:  # keep it full; and one damaged point: the refused frames stay above the limit
                last += PERIOD_US
                point(last)
                damaged = sender.encode("setpoint", node_id, time=0, position=0.0, velocity=0.0)
                damaged.data[2] ^= 0x01
                recorder.play(Frame(damaged, 0))
        for k in range(1, STEPS + 1):
            if ready and k == due:  # the heaviest millisecond
                frame("sync", measured=True, time=wire_time(host * 1e-6))
                point(node.buffer.points[0][0] + 1000, measured=True)  # replaces all but the first
                recorder.play(Step(round(node.setpoint / resolution), True), measured=True)
            else:
                step()
        host += PERIOD_US
        period += 1
        if ready:
            return recorder


def render(recorders: list[tuple[str, _Recorder]]) -> str:
    lines = [
        "/* The differential test's vectors: generated by `python -m harness.vectors`, do not edit. */",
        '#include "check.h"',
        "",
        f"const float CHECK_DRIVE_TOLERANCE = {FLOAT32_DRIVE!r}f;",
    ]
    scales = {(kind, signal): scale for kind, signal, scale, _ in scaled_signals()}
    for (kind, signal), most in FLOAT32_FRAMES.items():
        scale = scales[kind, signal]
        lines.append(f"const int32_t CHECK_{kind.upper()}_{signal.upper()}_COUNTS = {round(most / scale)};")
    for index, (_, recorder) in enumerate(recorders):
        lines += [
            f"static const struct check_event events_{index}[] = {{",
            *(f"    {e}," for e in recorder.events),
            "};",
        ]
        lines += [
            f"static const struct check_frame outputs_{index}[] = {{",
            *(f"    {o}," for o in recorder.outputs or ["{0, 0, {0}}"]),
            "};",
        ]
    lines += [f"const struct check_stream CHECK_STREAMS[{len(recorders)}] = {{"]
    for index, (name, recorder) in enumerate(recorders):
        lines += [
            f'    {{"{name}", {recorder.node.node_id}, {{',
            *(f"    {line}" for line in initializer(recorder.config)),
            f"    }}, events_{index}, {len(recorder.events)}, outputs_{index}}},",
        ]
    lines += ["};", f"const int32_t CHECK_STREAM_COUNT = {len(recorders)};", ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    logging.getLogger("firmware_sim").setLevel(logging.ERROR)
    path = Path(argv[0])
    streams = int(argv[1]) if len(argv) > 1 else 12
    periods = int(argv[2]) if len(argv) > 2 else 200
    recorders = [("worst case", worst_case())]
    recorders += [(f"seed {FIRST_SEED + i}", _stream(FIRST_SEED + i, periods)) for i in range(streams)]
    atomic_write_text(path, render(recorders))
    print(f"wrote {path}: {sum(len(r.events) for _, r in recorders)} events of {len(recorders)} streams")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
