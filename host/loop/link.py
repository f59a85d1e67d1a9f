"""The host's side of the CAN bus (protocol version 2): bring the six link nodes up, stream
time-stamped setpoints ahead of the nodes' clocks, send SYNC (which disciplines those clocks),
collect status, watch health, stop.

The nodes keep the time: each buffers the points of its leg's path and follows them on its own
1 kHz clock, so the host only has to stay ahead (`lead`, 100 ms by default); a host that pauses
for less than that does not disturb the legs, and one that pauses for longer finds them
stopped by themselves. Each cycle sends the host heartbeat when due, the points that are due
(paced: at most two per node and a bit budget per cycle, so a refill after a pause never
crowds a 5 ms window of the bus past 60 %), then SYNC. In real time the cycle never waits for
the replies: a node is lost when it misses three SYNCs while others answer, the bus when no
node answers for 0.2 s. In lockstep (SYNC drives the nodes' time) it waits for each reply, at
most 0.5 s of wall time. Every stop path ends within a bounded wall time on both clocks.

Frames are built and read only through the protocol codec. Received frames arrive through a
python-can Notifier; every sent frame is also handed to the extra listeners (the CAN log), so
the log holds both directions.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import can

from protocol import (
    AckResult,
    Command,
    E2EReceiver,
    E2ESender,
    EStopReason,
    Fault,
    NodeState,
    ProtocolError,
    default_codec,
)
from protocol.busload import frame_bits_worst
from protocol.enums import describe_faults, name_of
from protocol.frames import (
    HOST_HEARTBEAT_PERIOD,
    NODE_IDS,
    NODE_TO_HOST,
    SYNC_PERIOD,
    wire_time,
)
from stewart_common.errors import JobError, StewartError

log = logging.getLogger(__name__)

CONTROL_PERIOD = SYNC_PERIOD  # s, the host's SYNC (200 Hz)
#: How far ahead of the nodes' clocks the host keeps their setpoint buffers (s).
DEFAULT_LEAD = 0.100
#: The lead's range (s): at least four SYNC periods; at most what a node's 64-point buffer
#: holds at one point per SYNC period (320 ms) less a margin for the points queued behind.
MIN_LEAD, MAX_LEAD = 0.020, 0.250
NODE_HEARTBEAT_TIMEOUT = 0.300  # s without a node heartbeat -> node lost
#: SYNCs a node may leave unanswered before it counts as lost in lockstep (every reply is waited
#: for), and health checks in a row in real time without its STATUS while others' came (replies
#: come in bursts when a process on the way stalls, in node order; 50 ms, still well inside the
#: lead, so a node that is really gone has not yet finished its buffer when the others are stopped).
MISSED_REPLIES_LIMIT, MISSED_REPLIES_LIMIT_REALTIME = 3, 10
#: The receive thread's wait for a frame (s): also how long close() can wait for it to end
#: (python-can's default of 1 s added a second to every exit, a simulated run's included).
RECEIVE_TIMEOUT = 0.05
#: No STATUS from any node for this long (s): the bus or all nodes are gone.
ALL_SILENT = 0.200
#: A gap between two cycles longer than this (s) means the host itself stalled; for
#: STALL_GRACE s after it, silence is not held against the nodes (their frames queued up).
STALL, STALL_GRACE = 3 * CONTROL_PERIOD, 0.050
#: Lockstep: longest wall time (s) to wait for the replies to one SYNC.
LOCKSTEP_REPLY_TIMEOUT = 0.5
#: Longest wall time (s) a stop path (controlled stop, disable, bring-up) may take, and the
#: emergency stop's repetition (in clock seconds too: a lockstep run repeats it as often on any
#: machine).
STOP_WALL_TIME, ESTOP_REPEAT_TIME = 2.0, 0.5
#: Pacing: points per node per cycle, and the bits the host may put on the bus per 5 ms cycle
#: (60 % of the window less the worst the nodes send in it: six STATUS, six EMCY, one
#: heartbeat or diagnostic).
POINTS_PER_CYCLE = 2
#: Commands: how long to wait for each acknowledgement in real time (s), attempts in all, and
#: how many go out per 5 ms window (with their acks, six EMCY and the cycle they stay under 60 %).
COMMAND_ACK_TIMEOUT, COMMAND_ATTEMPTS, COMMANDS_PER_WINDOW = 0.1, 3, 3
#: The states a command leaves a node in (a repeated command that finds it there is done).
GOALS = {
    Command.ENABLE: {NodeState.ENABLED},
    Command.DISABLE: {NodeState.STOPPING, NodeState.DISABLED},
    Command.QUICK_STOP: {NodeState.STOPPING, NodeState.DISABLED, NodeState.FAULT},
    Command.CLEAR_FAULT: {NodeState.DISABLED},
    Command.HOME: {NodeState.HOMING},
    Command.REBOOT: {NodeState.BOOT},
}
WINDOW_BITS = 0.6 * 1_000_000 * CONTROL_PERIOD
NODE_BITS = (6 + 6 + 1) * frame_bits_worst(8)


class BusFault(JobError):
    """A node faulted, went silent or refused a command: the platform must stop."""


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
    following_error: float = math.nan  # m, STATUS's own (10 um steps)
    protocol_version: int | None = None
    last_heartbeat: float = -math.inf
    last_status: float = -math.inf
    sampled_at: float = math.nan  # bus time (s) of the SYNC its last STATUS answered: `position`'s
    unanswered: int = 0  # SYNCs sent since its last STATUS
    answered: bool = False  # a STATUS came since the last health check
    behind: int = 0  # health checks in a row without its STATUS while others' came (real time)
    diagnostics: dict = field(default_factory=dict)  # totals of its DIAGNOSTIC counts; lead_min, ms
    pending: deque = field(
        default_factory=deque
    )  # planned points (t s, position m, velocity m/s) not yet sent
    last_sent: float = -math.inf  # bus time of the last point sent (s)


class LinkManager:
    """Bring-up, setpoint streaming, SYNC cycle and health of the link nodes on one bus.

    `queue(t, setpoints)` plans one point per node for bus time t; `cycle()` is the only
    thing that moves time on: it sends what is due, then SYNC, and checks health, raising
    BusFault on any fault.
    """

    def __init__(
        self,
        bus: can.BusABC,
        node_ids: Sequence[int] = NODE_IDS,
        clock: WallClock | LockstepClock | None = None,
        listeners: Iterable[can.Listener] = (),
        reply_timeout: float | None = None,
        lead: float = DEFAULT_LEAD,
    ) -> None:
        self.bus = bus
        self.node_ids = tuple(node_ids)
        self.clock = clock or WallClock()
        self.codec = default_codec()
        self.sender = E2ESender(self.codec)
        self.receiver = E2EReceiver()
        self.nodes = {node: NodeView(node) for node in self.node_ids}
        self.reply_timeout = LOCKSTEP_REPLY_TIMEOUT if reply_timeout is None else reply_timeout
        self.lead = lead
        self.cycles = 0
        self.acks: dict[int, Mapping[str, Any]] = {}
        self.counters = {"late_points": 0, "stalls": 0}
        self.longest_stall = 0.0  # s, the longest gap between two cycles while streaming
        self.last_sync_time = math.nan  # the bus time the last SYNC carried (s)
        self._sequence = 0
        self._last_heartbeat_sent = -math.inf
        self._last_cycle: float | None = None
        self._grace_until = -math.inf
        self._last_any_status = -math.inf
        self._window_start = -math.inf  # wall time the last cycle or command group began
        self._streaming = False  # between enable() and a stop: points are sent
        self._expect_enabled = False  # between enable() and a stop: every node must be ENABLED/HOMING
        self._lock = threading.Condition()
        self._send_listeners = list(listeners)
        self._setpoint_bits = frame_bits_worst(self.codec.db.get_message_by_name("SETPOINT_1").length)
        self._sync_bits = frame_bits_worst(self.codec.db.get_message_by_name("SYNC").length)
        self._notifier = can.Notifier(bus, [_Receiver(self), *self._send_listeners], timeout=RECEIVE_TIMEOUT)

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
                view.last_status, view.unanswered, view.answered = now, 0, True
                view.sampled_at = self.last_sync_time
                self._last_any_status = now
            elif frame.kind == "heartbeat":
                view.state, view.faults = signals["state"], Fault(signals["faults"])
                view.protocol_version, view.last_heartbeat = signals["version"], now
            elif frame.kind == "emcy":
                view.faults |= Fault(signals["faults"])
                view.state = signals["state"]
            elif frame.kind == "command_ack":
                self.acks[frame.node] = signals
                view.state = signals["state"]  # newer than any STATUS received before it
            elif frame.kind == "diagnostic":
                totals = view.diagnostics
                for name in ("bad_crc", "bad_counter", "implausible", "malformed", "foreign"):
                    totals[name] = totals.get(name, 0) + signals[name]
                totals["lead"] = signals["lead"]
                if view.state is NodeState.ENABLED:
                    totals["lead_min"] = min(totals.get("lead_min", 255), signals["lead_min"])
                totals["sync_gap_max"] = max(totals.get("sync_gap_max", 0), signals["sync_gap"])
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

    def emergency_stop(self, reason: int = EStopReason.UNSPECIFIED) -> None:
        """Broadcast the emergency stop (highest priority frame): every node stops and latches
        ESTOP. Repeated every cycle until every node reports ESTOP latched, for at most
        ESTOP_REPEAT_TIME of clock and of wall time (a node that is gone cannot report: it
        is named in a warning)."""
        self._end_stream()
        start, wall = self.clock.now(), time.monotonic() + ESTOP_REPEAT_TIME
        while True:
            self._send(self.sender.encode("estop", None, reason=reason))
            unconfirmed = [v.node for v in self.nodes.values() if Fault.ESTOP not in v.faults]
            if not unconfirmed:
                return
            if self.clock.now() - start > ESTOP_REPEAT_TIME or time.monotonic() > wall:
                log.warning(
                    "emergency stop: node(s) %s did not confirm it within %g s; their own watchdogs "
                    "must stop their legs",
                    unconfirmed,
                    ESTOP_REPEAT_TIME,
                )
                return
            self.idle_cycle()

    def command(self, command: Command, nodes: Iterable[int] | None = None, wait: bool = True) -> None:
        """Send a command to the nodes (default: all) and, with `wait`, require each ack to be
        ACCEPTED (BusFault naming the node, the reason and any blocking cause otherwise). A
        node that does not answer is asked again, up to COMMAND_ATTEMPTS times in all (a frame
        lost, or the first frame of a new host whose alive counter the node finds stale); a
        repeat that finds the node already where the command takes it counts as done."""
        targets = tuple(self.node_ids if nodes is None else nodes)
        self._sequence = (self._sequence + 1) % 256
        pending = list(targets)
        acks: dict[int, Mapping[str, Any]] = {}
        for attempt in range(COMMAND_ATTEMPTS if wait else 1):
            with self._lock:
                for node in pending:
                    self.acks.pop(node, None)
            for index, node in enumerate(pending):
                if index and index % COMMANDS_PER_WINDOW == 0:
                    self._next_window()
                self._send(self.sender.encode("command", node, command=command, sequence=self._sequence))
            if not wait:
                return
            deadline = time.monotonic() + (self.reply_timeout if self.clock.lockstep else COMMAND_ACK_TIMEOUT)
            with self._lock:
                while any(node not in self.acks for node in pending) and time.monotonic() < deadline:
                    self._lock.wait(max(0.0, deadline - time.monotonic()))
                for node in [n for n in pending if n in self.acks]:
                    ack = self.acks[node]
                    repeat_done = (
                        attempt > 0
                        and ack["result"] == AckResult.WRONG_STATE
                        and ack["state"] in GOALS[command]
                    )
                    acks[node] = {**ack, "result": AckResult.ACCEPTED} if repeat_done else ack
                pending = [n for n in pending if n not in acks]
            if not pending:
                break
        if pending:
            raise BusFault(f"{command.name}: no acknowledgement from node(s) {pending}")
        for node in targets:
            ack = acks[node]
            if ack["result"] != AckResult.ACCEPTED:
                causes = f", cause {describe_faults(ack['causes'])}" if ack["causes"] else ""
                raise BusFault(
                    f"node {node}: {command.name} rejected ({name_of(ack['result'])}{causes}, "
                    f"node in {name_of(ack['state'])})"
                )

    # -- setpoints ----------------------------------------------------------------------------

    def queue(self, t: float, setpoints: Sequence[tuple[float, float]]) -> None:
        """Plan one point per node (extension m, velocity m/s, in node order) for bus time t (s);
        points are planned in time order and sent by `cycle` ahead of the nodes' clocks."""
        for view, point in zip(self.nodes.values(), setpoints):
            view.pending.append((t, point[0], point[1]))

    def replace_from(self, t: float) -> None:
        """Forget what was planned for bus time t and later: the next point queued for a time
        at or before the last one sent replaces it and everything after it in the nodes'
        buffers (a new move, a stop)."""
        for view in self.nodes.values():
            while view.pending and view.pending[-1][0] >= t:
                view.pending.pop()

    @property
    def planned_until(self) -> float:
        """The bus time of the last point planned or sent (s), -inf before any."""
        return max((v.pending[-1][0] if v.pending else v.last_sent) for v in self.nodes.values())

    def _send_points(self, now: float, budget: float) -> None:
        """The due points, earliest first, at most POINTS_PER_CYCLE per node and within
        `budget` bits; a point whose time has passed is dropped (the node would refuse it)."""
        for view in self.nodes.values():
            while view.pending and view.pending[0][0] <= now:
                view.pending.popleft()
                self.counters["late_points"] += 1
        horizon = now + self.lead + 1e-9
        for _ in range(POINTS_PER_CYCLE):
            for view in self.nodes.values():
                if not view.pending or view.pending[0][0] > horizon or budget < self._setpoint_bits:
                    continue
                t, position, velocity = view.pending.popleft()
                self._send(
                    self.sender.encode(
                        "setpoint", view.node, time=wire_time(t), position=position, velocity=velocity
                    )
                )
                view.last_sent = t
                budget -= self._setpoint_bits

    # -- the cycle ------------------------------------------------------------------------------

    def cycle(self, at: float | None = None) -> dict[int, NodeView]:
        """One control period: heartbeat when due, the due points (while streaming), SYNC
        stamped with bus time `at` (default now: the time the SYNC was due), the replies
        (lockstep: waited for), health check."""
        now = self.clock.now()
        self._note_stall(now)
        self._window_start = time.monotonic()
        budget = WINDOW_BITS - NODE_BITS - self._sync_bits
        if now - self._last_heartbeat_sent >= HOST_HEARTBEAT_PERIOD - 1e-9:
            heartbeat = self.sender.encode("host_heartbeat", None, version=self.codec.version)
            self._send(heartbeat)
            budget -= frame_bits_worst(len(heartbeat.data))
            self._last_heartbeat_sent = now
        if self._streaming:
            self._send_points(now, budget)
        with self._lock:
            self.cycles += 1
            for view in self.nodes.values():
                view.unanswered += 1
        self.last_sync_time = now if at is None else at
        self._send(self.sender.encode("sync", None, time=wire_time(self.last_sync_time)))
        if self.clock.lockstep:
            self._wait_for_replies()
        self.clock.advance()
        self._check_health()
        return self.nodes

    def _next_window(self) -> None:
        """Real time: wait until a 5 ms window has passed since the last frames of a cycle or a
        command group, so the next group does not crowd the same window (lockstep: no wait)."""
        if not self.clock.lockstep:
            time.sleep(max(0.0, self._window_start + CONTROL_PERIOD - time.monotonic()))
        self._window_start = time.monotonic()

    def _note_stall(self, now: float) -> None:
        """Notice that the host itself stalled (a long gap since the last cycle)."""
        if self._last_cycle is not None and not self.clock.lockstep:
            gap = now - self._last_cycle
            if gap > STALL:
                self.counters["stalls"] += 1
                if self._streaming:  # only then can a pause empty the nodes' buffers
                    self.longest_stall = max(self.longest_stall, gap)
                self._grace_until = now + STALL_GRACE
        self._last_cycle = now

    def _wait_for_replies(self) -> None:
        """Lockstep: wait (at most reply_timeout of wall time) for every node that still answers."""
        deadline = time.monotonic() + self.reply_timeout
        with self._lock:
            while True:
                waiting = [v for v in self.nodes.values() if 0 < v.unanswered <= MISSED_REPLIES_LIMIT]
                left = deadline - time.monotonic()
                if not waiting or left <= 0:
                    return
                self._lock.wait(left)

    def _check_health(self) -> None:
        now = self.clock.now()
        views = self.nodes.values()
        for view in views:
            if view.state == NodeState.FAULT or view.faults:
                raise BusFault(
                    f"node {view.node}: fault {describe_faults(view.faults)} (state {name_of(view.state)})"
                    + self._stall_note(view)
                )
            if self._expect_enabled and view.state not in (None, NodeState.ENABLED, NodeState.HOMING):
                raise BusFault(
                    f"node {view.node}: in {name_of(view.state)} while enabled (rebooted, or stopped "
                    "on its own)"
                )
        with self._lock:
            answered = {view.node: view.answered for view in views}
            for view in views:
                view.answered = False
        if now < self._grace_until:
            return
        if self.clock.lockstep:
            answering = [v for v in views if v.unanswered == 0]
            silent_nodes = [v for v in views if v.unanswered >= MISSED_REPLIES_LIMIT]
        else:  # replies come in bursts after a stall on the way, in node order: count checks, not SYNCs
            answering = [v for v in views if answered[v.node]]
            for view in views:
                view.behind = 0 if answered[view.node] else view.behind + bool(answering)
            silent_nodes = [v for v in views if v.behind >= MISSED_REPLIES_LIMIT_REALTIME]
        for view in silent_nodes:
            raise BusFault(f"node {view.node}: no status for {view.unanswered} SYNC periods (node silent)")
        silent = now - max(self._last_any_status, self._grace_until - STALL_GRACE)
        if not answering and silent > ALL_SILENT and self.cycles > MISSED_REPLIES_LIMIT:
            raise BusFault(f"no STATUS from any node for {silent:.2f} s (bus or nodes lost)")
        for view in views:
            if view.last_heartbeat > -math.inf and now - view.last_heartbeat > NODE_HEARTBEAT_TIMEOUT:
                raise BusFault(
                    f"node {view.node}: no heartbeat for {now - view.last_heartbeat:.3f} s (node lost)"
                )

    def _stall_note(self, view: NodeView) -> str:
        """Why a SETPOINT_TIMEOUT happened, when the host knows: it paused longer than the lead."""
        if Fault.SETPOINT_TIMEOUT in view.faults and self.longest_stall > self.lead:
            return (
                f": its setpoint buffer ran dry while the host paused for {self.longest_stall:.2f} s "
                f"(longer than the {self.lead:.2f} s lead)"
            )
        return ""

    # -- bring-up and stop ------------------------------------------------------------------

    def bring_up(self, timeout: float = 2.0, clear_faults: bool = False) -> None:
        """Wait (cycling SYNC) until every node has sent a heartbeat with our protocol version,
        left BOOT and answered a SYNC with a STATUS (so its extension is known); with
        `clear_faults`, clear latched faults; otherwise a latched fault is reported and
        nothing is enabled. Timeout in clock seconds (and as much wall time, at least
        STOP_WALL_TIME); BusFault naming the nodes missing."""
        start, wall = self.clock.now(), time.monotonic() + max(timeout, STOP_WALL_TIME)
        while True:
            views = self.nodes.values()
            ready = all(
                v.protocol_version is not None
                and v.state not in (None, NodeState.BOOT)
                and math.isfinite(v.position)
                for v in views
            )
            if ready:
                break
            if self.clock.now() - start > timeout or time.monotonic() > wall:
                silent = [v.node for v in views if v.protocol_version is None]
                booting = [
                    v.node
                    for v in views
                    if v.protocol_version is not None and v.state in (None, NodeState.BOOT)
                ]
                mute = [
                    v.node for v in views if v.node not in silent + booting and not math.isfinite(v.position)
                ]
                why = "; ".join(
                    text
                    for text in (
                        f"no heartbeat from node(s) {silent} (powered? right bus and bitrate? node ids 1..6?)"
                        if silent
                        else "",
                        f"node(s) {booting} still in BOOT" if booting else "",
                        f"no STATUS from node(s) {mute} (do they see the SYNC?)" if mute else "",
                    )
                    if text
                )
                raise BusFault(f"bring-up: {why} within {timeout:.1f} s")
            self.idle_cycle()
        for view in self.nodes.values():
            if view.protocol_version != self.codec.version:
                raise BusFault(
                    f"node {view.node}: protocol version {view.protocol_version}, host speaks {self.codec.version}"
                )
        faulted = [v for v in self.nodes.values() if v.state == NodeState.FAULT or v.faults]
        if faulted and not clear_faults:
            raise BusFault(
                "bring-up: latched fault(s): "
                + "; ".join(f"node {v.node} {describe_faults(v.faults)}" for v in faulted)
                + " (clear them with --clear-faults)"
            )
        if faulted:
            self.clear_faults()

    def clear_faults(self) -> None:
        """CLEAR_FAULT every node with a latched fault (BusFault when one refuses: its cause
        is still there), then two idle cycles so their states are fresh."""
        faulted = [v for v in self.nodes.values() if v.state == NodeState.FAULT or v.faults]
        if not faulted:
            return
        self.command(Command.CLEAR_FAULT, [v.node for v in faulted])
        with self._lock:
            for view in faulted:
                view.faults = Fault(0)
        for _ in range(2):
            self.idle_cycle()

    def idle_cycle(self) -> None:
        """One SYNC without setpoints, paced at the control period in real time; health is
        checked by whoever enables the legs next (a BusFault here is not raised)."""
        if not self.clock.lockstep:
            time.sleep(max(0.0, CONTROL_PERIOD - (time.monotonic() - self._window_start)))
        try:
            self.cycle()
        except BusFault:
            pass

    def idle_until(self, condition, timeout: float) -> bool:
        """Keep the bus alive (heartbeats, SYNC, no setpoints) until `condition()` is true or
        `timeout` (clock s) has passed; returns whether the condition came true."""
        start = self.clock.now()
        while not condition():
            if self.clock.now() - start > timeout:
                return False
            self.idle_cycle()
        return True

    def enable(self) -> None:
        """ENABLE every node (each holds its measured position until the first point of the
        stream, which must come within the nodes' setpoint timeout); from then on a node found
        in any other state than ENABLED or HOMING is a fault (e.g. it rebooted)."""
        for view in self.nodes.values():
            view.pending.clear()
            view.last_sent = -math.inf
        self.command(Command.ENABLE)
        self._streaming = self._expect_enabled = True

    def _end_stream(self) -> None:
        self._streaming = self._expect_enabled = False
        for view in self.nodes.values():
            view.pending.clear()

    def _idle_until_at_rest(self, states: tuple, timeout: float) -> bool:
        """Cycle until every node is in one of `states`, for at most `timeout` clock seconds and
        STOP_WALL_TIME of wall time; whether they got there."""
        start, wall = self.clock.now(), time.monotonic() + STOP_WALL_TIME
        while self.clock.now() - start < timeout and time.monotonic() < wall:
            self.idle_cycle()
            if all(v.state in states for v in self.nodes.values()):
                return True
        return False

    def disable(self, timeout: float = 1.0) -> None:
        """End of a run: DISABLE every node (controlled stop, then valve closed / brake on)
        and keep SYNC going until all report DISABLED or `timeout` (clock s)."""
        self._end_stream()
        self.command(Command.DISABLE)
        if not self._idle_until_at_rest((NodeState.DISABLED,), timeout):
            raise BusFault(
                "disable: node(s) "
                + ", ".join(str(v.node) for v in self.nodes.values() if v.state != NodeState.DISABLED)
                + " did not reach DISABLED"
            )

    def controlled_stop(self, timeout: float = 1.0) -> None:
        """Quick-stop every node (controlled deceleration, no fault latched), keep the SYNC
        cycle going until all report a standstill state or `timeout` (clock s; at most
        STOP_WALL_TIME of wall time), else the emergency stop."""
        self._end_stream()
        try:
            self._next_window()  # not in the window of the last streaming cycle
            self.command(Command.QUICK_STOP, wait=False)
        except BusFault:
            self.emergency_stop(EStopReason.HOST_FAULT)
            return
        if not self._idle_until_at_rest((NodeState.DISABLED, NodeState.FAULT), timeout):
            self.emergency_stop(EStopReason.NODE_LOST)

    def stop_after_failure(self) -> None:
        """controlled_stop on the way out of a failure, whose error is the one raised: a stop
        that fails too (the bus itself gone) is logged (one line on stderr), and the nodes' own
        watchdogs stop the legs."""
        try:
            self.controlled_stop()
        except StewartError as exc:
            log.error(
                "stewart-host: the controlled stop failed (%s); the nodes' own watchdogs stop the legs", exc
            )

    @property
    def legs_may_move(self) -> bool:
        """True between enable() and a stop, or while any node that still answers reports
        ENABLED or HOMING. A node gone silent keeps the last state it reported, but no stop
        can reach it (its own watchdog stops its leg): it is not waited for a second time."""
        limit = MISSED_REPLIES_LIMIT if self.clock.lockstep else MISSED_REPLIES_LIMIT_REALTIME
        return self._expect_enabled or any(
            v.state in (NodeState.ENABLED, NodeState.HOMING) and v.unanswered <= limit
            for v in self.nodes.values()
        )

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
