"""One simulated link controller: frame handler ("ISR"), 1 kHz `step()`, SYNC service, protections.

The node owns its actuator model, encoder, position loop and `NodeStateMachine`. The runtime
calls, always under its one lock:

- `handle(msg, frame=None)` for every frame addressed to this node (or broadcast); the
  handler validates with the codec (id, DLC, CRC, ranges) and `E2EReceiver` (alive counter),
  counts each drop by reason in `counters`, and too many bad frames within `e2e_window`
  trip E2E_ERRORS. A SYNC latches the held setpoint, runs the SYNC-time watchdogs and sends
  STATUS at once (before the control steps of that period run), in every state, BOOT too.
- `step()` once per control period: encoder read, state action (position loop, homing
  profile, controlled stop, or valve closed), protections, heartbeat, boot timer.

Time is counted in control steps (`tick`), so watchdogs are exact and, in lockstep,
deterministic. Setpoint interpolation (`timing.interpolation`): ``linear`` ramps from the
present setpoint to the latched one over one SYNC period (feed-forward = that slope; one SYNC
of delay, the CiA 402 interpolated-position way), ``extrapolate`` applies the latched position
at the SYNC and moves on at the frame's Velocity, ``hold`` steps to it. A SYNC without a fresh
setpoint keeps the present slope; three of them (``setpoint_timeout``) trip SETPOINT_TIMEOUT.

Protections (ENABLED and HOMING): following error, measured speed, stroke (a setpoint beyond
the soft limits, or the measured position beyond them by `overtravel`), encoder lost or
jumping, host heartbeat missing for `host_heartbeat_timeout`, setpoint timeout (ENABLED only:
no valid fresh setpoint for `setpoint_timeout`), E2E errors (more dropped E2E-protected
frames than `e2e_error_limit` within `e2e_window`). A trip latches the bit, sends EMCY and stops the leg at `deceleration` from its
measured position and speed, holds `stop_settle` and until standstill, then closes the valve
(a load-holding valve locks a hydraulic leg; a ball screw's brake engages) in FAULT. With a
lost encoder the valve closes at once (no position to control).

Parameters over PARAM_REQUEST: readable in every state, writable in DISABLED and FAULT only
(else WRONG_STATE); a value outside its bounds (`protocol.params.WRITE_BOUNDS`) or one that breaks the config
rules is OUT_OF_RANGE. The bounds keep a write from switching a protection off (a 1e6 s host
heartbeat timeout, a 1 km following-error limit): a config file may go beyond them, CAN may not.
"""

from __future__ import annotations

import logging
import random
import threading
from collections import Counter, deque

import can

from common.errors import InputError
from firmware_sim.actuator import Encoder, make_leg
from firmware_sim.config import FirmwareConfig, check_consistency, field_value
from firmware_sim.control import PositionLoop
from firmware_sim.profile import approach, brake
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
    Command,
    E2EReceiver,
    E2ESender,
    Fault,
    Param,
    ParamResult,
    ProtocolError,
)
from protocol.enums import describe_faults, name_of
from protocol.params import write_allowed

log = logging.getLogger("firmware_sim")

# parameter number -> (config section, field)
PARAMETERS: dict[Param, tuple[str, str]] = {
    Param.POSITION_GAIN: ("control", "kp"),
    Param.VELOCITY_FEED_FORWARD: ("control", "kff"),
    Param.FOLLOWING_ERROR_LIMIT: ("limits", "following_error"),
    Param.VELOCITY_LIMIT: ("limits", "velocity"),
    Param.STROKE_MIN: ("limits", "stroke_min"),
    Param.STROKE_MAX: ("limits", "stroke_max"),
    Param.DECELERATION: ("limits", "deceleration"),
    Param.HOMING_SPEED: ("limits", "homing_speed"),
    Param.HOST_HEARTBEAT_TIMEOUT: ("timing", "host_heartbeat_timeout"),
    Param.SETPOINT_TIMEOUT: ("timing", "setpoint_timeout"),
    Param.E2E_ERROR_LIMIT: ("limits", "e2e_error_limit"),
}
WRITABLE_STATES = frozenset({DISABLED, FAULT})
UPTIME_WRAP = (1 << 24) * 0.01  # s, HEARTBEAT.Uptime range
STANDSTILL_SPEED = 0.001  # m/s, a stop ends once the measured speed is below this ...
STOP_SETTLE_MAX = 0.1  # s, ... or this long after the settle time, whatever the speed


