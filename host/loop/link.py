"""The host's side of the CAN bus: open any python-can bus, bring the six link nodes up,
run the SYNC cycle with E2E-protected setpoints, collect status, watch health.

Frames are built and read only through the protocol codec. Received frames arrive through
a python-can Notifier; every sent frame is also handed to the same extra listeners (the CAN
log), so the log holds both directions. Time comes from a clock: `WallClock` on a real bus,
`LockstepClock` when SYNC drives simulated time (firmware_sim --lockstep, `stewart-host sim`).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Iterable, Sequence

import can

from common.errors import JobError
from protocol import (
    AckResult,
    Command,
    E2EReceiver,
    E2ESender,
    Fault,
    NodeState,
    ProtocolError,
    default_codec,
)
from protocol.enums import describe_faults, name_of
from protocol.frames import HOST_HEARTBEAT_PERIOD, NODE_IDS, NODE_TO_HOST, SYNC_PERIOD

CONTROL_PERIOD = SYNC_PERIOD  # s, the host's SYNC (200 Hz)
NODE_HEARTBEAT_TIMEOUT = 0.300  # s without a node heartbeat -> node lost
MISSED_REPLIES_LIMIT = 3  # consecutive SYNCs without a node's status -> node lost


class BusFault(JobError):
    """A node faulted, went silent or refused a command: the platform must stop."""


def default_reply_timeout(bus: can.BusABC, clock) -> float:
    """How long (s) to wait for the six status replies after a SYNC: in lockstep as long as
    the simulated nodes take to compute (2 s, a dead node still ends the run); on a network
    bus (python-can-remote) 4 ms of the 5 ms period, since each hop adds milliseconds; on a
    CAN adapter the SPEC's 1 ms deadline plus 1 ms of adapter latency."""
    if clock.lockstep:
        return 2.0
    if type(bus).__module__.startswith("can_remote"):
        return 0.004
    return 0.002


class WallClock:
    """Real time: seconds from time.monotonic()."""

    lockstep = False

    def now(self) -> float:
        return time.monotonic()

    def advance(self) -> None:
        """Real time advances by itself."""


class LockstepClock:
    """Simulated time: each SYNC advances it by one control period."""

    lockstep = True

    def __init__(self, period: float = CONTROL_PERIOD) -> None:
        self.period = period
        self.ticks = 0

    def now(self) -> float:
        return self.ticks * self.period

    def advance(self) -> None:
        self.ticks += 1


@dataclass
class NodeView:
    """What the host knows of one node, from its last frames (SI units, clock seconds)."""

    node: int
    state: NodeState | None = None
    faults: Fault = Fault(0)
    position: float = math.nan  # reported extension, m
    velocity: float = math.nan  # m/s
    following_error: float = math.nan  # m
    protocol_version: int | None = None
    last_heartbeat: float = -math.inf
    last_status: float = -math.inf
    status_cycle: int = -1  # the SYNC cycle its last status answered
    missed_replies: int = 0


