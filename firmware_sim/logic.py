"""One link controller's firmware: a frame handler ("ISR"), a fixed-rate 1 kHz `step()` and
the protections, around an explicit state machine (firmware_sim/statemachine.py). The node
keeps the time: setpoints are time-stamped points buffered on its own clock
(firmware_sim/setpoints.py), which SYNC only disciplines (firmware_sim/clock.py), so a host that
stutters does not stop the leg while the buffer lasts, and a buffer that runs dry is a
controlled stop by the node itself.

The logic touches its hardware only through `hal` (firmware_sim/node.py's board in the
simulation, a test's stand-in elsewhere): `hal.send(msg)` puts a frame on the bus,
`hal.read_encoder()` samples the leg's encoder (counts of `encoder.resolution`),
`hal.encoder_ok` says whether its signal is there, and `step()` returns the drive command
for the actuator (u in [-u_max, u_max]) or None to hold the leg (valve closed, brake on).
The actuator model, the encoder model and any injected fault stay on the board.

The runtime calls, always under its one lock:

- `handle(msg, kind, frame=None, since=0)` for every frame addressed to this node (or
  broadcast): validated with the codec (DLC, CRC, ranges) and the E2E alive counter, each
  refusal counted by reason (`counters`, and DIAGNOSTIC every `diagnostic_period`); then the
  kind's handler. `since` is when the frame arrived, us after the last step began.
- `step()` once per control period: encoder read, state action (the buffered path, homing,
  controlled stop, or valve closed), protections, heartbeat and diagnostics, boot timer;
  `stall()` for a period the MCU lost (hung): its clock runs on, nothing else happens.

Protections (ENABLED and HOMING): following error, measured speed, stroke (a setpoint beyond
the soft limits, or the measured position beyond them by `overtravel`), encoder lost or
jumping, host heartbeat missing for `host_heartbeat_timeout`; in ENABLED the setpoint stream:
no first point within `setpoint_timeout` of ENABLE, or the buffer run dry (SETPOINT_TIMEOUT,
the stop begins at the last point), or the valid stream degraded (E2E_ERRORS: more than
`e2e_error_limit` refused frames on the node's setpoint id within `e2e_window` while fewer
than half the expected setpoints pass). A trip latches the bit, sends EMCY and stops the leg
at `deceleration` from its present setpoint and speed, holds `stop_settle` and until
standstill, then closes the valve (FAULT). Frames that fail their checks only ever count:
they never change what the node does.

Parameters over PARAM_REQUEST: readable in every state, writable in DISABLED and FAULT only
(else WRONG_STATE); a value outside its bounds (`protocol.params.WRITE_BOUNDS`) or one that
breaks the config rules is OUT_OF_RANGE.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Protocol

import can

from firmware_sim.clock import BusClock, unwrap
from firmware_sim.config import PARAMETERS, FirmwareConfig, check_consistency, field_value
from firmware_sim.control import PositionLoop
from firmware_sim.profile import approach, brake
from firmware_sim.setpoints import AHEAD, FAST, FULL, JUMP, LATE, Plausibility, SetpointBuffer
from firmware_sim.statemachine import (
    BOOT,
    DISABLED,
    ENABLED,
    FAULT,
    HOMING,
    MOVING,
    NO_FAULT,
    STOPPING,
    NodeStateMachine,
)
from protocol import (
    AckResult,
    Codec,
    Command,
    E2EReceiver,
    E2ESender,
    Fault,
    Frame,
    NodeState,
    Param,
    ParamResult,
    ProtocolError,
)
from protocol.enums import describe_faults, name_of
from protocol.params import write_allowed
from stewart_common.errors import InputError

if TYPE_CHECKING:  # node.py imports this module
    from firmware_sim.node import LinkNode

log = logging.getLogger("firmware_sim")

WRITABLE_STATES = frozenset({DISABLED, FAULT})
UPTIME_WRAP = 1 << 24  # HEARTBEAT.Uptime's range, in its 10 ms counts
STANDSTILL_SPEED = 0.001  # m/s, a stop ends once the measured speed is below this ...
STOP_SETTLE_MAX = 0.1  # s, ... or this long after the settle time, whatever the speed
FOLLOWING_ERROR, VELOCITY_LIMIT, STROKE_LIMIT, ENCODER = (
    int(f) for f in (Fault.FOLLOWING_ERROR, Fault.VELOCITY_LIMIT, Fault.STROKE_LIMIT, Fault.ENCODER)
)
#: Every count in `counters` (the C firmware keeps the same, in this order: firmware_sim.cgen).
COUNTERS = (
    "dropped",
    *(
        f"dropped_{reason}"
        for reason in ("bad_frame", "wrong_dlc", "bad_crc", "out_of_range", "alive", "implausible")
    ),
    *(f"rx_{kind}" for kind in ("sync", "setpoint", "command", "param_request", "host_heartbeat", "estop")),
    "setpoints_ignored",
    *(f"refused_{reason}" for reason in (LATE, AHEAD, FAST, JUMP, FULL)),
    "host_version_mismatch",
    "rejected_commands",
    "buffer_dry",
)
#: Codec refusal reasons -> the DIAGNOSTIC field that counts them (the rest: malformed).
DIAGNOSTIC_REASONS = {"bad_crc": "bad_crc", "alive": "bad_counter", "implausible": "implausible"}


class Hal(Protocol):
    """The node's hardware as the logic sees it (firmware_sim/node.py's board, a test's stand-in)."""

    def send(self, msg: can.Message) -> None: ...

    def read_encoder(self) -> int: ...

    @property
    def encoder_ok(self) -> bool: ...


