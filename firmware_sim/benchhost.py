"""A minimal host for benches and tests: drives link nodes through the codec, nothing more.

`BenchHost(bus)` keeps a bus time (SYNC count x 5 ms, or the wall clock with `realtime`), sends the host heartbeat (every
`heartbeat_every` SYNCs, i.e. 100 ms of SYNC time), time-stamped setpoints (by default for
`lead` SYNC periods ahead), SYNC, commands and parameter requests, and reads the nodes'
frames with `bus.recv` in the caller's thread. It is not the real host (host.loop.link): no
kinematics, no pacing, no safety policy; it exists so the firmware can be exercised on any bus
and any process.
"""

from __future__ import annotations

import contextlib
import itertools
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

import can

from protocol import (
    AckResult,
    Codec,
    Command,
    E2ESender,
    Frame,
    NodeState,
    ProtocolError,
    default_codec,
)
from protocol.frames import NODE_IDS, SYNC_PERIOD, wire_time

if TYPE_CHECKING:  # imported where it is used, in in_process
    from firmware_sim.runtime import FirmwareRuntime

_channels = itertools.count()


class BenchHostError(RuntimeError):
    """A node did not answer in time."""


class BenchHost:
    """Host side of the protocol on `bus`: `cycle()`, `command()`, `param()`, received frames."""

    def __init__(
        self,
        bus: can.BusABC,
        node_ids: Iterable[int] = NODE_IDS,
        timeout: float = 2.0,
        heartbeat_every: int = 20,
        lead: int = 4,
        realtime: bool = False,
        codec: Codec | None = None,
    ):
        self.bus = bus
        self.node_ids = tuple(node_ids)
        self.timeout = timeout
        self.heartbeat_every = heartbeat_every
        self.lead = lead
        self._epoch = time.monotonic() if realtime else None
        self._recent: dict[int, list[tuple[float, float]]] = {}  # node -> its last (t, position) given
        self.codec = codec or default_codec()
        self.sender = E2ESender(self.codec)
        self.tick = 0
        self._sequence = 0
        self.frames: dict[str, list[Frame]] = defaultdict(list)  # by kind, all received
        self.errors = 0
        self.latest: dict[int, Frame] = {}

    def send(self, kind: str, node: int | None = None, **signals: object) -> None:
        """Encode (with alive counter where protected) and send one frame."""
        self.bus.send(self.sender.encode(kind, node, **signals))

    def host_heartbeat(self) -> None:
        """One host heartbeat frame."""
        self.send("host_heartbeat", None, version=self.codec.version)

    def now(self) -> float:
        """Bus time (s): the SYNC count times the SYNC period, or with `realtime` the wall
        clock since this host started (a node disciplines its clock to what SYNC says)."""
        return self.tick * SYNC_PERIOD if self._epoch is None else time.monotonic() - self._epoch

    def setpoint(self, node: int, t: float, position: float, velocity: float = 0.0) -> None:
        """One time-stamped setpoint: at bus time t (s), position (m), velocity (m/s)."""
        self.send("setpoint", node, time=wire_time(t), position=position, velocity=velocity)

    def _through(self, node: int, at: float, position: float) -> None:
        """A position without a velocity: the node's point one period before goes out now, with
        the slope through its neighbours (Catmull-Rom, so the path neither kinks nor overshoots
        where a move starts or stops); this one waits for the next."""
        recent = self._recent.setdefault(node, [])
        if recent and not 0 < at - recent[-1][0] < 1.5 * SYNC_PERIOD:
            recent.clear()  # not the next point of the same path
        recent.append((at, position))
        del recent[:-3]
        if len(recent) >= 2:
            (t0, p0), (t1, p1) = recent[0], recent[-2]
            slope = (position - p0) / (at - t0) if len(recent) == 3 else (position - p1) / (at - t1)
            self.setpoint(node, t1, p1, self.codec.saturate("setpoint", velocity=slope)["velocity"])

    def cycle(
        self,
        positions: dict[int, float] | float | Iterable[float] | None = None,
        velocities: dict[int, float] | float | Iterable[float] | None = None,
        wait_for: Iterable[int] | None = None,
        heartbeat: bool = True,
    ) -> dict[int, Frame]:
        """One control period: heartbeat when due, setpoints (m, m/s per node; None = none) for
        `lead` SYNC periods ahead (without velocities: one period later, see `_through`), SYNC,
        then wait for STATUS from `wait_for` (default: every node). Returns node -> STATUS."""
        if heartbeat and self.tick % self.heartbeat_every == 0:
            self.host_heartbeat()
        if positions is not None:
            at = self.now() + self.lead * SYNC_PERIOD
            given = _per_node(velocities, self.node_ids) if velocities is not None else None
            for node, position in _per_node(positions, self.node_ids).items():
                if given is not None:
                    self.setpoint(node, at, position, given.get(node, 0.0))
                else:
                    self._through(node, at, position)
        self.send("sync", None, time=wire_time(self.now()))
        self.tick += 1
        waiting = set(self.node_ids if wait_for is None else wait_for)
        got: dict[int, Frame] = {}

        def done(frame: Frame) -> bool:
            if frame.kind == "status" and frame.node is not None and frame.node in waiting:
                got[frame.node] = frame
                waiting.discard(frame.node)
            return not waiting

        if waiting:
            self._collect(done, f"STATUS from nodes {sorted(waiting)}")
        return got

    def wait_ready(self, total: float = 20.0, per_try: float = 0.5) -> dict[int, Frame]:
        """SYNC until every node answers (a firmware process may still be connecting)."""
        deadline = time.monotonic() + total
        saved, self.timeout = self.timeout, per_try
        try:
            while True:
                try:
                    self.host_heartbeat()  # those sent before the nodes connected are lost
                    return self.cycle()
                except BenchHostError:
                    if time.monotonic() > deadline:
                        raise BenchHostError(
                            f"nodes {self.node_ids} did not answer SYNC within {total} s"
                        ) from None
        finally:
            self.timeout = saved

    def bring_up(self, enable: bool = True, max_cycles: int = 100) -> dict[int, Frame]:
        """SYNC until every node has left BOOT, then (optionally) ENABLE each; last statuses."""
        for _ in range(max_cycles):
            statuses = self.cycle()
            if all(f.signals["state"] != NodeState.BOOT for f in statuses.values()):
                break
            time.sleep(0.001)  # a real-time node boots on the wall clock
        else:
            raise BenchHostError(f"nodes still in BOOT after {max_cycles} SYNCs")
        if enable:
            for node in self.node_ids:
                ack = self.command(node, Command.ENABLE)
                if ack.signals["result"] != AckResult.ACCEPTED:
                    raise BenchHostError(f"node {node}: ENABLE rejected: {ack.signals['result'].name}")
        return statuses

    def command(self, node: int, command: Command) -> Frame:
        """Send a command, return its COMMAND_ACK."""
        self._sequence = (self._sequence + 1) & 0xFF
        sequence = self._sequence
        self.send("command", node, command=command, sequence=sequence)
        return self._collect(
            lambda f: f.kind == "command_ack" and f.node == node and f.signals["sequence"] == sequence,
            f"command_ack from node {node}",
        )

    def param(self, node: int, param: int, value: float | None = None) -> Frame:
        """Read (value None) or write a parameter, return the PARAM_REPLY."""
        self.send(
            "param_request",
            node,
            param=param,
            write=int(value is not None),
            value=0.0 if value is None else value,
        )
        return self._collect(
            lambda f: f.kind == "param_reply" and f.node == node and f.signals["param"] == param,
            f"param_reply from node {node}",
        )

    def drain(self, seconds: float = 0.0) -> None:
        """Read whatever arrives for `seconds` (0: what is queued now)."""
        deadline = time.monotonic() + seconds
        while True:
            msg = self.bus.recv(max(0.0, deadline - time.monotonic()))
            if msg is None:
                return
            self._record(msg)

    def _collect(self, done: Callable[[Frame], bool], what: str) -> Frame:
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            msg = self.bus.recv(left) if left > 0 else None
            if msg is None:
                raise BenchHostError(f"no {what} within {self.timeout} s")
            frame = self._record(msg)
            if frame is not None and done(frame):
                return frame

    def _record(self, msg: can.Message) -> Frame | None:
        try:
            frame = self.codec.decode(msg)
        except ProtocolError:
            self.errors += 1
            return None
        self.frames[frame.kind].append(frame)
        if frame.kind == "status" and frame.node is not None:
            self.latest[frame.node] = frame
        return frame


def _per_node(
    values: dict[int, float] | float | Iterable[float], node_ids: Iterable[int]
) -> dict[int, float]:
    if isinstance(values, dict):
        return values
    if isinstance(values, (int, float)):
        return {n: float(values) for n in node_ids}
    return dict(zip(node_ids, values))


@contextlib.contextmanager
def in_process(
    node_ids: Sequence[int] = NODE_IDS, **runtime_options: Any
) -> Iterator[tuple[FirmwareRuntime, BenchHost]]:
    """A FirmwareRuntime and a BenchHost on a fresh python-can virtual channel: (runtime, host)."""
    from firmware_sim.runtime import FirmwareRuntime

    channel = f"firmware-bench-{next(_channels)}"
    firmware_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    try:
        with FirmwareRuntime(firmware_bus, node_ids=node_ids, **runtime_options) as runtime:
            yield runtime, BenchHost(host_bus, node_ids=node_ids)
    finally:
        host_bus.shutdown()
        firmware_bus.shutdown()