class LinkManager:
    """Bring-up, SYNC cycle and health of the link nodes on one bus.

    `cycle(setpoints)` is the only thing that moves time on: it sends the host heartbeat
    when due, the six setpoints (if given), then SYNC, waits for the six status replies
    (up to the reply deadline) and checks health, raising BusFault on any fault.
    """

    def __init__(
        self,
        bus: can.BusABC,
        node_ids: Sequence[int] = NODE_IDS,
        clock: WallClock | LockstepClock | None = None,
        listeners: Iterable[can.Listener] = (),
        reply_timeout: float | None = None,
    ) -> None:
        self.bus = bus
        self.node_ids = tuple(node_ids)
        self.clock = clock or WallClock()
        self.codec = default_codec()
        self.sender = E2ESender(self.codec)
        self.receiver = E2EReceiver()
        self.nodes = {node: NodeView(node) for node in self.node_ids}
        self.reply_timeout = reply_timeout if reply_timeout is not None else default_reply_timeout(bus, self.clock)
        self.cycles = 0
        self.acks: dict[int, object] = {}
        self._sequence = 0
        self._last_heartbeat_sent = -math.inf
        self._last_idle_cycle = -math.inf
        self._heartbeat_counter = 0
        self._expect_enabled = False  # between enable() and a stop: every node must be ENABLED/HOMING
        self._lock = threading.Condition()
        self._send_listeners = list(listeners)
        self._notifier = can.Notifier(bus, [_Receiver(self), *self._send_listeners])

    # -- frames in ------------------------------------------------------------------------

    def receive(self, msg: can.Message) -> None:
        """Take one received frame (the Notifier calls this; a synchronous test bus may too)."""
        try:
            frame = self.codec.decode(msg)
        except ProtocolError as error:
            if error.reason != "unknown_id" or msg.arbitration_id >= 0x080:
                self.receiver.reject(error)
            return
        if frame.node not in self.nodes or frame.kind not in NODE_TO_HOST:
            return  # another host's frames, or our own echoed back
        if not self.receiver.check(frame):
            return
        view, signals, now = self.nodes[frame.node], frame.signals, self.clock.now()
        with self._lock:
            if frame.kind == "status":
                view.state, view.position = signals["state"], signals["position"]
                view.velocity, view.following_error = signals["velocity"], signals["following_error"]
                if signals["fault"]:
                    view.faults |= signals["fault"]
                view.last_status, view.status_cycle = now, self.cycles
            elif frame.kind == "heartbeat":
                view.state, view.faults = signals["state"], Fault(signals["faults"])
                view.protocol_version, view.last_heartbeat = signals["version"], now
            elif frame.kind == "emcy":
                view.faults |= Fault(signals["faults"])
                view.state = signals["state"]
            elif frame.kind == "command_ack":
                self.acks[frame.node] = signals
            self._lock.notify_all()

    # -- frames out -----------------------------------------------------------------------

    def _send(self, msg: can.Message) -> None:
        msg.timestamp = time.time()
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            raise BusFault(f"CAN send failed ({exc}): adapter gone or bus-off") from None
        for listener in self._send_listeners:
            listener.on_message_received(msg)

    def emergency_stop(self, reason: int = 0) -> None:
        """Broadcast the emergency stop (highest priority frame): every node stops, latches ESTOP."""
        self._expect_enabled = False
        self._send(self.codec.encode("estop", None, reason=reason))

    def command(self, command: Command, nodes: Iterable[int] | None = None, wait: bool = True) -> None:
        """Send a command to the nodes (default: all) and, with `wait`, require each ack to be
        ACCEPTED (BusFault naming the node and the reason otherwise)."""
        targets = tuple(self.node_ids if nodes is None else nodes)
        with self._lock:
            for node in targets:
                self.acks.pop(node, None)
        self._sequence = (self._sequence + 1) % 256
        for node in targets:
            self._send(self.codec.encode("command", node, command=command, sequence=self._sequence))
        if not wait:
            return
        deadline = time.monotonic() + max(self.reply_timeout, 0.1)
        with self._lock:
            while not all(node in self.acks for node in targets):
                left = deadline - time.monotonic()
                if left <= 0:
                    missing = [n for n in targets if n not in self.acks]
                    raise BusFault(f"{command.name}: no acknowledgement from node(s) {missing}")
                self._lock.wait(left)
            for node in targets:
                ack = self.acks[node]
                if ack["result"] != AckResult.ACCEPTED:
                    state = NodeState(ack["state"]).name if ack["state"] in NodeState._value2member_map_ else ack["state"]
                    raise BusFault(f"node {node}: {command.name} rejected ({getattr(ack['result'], 'name', ack['result'])}, "
                                   f"node in {state})")

    def cycle(self, setpoints: Sequence[tuple[float, float]] | None = None) -> dict[int, NodeView]:
        """One control period: heartbeat when due, setpoints (extension m, velocity m/s per
        node, in node order), SYNC, status replies, health check."""
        now = self.clock.now()
        if now - self._last_heartbeat_sent >= HOST_HEARTBEAT_PERIOD - 1e-9:
            self._send(self.codec.encode("host_heartbeat", None, version=self.codec.version,
                                         counter=self._heartbeat_counter))
            self._heartbeat_counter = (self._heartbeat_counter + 1) % 256
            self._last_heartbeat_sent = now
        if setpoints is not None:
            for node, (position, velocity) in zip(self.node_ids, setpoints):
                self._send(self.sender.encode("setpoint", node, position=position, velocity=velocity))
        with self._lock:
            self.cycles += 1
        self._send(self.codec.encode("sync", None, tick=self.cycles % 65536))
        self._wait_for_replies()
        self.clock.advance()
        self._check_health()
        return self.nodes

    def _wait_for_replies(self) -> None:
        deadline = time.monotonic() + self.reply_timeout
        with self._lock:
            while any(v.status_cycle != self.cycles for v in self.nodes.values()):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._lock.wait(left)
            for view in self.nodes.values():
                view.missed_replies = 0 if view.status_cycle == self.cycles else view.missed_replies + 1

    def _check_health(self) -> None:
        now = self.clock.now()
        for view in self.nodes.values():
            if view.state == NodeState.FAULT or view.faults:
                raise BusFault(f"node {view.node}: fault {describe_faults(view.faults)} (state {name_of(view.state)})")
            if self._expect_enabled and view.state not in (None, NodeState.ENABLED, NodeState.HOMING):
                raise BusFault(f"node {view.node}: in {name_of(view.state)} while enabled (rebooted, or stopped "
                               "on its own)")
            if view.missed_replies >= MISSED_REPLIES_LIMIT:
                raise BusFault(f"node {view.node}: no status for {view.missed_replies} SYNC periods (node silent)")
            if view.last_heartbeat > -math.inf and now - view.last_heartbeat > NODE_HEARTBEAT_TIMEOUT:
                raise BusFault(f"node {view.node}: no heartbeat for {now - view.last_heartbeat:.3f} s (node lost)")

    # -- bring-up and stop ------------------------------------------------------------------

    def bring_up(self, timeout: float = 2.0, clear_faults: bool = False) -> None:
        """Wait (cycling SYNC) until every node has sent a heartbeat with our protocol version,
        left BOOT and answered a SYNC with a STATUS (so its extension is known); with
        `clear_faults`, clear latched faults; otherwise a latched fault is reported and
        nothing is enabled. Timeout in clock seconds; BusFault naming the nodes missing."""
        start = self.clock.now()
        while True:
            views = self.nodes.values()
            ready = all(v.protocol_version is not None and v.state not in (None, NodeState.BOOT)
                        and math.isfinite(v.position) for v in views)
            if ready:
                break
            if self.clock.now() - start > timeout:
                silent = [v.node for v in views if v.protocol_version is None]
                booting = [v.node for v in views if v.protocol_version is not None and v.state in (None, NodeState.BOOT)]
                mute = [v.node for v in views if v.node not in silent + booting and not math.isfinite(v.position)]
                why = "; ".join(text for text in (
                    f"no heartbeat from node(s) {silent} (powered? right bus and bitrate? node ids 1..6?)" if silent else "",
                    f"node(s) {booting} still in BOOT" if booting else "",
                    f"no STATUS from node(s) {mute} (do they see the SYNC?)" if mute else "") if text)
                raise BusFault(f"bring-up: {why} within {timeout:.1f} s")
            self._cycle_without_health()
        for view in self.nodes.values():
            if view.protocol_version != self.codec.version:
                raise BusFault(f"node {view.node}: protocol version {view.protocol_version}, host speaks {self.codec.version}")
        faulted = [v for v in self.nodes.values() if v.state == NodeState.FAULT or v.faults]
        if faulted and not clear_faults:
            raise BusFault("bring-up: latched fault(s): " + "; ".join(
                f"node {v.node} {describe_faults(v.faults)}" for v in faulted) + " (clear them with --clear-faults)")
        if faulted:
            self.command(Command.CLEAR_FAULT, [v.node for v in faulted])
            with self._lock:
                for view in faulted:
                    view.faults = Fault(0)
            for _ in range(2):
                self._cycle_without_health()

    def _cycle_without_health(self) -> None:
        """One SYNC without setpoints (the nodes are not enabled), paced at the control
        period in real time; health is checked by whoever enables them next."""
        if not self.clock.lockstep:
            time.sleep(max(0.0, CONTROL_PERIOD - (time.monotonic() - self._last_idle_cycle)))
            self._last_idle_cycle = time.monotonic()
        try:
            self.cycle(None)
        except BusFault:
            pass

    def idle_until(self, condition, timeout: float) -> bool:
        """Keep the bus alive (heartbeats, SYNC, no setpoints) until `condition()` is true or
        `timeout` (clock s) has passed; returns whether the condition came true."""
        start = self.clock.now()
        while not condition():
            if self.clock.now() - start > timeout:
                return False
            self._cycle_without_health()
        return True

    def enable(self) -> None:
        """ENABLE every node (each holds its measured position: no jump); from then on a node
        found in any other state than ENABLED or HOMING is a fault (e.g. it rebooted)."""
        self.command(Command.ENABLE)
        self._cycle_without_health()
        self._expect_enabled = True

    def disable(self, timeout: float = 1.0) -> None:
        """End of a run: DISABLE every node (controlled stop, then valve closed / brake on)
        and keep SYNC going until all report DISABLED or `timeout` (clock s)."""
        self._expect_enabled = False
        self.command(Command.DISABLE)
        start = self.clock.now()
        while self.clock.now() - start < timeout:
            self._cycle_without_health()
            if all(v.state == NodeState.DISABLED for v in self.nodes.values()):
                return
        raise BusFault("disable: node(s) " + ", ".join(
            str(v.node) for v in self.nodes.values() if v.state != NodeState.DISABLED) + " did not reach DISABLED")

    def controlled_stop(self, timeout: float = 1.0) -> None:
        """Quick-stop every node (controlled deceleration, no fault latched), keep the SYNC
        cycle going until all report a standstill state or `timeout` (clock s), then disable."""
        self._expect_enabled = False
        try:
            self.command(Command.QUICK_STOP, wait=False)
        except BusFault:
            self.emergency_stop()
            return
        start = self.clock.now()
        while self.clock.now() - start < timeout:
            self._cycle_without_health()
            if all(v.state in (NodeState.DISABLED, NodeState.FAULT) for v in self.nodes.values()):
                return
        self.emergency_stop()

    @property
    def legs_may_move(self) -> bool:
        """True between enable() and a stop, or while any node reports ENABLED or HOMING."""
        return self._expect_enabled or any(v.state in (NodeState.ENABLED, NodeState.HOMING) for v in self.nodes.values())

    def extensions(self) -> list[float]:
        """The extensions (m) the nodes last reported, in node order."""
        return [self.nodes[n].position for n in self.node_ids]

    def close(self) -> None:
        """Stop receiving (the bus itself belongs to the caller)."""
        self._notifier.stop()


class _Receiver(can.Listener):
    def __init__(self, manager: LinkManager) -> None:
        self.manager = manager

    def on_message_received(self, msg: can.Message) -> None:
        self.manager.receive(msg)

    def on_error(self, exc: Exception) -> None:
        """A receive error (adapter gone): the health check will see the silence."""