class NodeLogic:
    """A link controller's logic. Read `state`, `faults`, `measured` (m), `setpoint` (m), `counters`."""

    __slots__ = (  # the step reads some 60 of them per ms: slots are quicker than a large instance dict
        "_bad_setpoint_ticks",
        "_boot_config",
        "_boot_ticks",
        "_decel",
        "_diag",
        "_diagnostic_delay_ticks",
        "_diagnostic_ticks",
        "_e2e_limit",
        "_enabled_tick",
        "_error_range",
        "_fe_limit",
        "_good_setpoint_ticks",
        "_handlers",
        "_hard_max",
        "_hard_min",
        "_heartbeat_ticks",
        "_homing_speed",
        "_host_tick",
        "_host_timeout_ticks",
        "_jump",
        "_lead_min",
        "_next_diagnostic",
        "_next_heartbeat",
        "_position_range",
        "_resolution",
        "_sender",
        "_setpoint_timeout_ticks",
        "_settle_left",
        "_settle_max_ticks",
        "_settle_ticks",
        "_soft_max",
        "_soft_min",
        "_status_frame",
        "_stop_controlled",
        "_stream_tick",
        "_sync_steps",
        "_sync_tick",
        "_v_limit",
        "_velocity_range",
        "_window_ticks",
        "buffer",
        "clock",
        "codec",
        "config",
        "counters",
        "dt",
        "dt_us",
        "e2e",
        "hal",
        "loop",
        "measured",
        "node_id",
        "setpoint",
        "setpoint_acceleration",
        "setpoint_velocity",
        "sm",
        "tick",
    )

    def __init__(self, node_id: int, config: FirmwareConfig, *, codec: Codec, hal: Hal):
        """Power-on: BOOT, the leg where `hal`'s encoder reads it."""
        self.node_id = node_id
        self.codec = codec
        self.hal = hal
        self.counters: Counter[str] = Counter()
        self.sm = NodeStateMachine(self._on_state_change)
        self._position_range, self._velocity_range, self._error_range = (
            codec.limits("status", name) for name in ("position", "velocity", "following_error")
        )
        self._handlers = {
            "sync": self._on_sync,
            "setpoint": self._on_setpoint,
            "command": self._on_command,
            "param_request": self._on_param,
            "host_heartbeat": self._on_host_heartbeat,
            "estop": self._on_estop,
        }
        self.config = self._boot_config = config
        self.dt = config.timing.control_period
        self.dt_us = round(self.dt * 1e6)  # the node's clock counts whole microseconds
        self._resolution = config.encoder.resolution
        self.measured = self._read_encoder()
        self.loop = PositionLoop(config.control, config.leg_rated_velocity, self.dt, self.measured)
        self._power_on()

    # -- configuration ----------------------------------------------------------------------

    def _power_on(self) -> None:
        """The MCU's own state after reset (the leg and its encoder stay where they are); parameters
        written over CAN live in RAM, so a reset restores the configured ones."""
        self.config = self._boot_config
        self.tick = 0
        self.e2e = E2EReceiver()
        self._sender = E2ESender(self.codec)
        self._status_frame = self._sender.encoder("status", self.node_id)
        self.clock = BusClock()
        self.setpoint = self.measured
        self.setpoint_velocity = 0.0
        self.setpoint_acceleration = 0.0
        self._enabled_tick = 0
        self._stream_tick: int | None = None  # when the first valid setpoint after ENABLE arrived
        self._host_tick: int | None = None
        self._sync_tick: int | None = None
        self._next_heartbeat: int | None = None  # set when BOOT ends, with _next_diagnostic
        self._next_diagnostic = 0
        self._bad_setpoint_ticks: deque[int] = deque()
        self._good_setpoint_ticks: deque[int] = deque()
        self._diag: Counter[str] = Counter()
        self._lead_min: int | None = None  # the buffer's least reach since the last DIAGNOSTIC (us)
        self._stop_controlled = False
        self._settle_left = 0
        self._configure()

    def _configure(self) -> None:
        """Precompute the step's constants from the config (after power-on or a parameter write)."""
        cfg, dt = self.config, self.dt
        lim, t = cfg.limits, cfg.timing
        self.loop.configure(cfg.control, cfg.leg_rated_velocity)
        self._boot_ticks = max(1, round((t.boot_time + (self.node_id - 1) * t.heartbeat_stagger) / dt))
        self._heartbeat_ticks = max(1, round(t.heartbeat_period / dt))
        self._diagnostic_ticks = max(1, round(t.diagnostic_period / dt))
        self._diagnostic_delay_ticks = max(
            1, round(t.heartbeat_stagger / 2 / dt)
        )  # between two nodes' heartbeats
        self._host_timeout_ticks = max(1, round(t.host_heartbeat_timeout / dt))
        self._setpoint_timeout_ticks = max(1, round(t.setpoint_timeout / dt))
        self._settle_ticks = round(t.stop_settle / dt)
        self._settle_max_ticks = round(STOP_SETTLE_MAX / dt)
        self._window_ticks = max(1, round(lim.e2e_window / dt))
        self._e2e_limit = lim.e2e_error_limit
        self._sync_steps = round(t.sync_period / dt)  # the host sends one point per node per SYNC
        self._fe_limit = lim.following_error
        self._v_limit = lim.velocity
        self._soft_min, self._soft_max = lim.stroke_min, lim.stroke_max
        self._hard_min, self._hard_max = lim.stroke_min - lim.overtravel, lim.stroke_max + lim.overtravel
        self._jump = lim.encoder_jump
        self._decel = lim.deceleration
        self._homing_speed = lim.homing_speed
        plausible = Plausibility(
            lim.velocity, lim.setpoint_acceleration, lim.setpoint_jump, round(t.max_lead * 1e6)
        )
        buffered = getattr(self, "buffer", None)  # unset at power-on
        self.buffer = SetpointBuffer(t.buffer_points, plausible, cubic=t.interpolation == "cubic")
        if buffered is not None:  # a parameter write keeps what is buffered
            for name in ("points", "knot", "last_time", "received"):
                setattr(self.buffer, name, getattr(buffered, name))

    # -- what the board and tests read ------------------------------------------------------

    @property
    def state(self) -> NodeState:
        """protocol.NodeState."""
        return self.sm.state

    @property
    def faults(self) -> Fault:
        """Latched fault bits."""
        return self.sm.faults

    @property
    def time(self) -> float:
        """Time since power-on (s), counted in control steps: the node's own clock."""
        return self.tick * self.dt

    def bus_time(self) -> float | None:
        """The node's idea of bus time now (s), None before the first SYNC."""
        now = self.clock.now(self.tick * self.dt_us)
        return None if now is None else now * 1e-6

    def _enabled_bus_time(self, local: int) -> int:
        """Bus time (us) at local time `local` (us) in a state that follows setpoints: ENABLE
        needs a time base (active_causes), so there is one."""
        now = self.clock.now(local)
        if now is None:
            raise RuntimeError(f"node {self.node_id}: following setpoints without a time base")
        return now

    @property
    def velocity(self) -> float:
        """The measured speed the protections watch and STATUS reports (m/s)."""
        return self.loop.velocity

    @property
    def path_end(self) -> float:
        """Bus time of the last point of the path the node follows (s)."""
        return self.buffer.last_time * 1e-6

    def lead(self) -> float | None:
        """How far the setpoint buffer reaches beyond now (s), None before the first SYNC."""
        now = self.clock.now(self.tick * self.dt_us)
        return None if now is None else self.buffer.lead(now) * 1e-6

    def reboot(self) -> None:
        """A reset of the MCU (watchdog): BOOT, faults cleared, the leg where it is."""
        self.sm.reboot()

    def _read_encoder(self) -> float:
        """The encoder's reading now (m)."""
        return self.hal.read_encoder() * self._resolution

    # -- frame handler ("ISR") --------------------------------------------------------------

    def handle(self, msg: can.Message, kind: str, frame: Frame | None = None, since: int = 0) -> None:
        """Validate and act on one received frame of `kind` (the runtime routes by id);
        `frame` = the runtime's decode of a broadcast frame, None = decode here; `since` =
        when it arrived, us after the last step began."""
        if frame is None:
            try:
                frame = self.codec.decode(msg)
            except ProtocolError as exc:
                self.e2e.reject(exc)
                self._refused(exc.reason, kind)
                return
        # an emergency stop is obeyed whatever its alive counter (stopping is always safe)
        if kind != "estop" and not self.e2e.check(frame):
            self._refused("alive", kind)
            return
        self.counters["rx_" + kind] += 1
        self._handlers[kind](frame, self.tick * self.dt_us + since)  # the local arrival time, us

    def foreign(self) -> None:
        """A frame on an identifier the protocol does not use went by (counted, nothing else)."""
        self._diag["foreign"] += 1

    def _refused(self, reason: str, kind: str) -> None:
        """Count a frame that failed its checks: it changes nothing else, but refused frames on
        the setpoint id feed the degraded-stream window (E2E_ERRORS)."""
        self.counters["dropped"] += 1
        self.counters["dropped_" + reason] += 1
        self._diag[DIAGNOSTIC_REASONS.get(reason, "malformed")] += 1
        if kind == "setpoint":
            self._bad_setpoint_ticks.append(self.tick)

    # -- frame kinds ------------------------------------------------------------------------

    def _on_sync(self, frame: Frame, arrival: int) -> None:
        """Set the clock, or only discipline it while the leg follows setpoints; reply with STATUS."""
        if self._sync_tick is not None:
            gap = (self.tick - self._sync_tick) * self.dt_us
            self._diag["sync_gap"] = max(self._diag["sync_gap"], _ms(gap))
        self._sync_tick = self.tick
        self.clock.sync(frame.signals["time"], arrival, following=self.sm.state in MOVING)
        self.send_status()

    def _on_setpoint(self, frame: Frame, arrival: int) -> None:
        if self.sm.state is not ENABLED:
            self.counters["setpoints_ignored"] += 1  # only a node that follows setpoints buffers them
            return
        now = self.clock.now(arrival)
        if now is None:
            self._refused("implausible", "setpoint")  # no time base: no SYNC seen yet
            return
        signals = frame.signals
        t = unwrap(signals["time"], now)
        position = signals["position"]
        if not self._soft_min <= position <= self._soft_max:
            self._trip(Fault.STROKE_LIMIT)
            return
        refused = self.buffer.offer(t, position, signals["velocity"], now)
        if refused is not None:
            self.counters["refused_" + refused] += 1
            self._refused("implausible", "setpoint")
            return
        if not self._good_setpoint_ticks and self._stream_tick is None:
            self._stream_tick = self.tick
        self._good_setpoint_ticks.append(self.tick)
        self._expire(self._good_setpoint_ticks)  # kept to the window here, so the step need not

    def _on_host_heartbeat(self, frame: Frame, arrival: int) -> None:
        if frame.signals["version"] != self.codec.version:
            self.counters["host_version_mismatch"] += 1
            return
        self._host_tick = self.tick

    def _on_estop(self, frame: Frame, arrival: int) -> None:
        self._emcy(self.sm.estop())

    def _on_command(self, frame: Frame, arrival: int) -> None:
        command, sequence = frame.signals["command"], frame.signals["sequence"]
        causes = self.active_causes() if command in (Command.ENABLE, Command.CLEAR_FAULT) else NO_FAULT
        result = self.sm.command(command, causes)
        blocking = self.sm.blocking
        if result is not AckResult.ACCEPTED:
            self.counters["rejected_commands"] += 1
            log.info(
                "node %d: %s rejected in %s: %s%s",
                self.node_id,
                name_of(command),
                self.sm.state.name,
                result.name,
                f" ({describe_faults(blocking)})" if blocking else "",
            )
        self.hal.send(
            self._sender.encode(
                "command_ack",
                self.node_id,
                command=int(command),
                sequence=sequence,
                result=result,
                state=self.sm.state,
                causes=blocking,
            )
        )

    def _on_param(self, frame: Frame, arrival: int) -> None:
        param, write, value = frame.signals["param"], frame.signals["write"], frame.signals["value"]
        where = PARAMETERS.get(param)
        if where is None:
            result, value = ParamResult.UNKNOWN_PARAM, 0.0
        else:
            if write:
                result = self._write_param(param, where, value)
            else:
                result = ParamResult.OK
            value = float(getattr(getattr(self.config, where[0]), where[1]))
        self.hal.send(
            self._sender.encode(
                "param_reply",
                self.node_id,
                param=int(param),
                write=int(bool(write)),
                result=result,
                value=value,
            )
        )

    def _write_param(self, param: Param, where: tuple[str, str], value: float) -> ParamResult:
        if self.sm.state not in WRITABLE_STATES:
            return ParamResult.WRONG_STATE
        if not write_allowed(param, value):
            return ParamResult.OUT_OF_RANGE
        section, field = where
        kind = type(getattr(getattr(self.config, section), field))
        if kind is int:
            if value != int(value):
                return ParamResult.OUT_OF_RANGE
            value = int(value)
        source = f"node {self.node_id} parameter"
        try:
            field_value(f"{section}.{field}", kind.__name__, value, source)
            config = self.config.with_changes(**{section: {field: value}})
            check_consistency(config, source)
        except InputError:
            return ParamResult.OUT_OF_RANGE
        self.config = config
        self._configure()
        log.info("node %d: %s.%s = %g", self.node_id, section, field, value)
        return ParamResult.OK

    # -- protections ------------------------------------------------------------------------

    def active_causes(self) -> Fault:
        """Fault causes present now (they block ENABLE, and CLEAR_FAULT of the same bit): no
        host heartbeat or no SYNC (no time base) within the heartbeat timeout, the encoder
        lost, the leg beyond its stroke. Refused frames are never a cause."""
        causes = NO_FAULT
        tick, timeout = self.tick, self._host_timeout_ticks
        if (
            self._host_tick is None
            or tick - self._host_tick >= timeout
            or self._sync_tick is None
            or tick - self._sync_tick >= timeout
            or not self.clock.known
        ):
            causes |= Fault.HOST_HEARTBEAT_TIMEOUT
        if not self.hal.encoder_ok:
            causes |= Fault.ENCODER
        if not self._hard_min <= self.measured <= self._hard_max:
            causes |= Fault.STROKE_LIMIT
        return causes

    def _expire(self, ticks: deque) -> None:
        """Drop the ticks that have left the e2e window."""
        oldest = self.tick - self._window_ticks
        while ticks and ticks[0] <= oldest:
            ticks.popleft()

    def _stream_degraded(self) -> bool:
        """More refused frames on the setpoint id than e2e_error_limit within the window, while
        fewer than half the setpoints expected in it (since the stream began) passed: a valid
        stream that keeps coming beside a stray sender is not degraded, nor one that pauses
        (that is the buffer's business). The step asks only with more refused frames than the
        limit on record (fewer still once the old ones expire)."""
        self._expire(self._bad_setpoint_ticks)
        self._expire(self._good_setpoint_ticks)
        if len(self._bad_setpoint_ticks) <= self._e2e_limit or self._stream_tick is None:
            return False
        span = min(self._window_ticks, self.tick - self._stream_tick)
        return 2 * len(self._good_setpoint_ticks) * self._sync_steps < span

    def internal_error(self) -> None:
        """A firmware error (an exception in the handler): latch INTERNAL and stop, from any state."""
        self._emcy(self.sm.internal_error())

    def _trip(self, bits: Fault) -> None:
        self._emcy(self.sm.trip(bits))

    def _emcy(self, new: Fault) -> None:
        if not new:
            return
        log_fault(self.node_id, new, self.measured, self.time)
        self.hal.send(
            self._sender.encode(
                "emcy",
                self.node_id,
                fault=new,
                faults=self.sm.faults,
                state=self.sm.state,
                position=_clamp(self.measured, self._position_range),
            )
        )

    def _on_state_change(self, old: NodeState, new: NodeState) -> None:
        log_state_change(self.node_id, old, new)
        if old is BOOT and new is not BOOT and self._next_heartbeat is None:
            self._next_heartbeat = self.tick  # booted, or stopped by an ESTOP / internal error while booting
            self._next_diagnostic = self.tick + self._diagnostic_delay_ticks
        if new is BOOT:
            self._power_on()
        elif new is ENABLED and old is DISABLED:
            self.measured = self._read_encoder()  # a fresh reading to hold
            self.loop.reset(self.measured)
            self.setpoint, self.setpoint_velocity, self.setpoint_acceleration = self.measured, 0.0, 0.0
            self.buffer.start(self._enabled_bus_time(self.tick * self.dt_us), self.measured)
            self._enabled_tick = self.tick
            self._stream_tick = None
            self._bad_setpoint_ticks.clear()
            self._good_setpoint_ticks.clear()
        elif new is HOMING:
            self.setpoint_velocity = 0.0
        elif new is STOPPING:
            self._stop_controlled = old in MOVING and self.hal.encoder_ok
            self.setpoint, self.setpoint_velocity, self.setpoint_acceleration = (
                self.measured,
                self.loop.velocity,
                0.0,
            )
            self._settle_left = self._settle_ticks if old in MOVING else 0
        elif new is ENABLED and old is HOMING:
            self.setpoint_acceleration = 0.0
            self.buffer.start(self._enabled_bus_time(self.tick * self.dt_us), self.setpoint)
            self._enabled_tick = self.tick

    # -- the 1 kHz step ---------------------------------------------------------------------

    def step(self) -> float | None:
        """One control period: read, control or hold, protect, heartbeat. Returns the drive
        command u for the actuator, or None: hold the leg."""
        m = self.hal.read_encoder() * self._resolution  # _read_encoder, inline: once a millisecond
        last, self.measured = self.measured, m
        state = self.sm.state
        u = None
        if state is ENABLED or state is HOMING:
            if state is ENABLED:
                self._follow_path()
            else:
                before = self.setpoint_velocity
                self.setpoint, self.setpoint_velocity, arrived = approach(
                    self.setpoint, before, 0.0, self._homing_speed, self._decel, self.dt
                )
                self.setpoint_acceleration = (self.setpoint_velocity - before) / self.dt
                if arrived:
                    self.sm.homing_done()
            if self.sm.state is STOPPING:  # the path ran dry: the stop has begun
                u = self._stop_step(m)
            else:
                u = self._drive(m, last)
            self.tick += 1
            if self._host_tick is None or self.tick - self._host_tick >= self._host_timeout_ticks:
                self._trip(Fault.HOST_HEARTBEAT_TIMEOUT)
        else:
            if state is STOPPING:
                u = self._stop_step(m)
            else:
                self.loop.observe(m)
            self.tick += 1
            if state is BOOT and self.tick >= self._boot_ticks:
                self.sm.boot_done()  # the state change starts the heartbeat
        tick = self.tick
        if self._next_heartbeat is not None and (
            tick >= self._next_heartbeat or tick >= self._next_diagnostic
        ):
            self._periodic()
        return u

    def stall(self) -> None:
        """A control period the MCU lost (hung): its clock runs on, nothing else happens."""
        self.tick += 1

    def deferrable_steps(self) -> int:
        """How many of the coming steps may run late, caught up just before the next frame is
        handled or the next one runs on time, without changing anything the node does: none
        while the leg may move (ENABLED, HOMING, STOPPING); otherwise (BOOT, DISABLED, FAULT:
        the leg held) the steps before the one that ends BOOT or sends a heartbeat or a
        diagnostic, which only count and track the encoder."""
        state = self.sm.state
        if state in MOVING or state is STOPPING:
            return 0
        if state is BOOT or self._next_heartbeat is None:  # (set when BOOT ends)
            due = self._boot_ticks
        else:
            due = min(self._next_heartbeat, self._next_diagnostic)
        return max(0, due - self.tick - 1)

    def _follow_path(self) -> None:
        """ENABLED: the setpoint is the buffered path at the node's bus time; no first point
        within setpoint_timeout, a buffer run dry or a degraded stream trips SETPOINT_TIMEOUT /
        E2E_ERRORS (the stop then starts from the present setpoint and its speed)."""
        buffer = self.buffer
        now = self._enabled_bus_time((self.tick + 1) * self.dt_us)  # the end of this step
        if not buffer.received:
            if self.tick - self._enabled_tick >= self._setpoint_timeout_ticks:
                self._trip(Fault.SETPOINT_TIMEOUT)
            return
        sample = buffer.sample(now)
        if sample is None:
            self.counters["buffer_dry"] += 1
            self._trip(Fault.SETPOINT_TIMEOUT)
            return
        if len(self._bad_setpoint_ticks) > self._e2e_limit and self._stream_degraded():
            self._trip(Fault.E2E_ERRORS)
            return
        self.setpoint, self.setpoint_velocity, self.setpoint_acceleration = sample
        reach = buffer.last_time - now  # buffer.lead(now), >= 0 while the path lasts (the least is sent)
        if self._lead_min is None or reach < self._lead_min:
            self._lead_min = reach

    def _drive(self, m: float, last: float) -> float:
        """The position loop on the present setpoint, and the protections that watch it: the
        drive command."""
        sp = self.setpoint
        u = self.loop.update(sp, self.setpoint_velocity, m, self.setpoint_acceleration)
        bits = 0  # plain int: Fault arithmetic costs more than the checks
        if abs(sp - m) > self._fe_limit:
            bits |= FOLLOWING_ERROR
        if abs(self.loop.velocity) > self._v_limit:
            bits |= VELOCITY_LIMIT
        if m > self._hard_max or m < self._hard_min:
            bits |= STROKE_LIMIT
        if not self.hal.encoder_ok or abs(m - last) > self._jump:
            bits |= ENCODER
        if bits:
            self._trip(Fault(bits))
        return u

    def _stop_step(self, m: float) -> float | None:
        """STOPPING: brake the setpoint at `deceleration`, hold it `stop_settle` and until the
        leg is at standstill (at most STOP_SETTLE_MAX longer), then close the valve. The drive
        command, or None: hold."""
        if self._stop_controlled:
            if self.setpoint_velocity != 0.0:
                before = self.setpoint_velocity
                self.setpoint, self.setpoint_velocity = brake(self.setpoint, before, self._decel, self.dt)
                return self.loop.update(
                    self.setpoint, self.setpoint_velocity, m, (self.setpoint_velocity - before) / self.dt
                )
            self._settle_left -= 1
            if self._settle_left >= 0 or (
                abs(self.loop.velocity) > STANDSTILL_SPEED and self._settle_left > -self._settle_max_ticks
            ):
                return self.loop.update(self.setpoint, 0.0, m)
        elif self._settle_left > 0:
            self._settle_left -= 1
            self.loop.observe(m)
            return None
        self.loop.observe(m)
        self.sm.stopped()
        return None

    def _periodic(self) -> None:
        """Heartbeat and diagnostics when due (staggered by node id from the end of BOOT)."""
        if self._next_heartbeat is not None and self.tick >= self._next_heartbeat:
            self._next_heartbeat += self._heartbeat_ticks
            self.send_heartbeat()
        if self.tick >= self._next_diagnostic:
            self._next_diagnostic += self._diagnostic_ticks
            self.send_diagnostic()

    # -- frames the node sends --------------------------------------------------------------

    def send_status(self) -> None:
        """STATUS: state, measured extension and speed, following error, lowest fault bit."""
        state = self.sm.state
        error = (
            self.setpoint - self.measured if state is ENABLED or state is HOMING or state is STOPPING else 0.0
        )
        self.hal.send(
            self._status_frame(
                state=state,
                position=_clamp(self.measured, self._position_range),
                velocity=_clamp(self.loop.velocity, self._velocity_range),
                following_error=_clamp(error, self._error_range),
                fault=self.sm.faults,
            )
        )

    def send_heartbeat(self) -> None:
        """HEARTBEAT: state, firmware protocol version, faults, uptime."""
        self.hal.send(
            self._sender.encode(
                "heartbeat",
                self.node_id,
                state=self.sm.state,
                version=self.codec.version,
                faults=self.sm.faults,
                uptime=(self.tick * self.dt_us + 5000) // 10_000 % UPTIME_WRAP * 0.01,
            )
        )

    def send_diagnostic(self) -> None:
        """DIAGNOSTIC: refused frames by reason over the last period, the buffer's reach, the
        longest gap between SYNCs; the period's counts start again."""
        diag, now = self._diag, self.clock.now(self.tick * self.dt_us)
        lead = _ms(self.buffer.lead(now)) if now is not None and self.sm.state is ENABLED else 0
        self.hal.send(
            self.codec.encode(
                "diagnostic",
                self.node_id,
                bad_crc=min(255, diag["bad_crc"]),
                bad_counter=min(255, diag["bad_counter"]),
                implausible=min(255, diag["implausible"]),
                malformed=min(255, diag["malformed"]),
                foreign=min(255, diag["foreign"]),
                lead=min(255, lead),
                lead_min=min(255, lead if self._lead_min is None else _ms(self._lead_min)),
                sync_gap=min(255, diag["sync_gap"]),
            )
        )
        self._diag.clear()
        self._lead_min = None