class LinkNode:
    """A link controller. Read `state`, `faults`, `true_extension` (m), `measured` (m), `counters`."""

    def __init__(self, node_id: int, config: FirmwareConfig, *, codec, send, lock=None, seed: int = 0,
                 initial_extension: float = 0.0):
        self.node_id = node_id
        self.codec = codec
        self._send = send
        self._lock = lock if lock is not None else threading.RLock()
        self.counters: Counter[str] = Counter()
        self.sm = NodeStateMachine(self._on_state_change)
        self._rng = random.Random(f"{seed}:{node_id}:faults")
        self._encoder_rng = random.Random(f"{seed}:{node_id}:encoder")
        self._drop_share = 0.0
        self._corrupt_share = 0.0
        self.frozen = False
        self._status_limits = {name: codec.limits("status", name) for name in ("position", "velocity",
                                                                               "following_error")}
        self._handlers = {"sync": self._on_sync, "setpoint": self._on_setpoint, "command": self._on_command,
                          "param_request": self._on_param, "host_heartbeat": self._on_host_heartbeat,
                          "estop": self._on_estop}
        self._protected = frozenset(k for k in self._handlers if codec.is_protected(k))
        self.config = self._boot_config = config
        self._power_on(initial_extension)

    # -- configuration ----------------------------------------------------------------------

    def _power_on(self, extension: float) -> None:
        """Fresh firmware on the given leg position: BOOT, all timers and receivers reset."""
        cfg = self.config
        self.dt = cfg.timing.control_period
        self.leg = make_leg(cfg.actuator, cfg.hydraulic, cfg.ballscrew, cfg.stroke, self.dt, extension)
        self.encoder = Encoder(cfg.encoder.resolution, cfg.encoder.noise, self._encoder_rng)
        self.measured = self.encoder.read(self.leg.position)
        self.loop = PositionLoop(cfg.control, cfg.leg_rated_velocity, self.dt, self.measured)
        self._power_on_firmware()

    def _power_on_firmware(self) -> None:
        """The MCU's own state after reset (the leg and its encoder stay where they are); parameters
        written over CAN live in RAM, so a reset restores the configured ones."""
        self.config = self._boot_config
        self.tick = 0
        self.e2e = E2EReceiver()
        self._sender = E2ESender(self.codec)
        self.u = 0.0
        self.setpoint = self.measured
        self.setpoint_velocity = 0.0
        self.setpoint_acceleration = 0.0
        self._pending = None
        self._setpoint_tick = 0
        self._host_tick = None
        self._next_heartbeat = None
        self._bad_ticks: deque[int] = deque()
        self._emcy_count = 0
        self._stop_controlled = False
        self._settle_left = 0
        self._configure()

    def _configure(self) -> None:
        """Precompute the step's constants from the config (after power-on or a parameter write)."""
        cfg, dt = self.config, self.dt
        lim, t = cfg.limits, cfg.timing
        self.loop.configure(cfg.control, cfg.leg_rated_velocity)
        self._sync_steps = round(t.sync_period / dt)
        self._sync_period = self._sync_steps * dt
        self._boot_ticks = max(1, round(t.boot_time / dt))
        self._heartbeat_ticks = max(1, round(t.heartbeat_period / dt))
        self._host_timeout_ticks = max(1, round(t.host_heartbeat_timeout / dt))
        self._setpoint_timeout_ticks = max(1, round(t.setpoint_timeout / dt))
        self._settle_ticks = round(t.stop_settle / dt)
        self._settle_max_ticks = round(STOP_SETTLE_MAX / dt)
        self._window_ticks = max(1, round(lim.e2e_window / dt))
        self._interpolation = t.interpolation
        self._fe_limit = lim.following_error
        self._v_limit = lim.velocity
        self._soft_min, self._soft_max = lim.stroke_min, lim.stroke_max
        self._hard_min, self._hard_max = lim.stroke_min - lim.overtravel, lim.stroke_max + lim.overtravel
        self._jump = lim.encoder_jump
        self._decel = lim.deceleration
        self._homing_speed = lim.homing_speed

    # -- what the host and tests read -------------------------------------------------------

    @property
    def state(self):
        """protocol.NodeState."""
        with self._lock:
            return self.sm.state

    @property
    def faults(self) -> Fault:
        """Latched fault bits."""
        with self._lock:
            return self.sm.faults

    @property
    def true_extension(self) -> float:
        """The actuator's real extension (m), ground truth for the simulation."""
        with self._lock:
            return self.leg.position

    @property
    def time(self) -> float:
        """Time since power-on (s), counted in control steps."""
        return self.tick * self.dt

    # -- fault injection --------------------------------------------------------------------

    def inject_frame_loss(self, share: float) -> None:
        """Lose this share (0..1) of the frames addressed to the node before the handler sees them."""
        with self._lock:
            self._drop_share = _share(share)

    def inject_corruption(self, share: float) -> None:
        """Corrupt this share (0..1) of received frames: a flipped payload bit on E2E-protected
        frames, a truncated DLC on the others (which only CAN's own CRC would protect)."""
        with self._lock:
            self._corrupt_share = _share(share)

    def freeze(self) -> None:
        """Hang the MCU: no frames handled or sent, no control; the valve keeps its last command."""
        with self._lock:
            self.frozen = True

    def unfreeze(self) -> None:
        """Resume a frozen MCU (its watchdogs then see the time it lost)."""
        with self._lock:
            self.frozen = False

    def inject_encoder_fault(self) -> None:
        """Lose the encoder signal (its reading freezes, the firmware sees the loss)."""
        with self._lock:
            self.encoder.ok = False

    def clear_encoder_fault(self) -> None:
        """Restore the encoder signal."""
        with self._lock:
            self.encoder.ok = True

    def reboot(self) -> None:
        """Power-cycle the MCU (watchdog reset): BOOT, faults cleared, leg where it is."""
        with self._lock:
            self.frozen = False
            self.sm.reboot()

    # -- frame handler ("ISR") --------------------------------------------------------------

    def handle(self, msg: can.Message, kind: str, frame=None) -> None:
        """Validate and act on one received frame of `kind` (the runtime routes by id);
        `frame` = the runtime's decode of a broadcast frame, None = decode here."""
        if self.frozen:
            return
        self.counters["received"] += 1
        if self._drop_share and self._rng.random() < self._drop_share:
            self.counters["injected_loss"] += 1
            return
        if self._corrupt_share and self._rng.random() < self._corrupt_share:
            msg, frame = self._corrupted(msg, kind), None
            self.counters["injected_corruption"] += 1
        if frame is None:
            try:
                frame = self.codec.decode(msg)
            except ProtocolError as exc:
                self.e2e.reject(exc)
                self._bad_frame(exc.reason, kind)
                return
        if not self.e2e.check(frame):
            self._bad_frame("alive", kind)
            return
        self.counters["rx_" + kind] += 1
        self._handlers[kind](frame)

    def _corrupted(self, msg: can.Message, kind: str) -> can.Message:
        data = bytearray(msg.data)
        if len(data) > 1 and kind in self._protected:
            bit = self._rng.randrange(8, 8 * len(data))  # a payload bit (byte 0 is the CRC)
            data[bit // 8] ^= 1 << (bit % 8)
        else:
            data = data[:-1] if data else bytearray(b"\0")
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id, data=data,
                           dlc=len(data), timestamp=msg.timestamp)

    def _bad_frame(self, reason: str, kind: str) -> None:
        """Count a dropped frame; dropped E2E-protected frames feed the E2E_ERRORS window."""
        self.counters["dropped"] += 1
        self.counters["dropped_" + reason] += 1
        if kind not in self._protected:
            return
        self._bad_ticks.append(self.tick)
        if self._e2e_errors_in_window() > self.config.limits.e2e_error_limit:
            self._trip(Fault.E2E_ERRORS)

    # -- frame kinds ------------------------------------------------------------------------

    def _on_sync(self, frame) -> None:
        """Latch the setpoint, run the SYNC watchdogs, reply with STATUS."""
        state = self.sm.state
        if state is ENABLED:
            pending = self._pending
            if pending is not None:
                self._pending = None
                self._latch(*pending)
            self._watchdogs(True)
        elif state is HOMING:
            self._pending = None
            self._watchdogs(False)
        self.send_status()

    def _latch(self, position: float, velocity: float) -> None:
        if not self._soft_min <= position <= self._soft_max:
            self._trip(Fault.STROKE_LIMIT)
            return
        mode = self._interpolation
        previous = self.setpoint_velocity
        if mode == "linear":
            self.setpoint_velocity = (position - self.setpoint) / self._sync_period
        elif mode == "extrapolate":
            self.setpoint, self.setpoint_velocity = position, velocity
        else:
            self.setpoint, self.setpoint_velocity = position, 0.0
        self.setpoint_acceleration = (self.setpoint_velocity - previous) / self._sync_period

    def _on_setpoint(self, frame) -> None:
        signals = frame.signals
        self._pending = (signals["position"], signals["velocity"])
        self._setpoint_tick = self.tick

    def _on_host_heartbeat(self, frame) -> None:
        if frame.signals["version"] != self.codec.version:
            self.counters["host_version_mismatch"] += 1
            return
        self._host_tick = self.tick

    def _on_estop(self, frame) -> None:
        self._emcy(self.sm.estop())

    def _on_command(self, frame) -> None:
        command, sequence = frame.signals["command"], frame.signals["sequence"]
        blocking = self.active_causes() if command in (Command.ENABLE, Command.CLEAR_FAULT) else NO_FAULT
        result = self.sm.command(command, blocking)
        if result is not AckResult.ACCEPTED:
            self.counters["rejected_commands"] += 1
            log.info("node %d: %s rejected in %s: %s", self.node_id, name_of(command), self.sm.state.name,
                     result.name)
        self._send(self.codec.encode("command_ack", self.node_id, command=int(command), sequence=sequence,
                                     result=result, state=self.sm.state))

    def _on_param(self, frame) -> None:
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
        self._send(self.codec.encode("param_reply", self.node_id, param=int(param), write=int(bool(write)),
                                     result=result, value=value))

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
        """Fault causes present now (they block ENABLE, and CLEAR_FAULT of the same bit)."""
        causes = NO_FAULT
        if self._host_tick is None or self.tick - self._host_tick >= self._host_timeout_ticks:
            causes |= Fault.HOST_HEARTBEAT_TIMEOUT
        if not self.encoder.ok:
            causes |= Fault.ENCODER
        if not self._hard_min <= self.measured <= self._hard_max:
            causes |= Fault.STROKE_LIMIT
        if self._e2e_errors_in_window() > self.config.limits.e2e_error_limit:
            causes |= Fault.E2E_ERRORS
        return causes

    def _e2e_errors_in_window(self) -> int:
        """Dropped protected frames within the last `e2e_window` (a sliding window)."""
        bad, oldest = self._bad_ticks, self.tick - self._window_ticks
        while bad and bad[0] <= oldest:
            bad.popleft()
        return len(bad)

    def _watchdogs(self, enabled: bool) -> None:
        """Host heartbeat timeout (ENABLED and HOMING) and setpoint timeout (ENABLED)."""
        tick = self.tick
        if self._host_tick is None or tick - self._host_tick >= self._host_timeout_ticks:
            self._trip(Fault.HOST_HEARTBEAT_TIMEOUT)
        if enabled and tick - self._setpoint_tick >= self._setpoint_timeout_ticks:
            self._trip(Fault.SETPOINT_TIMEOUT)

    def internal_error(self) -> None:
        """A firmware error (an exception in the handler): latch INTERNAL and stop, from any state."""
        self._emcy(self.sm.internal_error())

    def _trip(self, bits: Fault) -> None:
        self._emcy(self.sm.trip(bits))

    def _emcy(self, new: Fault) -> None:
        if not new:
            return
        self._emcy_count = (self._emcy_count + 1) & 0xFF
        log.warning("node %d: fault %s at %.6f m (t = %.3f s)", self.node_id, describe_faults(new), self.measured,
                    self.time)
        self._send(self.codec.encode("emcy", self.node_id, fault=new, faults=self.sm.faults, state=self.sm.state,
                                     position=self._clamp("position", self.measured), count=self._emcy_count))

    def _on_state_change(self, old, new) -> None:
        log.info("node %d: %s -> %s", self.node_id, old.name, new.name)
        if old is BOOT and new is not BOOT and self._next_heartbeat is None:
            self._next_heartbeat = self.tick  # booted, or stopped by an ESTOP / internal error while booting
        if new is BOOT:
            self._power_on_firmware()
        elif new is ENABLED and old is DISABLED:
            self.measured = self.encoder.read(self.leg.position)  # a fresh reading to hold
            self.loop.reset(self.measured)
            self.setpoint, self.setpoint_velocity, self.setpoint_acceleration = self.measured, 0.0, 0.0
            self._pending = None
            self._setpoint_tick = self.tick
        elif new is HOMING:
            self.setpoint_velocity = 0.0
            self._setpoint_tick = self.tick
        elif new is STOPPING:
            self._stop_controlled = old in MOVING and self.encoder.ok
            self.setpoint, self.setpoint_velocity = self.measured, self.loop.velocity
            self._settle_left = self._settle_ticks if old in MOVING else 0
        elif new is ENABLED and old is HOMING:
            self.setpoint_acceleration = 0.0
            self._pending = None
            self._setpoint_tick = self.tick

    # -- the 1 kHz step ---------------------------------------------------------------------

    def step(self) -> None:
        """One control period: read, control or hold, protect, heartbeat."""
        leg = self.leg
        if self.frozen:
            leg.step(self.u)
            self.tick += 1
            return
        m = self.encoder.read(leg.position)
        last, self.measured = self.measured, m
        state = self.sm.state
        if state is ENABLED or state is HOMING:
            if state is ENABLED:
                self.setpoint += self.setpoint_velocity * self.dt
            else:
                before = self.setpoint_velocity
                self.setpoint, self.setpoint_velocity, arrived = approach(
                    self.setpoint, before, 0.0, self._homing_speed, self._decel, self.dt)
                self.setpoint_acceleration = (self.setpoint_velocity - before) / self.dt
                if arrived:
                    self.sm.homing_done()
            sp = self.setpoint
            u = self.loop.update(sp, self.setpoint_velocity, m, self.setpoint_acceleration)
            self.u = u
            leg.step(u)
            bits = NO_FAULT
            e = sp - m
            if e > self._fe_limit or e < -self._fe_limit:
                bits |= Fault.FOLLOWING_ERROR
            v = self.loop.velocity
            if v > self._v_limit or v < -self._v_limit:
                bits |= Fault.VELOCITY_LIMIT
            if m > self._hard_max or m < self._hard_min:
                bits |= Fault.STROKE_LIMIT
            d = m - last
            if not self.encoder.ok or d > self._jump or d < -self._jump:
                bits |= Fault.ENCODER
            if bits:
                self._trip(bits)
            self.tick += 1
            tick = self.tick
            if (self._host_tick is None or tick - self._host_tick >= self._host_timeout_ticks
                    or (state is ENABLED and tick - self._setpoint_tick >= self._setpoint_timeout_ticks)):
                self._watchdogs(state is ENABLED)
        else:
            if state is STOPPING:
                self._stop_step(m)
            else:
                self.loop.observe(m)
                self.u = 0.0
                leg.hold()
            self.tick += 1
            if state is BOOT and self.tick >= self._boot_ticks:
                self.sm.boot_done()  # the state change starts the heartbeat
        if self._next_heartbeat is not None and self.tick >= self._next_heartbeat:
            self._next_heartbeat += self._heartbeat_ticks
            self.send_heartbeat()

    def _stop_step(self, m: float) -> None:
        """STOPPING: brake the setpoint at `deceleration`, hold it `stop_settle` and until the
        leg is at standstill (at most STOP_SETTLE_MAX longer), then close the valve."""
        if self._stop_controlled:
            if self.setpoint_velocity != 0.0:
                before = self.setpoint_velocity
                self.setpoint, self.setpoint_velocity = brake(self.setpoint, before, self._decel, self.dt)
                self.u = self.loop.update(self.setpoint, self.setpoint_velocity, m,
                                          (self.setpoint_velocity - before) / self.dt)
                self.leg.step(self.u)
                return
            self._settle_left -= 1
            if self._settle_left >= 0 or (abs(self.loop.velocity) > STANDSTILL_SPEED
                                          and self._settle_left > -self._settle_max_ticks):
                self.u = self.loop.update(self.setpoint, 0.0, m)
                self.leg.step(self.u)
                return
        elif self._settle_left > 0:
            self._settle_left -= 1
            self.loop.observe(m)
            self.u = 0.0
            self.leg.hold()
            return
        self.loop.observe(m)
        self.u = 0.0
        self.leg.hold()
        self.sm.stopped()

    # -- frames the node sends --------------------------------------------------------------

    def _clamp(self, name: str, value: float) -> float:
        lo, hi = self._status_limits[name]
        return lo if value < lo else hi if value > hi else value

    def send_status(self) -> None:
        """STATUS: state, measured extension and speed, following error, lowest fault bit."""
        state = self.sm.state
        error = self.setpoint - self.measured if state is ENABLED or state is HOMING or state is STOPPING else 0.0
        self._send(self._sender.encode(
            "status", self.node_id, state=state, position=self._clamp("position", self.measured),
            velocity=self._clamp("velocity", self.loop.velocity),
            following_error=self._clamp("following_error", error), fault=self.sm.faults))

    def send_heartbeat(self) -> None:
        """HEARTBEAT: state, firmware protocol version, faults, uptime, frames dropped."""
        self._send(self.codec.encode(
            "heartbeat", self.node_id, state=self.sm.state, version=self.codec.version, faults=self.sm.faults,
            uptime=round(self.time % UPTIME_WRAP, 2), dropped=min(255, self.counters["dropped"])))


def _share(share: float) -> float:
    share = float(share)
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must be within 0..1, got {share}")
    return share