def log_state_change(node_id: int, old: NodeState, new: NodeState) -> None:
    """The log line of a state change (NodeState old -> new)."""
    log.info("node %d: %s -> %s", node_id, old.name, new.name)


def log_fault(node_id: int, fresh: int, measured: float, time: float) -> None:
    """The log line of fault bits latched afresh, with the reading (m) and the node's time (s)."""
    log.warning("node %d: fault %s at %.6f m (t = %.3f s)", node_id, describe_faults(fresh), measured, time)


def _ms(us: int) -> int:
    """A time of >= 0 us in whole milliseconds, halves rounded up."""
    return (us + 500) // 1000


def _clamp(value: float, limits: tuple[float, float]) -> float:
    """`value` within (lo, hi)."""
    lo, hi = limits
    return lo if value < lo else hi if value > hi else value


class PythonEngine:
    """The nodes' logic in Python: a NodeLogic on each board, the boards stepped in turn."""

    @staticmethod
    def firmware(node_id: int, config: FirmwareConfig, *, codec: Codec, hal: Hal) -> NodeLogic:
        """A board's firmware."""
        return NodeLogic(node_id, config, codec=codec, hal=hal)

    @staticmethod
    def step(boards: Iterable[LinkNode]) -> None:
        """One control period of every board."""
        for board in boards:
            board.step()

    @classmethod
    def advance(cls, boards: Sequence[LinkNode], steps: int) -> None:
        """`steps` control periods of every board."""
        for _ in range(steps):
            cls.step(boards)

    @staticmethod
    def broadcast(
        boards: Iterable[LinkNode], msg: can.Message, kind: str, frame: Frame | None, since: int
    ) -> None:
        """A broadcast frame (`frame`: the runtime's decode of it) to every board in turn."""
        for board in boards:
            board.handle(msg, kind, frame, since)

    @staticmethod
    def deferrable_steps(boards: Iterable[LinkNode], most: int) -> int:
        """The steps every board may run late, at most `most` (0 as soon as a leg may move)."""
        for board in boards:
            most = min(most, board.deferrable_steps())
            if not most:
                break  # a leg may move: every step on time
        return most
