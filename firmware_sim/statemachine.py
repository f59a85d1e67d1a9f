"""A link node's state machine, exactly the contract's (protocol/SPEC.md), and nothing else.

States (protocol.NodeState): BOOT, DISABLED, HOMING, ENABLED, STOPPING, FAULT.

| event                     | from                       | to                               |
|---------------------------|----------------------------|----------------------------------|
| power-on                  | any                        | BOOT (faults cleared)            |
| REBOOT                    | BOOT, DISABLED, FAULT      | BOOT (faults cleared); refused while a leg may move and while ESTOP is latched |
| boot time elapsed         | BOOT                       | DISABLED (first heartbeat)       |
| ENABLE                    | DISABLED                   | ENABLED (hold = measured)        |
| HOME                      | ENABLED                    | HOMING -> ENABLED at extension 0 |
| DISABLE                   | ENABLED, HOMING            | STOPPING -> DISABLED             |
| QUICK_STOP                | DISABLED, ENABLED, HOMING  | STOPPING -> DISABLED             |
| QUICK_STOP                | STOPPING, FAULT            | unchanged (accepted; a stop to FAULT stays one) |
| broadcast ESTOP           | any                        | STOPPING -> FAULT, ESTOP latched (in FAULT: stays, bit added) |
| protection trips          | ENABLED, HOMING            | STOPPING -> FAULT, bit latched   |
| firmware error (INTERNAL) | any                        | STOPPING -> FAULT, INTERNAL latched |
| CLEAR_FAULT               | FAULT                      | DISABLED if no latched cause is still active |

Every other (command, state) pair is rejected with WRONG_STATE; ENABLE with a blocking cause
(no host heartbeat or SYNC, encoder lost, leg beyond its stroke), CLEAR_FAULT with an active
cause and REBOOT with ESTOP latched are rejected with CAUSE_ACTIVE, and `blocking` says which
causes. The host-heartbeat watchdog runs in ENABLED and HOMING, the setpoint
watchdog in ENABLED only. QUICK_STOP in FAULT is accepted and the node stays in FAULT (it
must not turn a fault into DISABLED without CLEAR_FAULT's cause check), and a stop already
heading for FAULT keeps heading there.

The machine holds no physics; the node calls the event methods and acts on `state`.
"""

from __future__ import annotations

from collections.abc import Callable

from protocol import AckResult, Command, Fault, NodeState

BOOT, DISABLED, HOMING, ENABLED, STOPPING, FAULT = (
    NodeState.BOOT,
    NodeState.DISABLED,
    NodeState.HOMING,
    NodeState.ENABLED,
    NodeState.STOPPING,
    NodeState.FAULT,
)
NO_FAULT = Fault(0)

# the states in which each command is valid
ALLOWED: dict[Command, frozenset] = {
    Command.ENABLE: frozenset({DISABLED}),
    Command.DISABLE: frozenset({ENABLED, HOMING}),
    Command.HOME: frozenset({ENABLED}),
    Command.CLEAR_FAULT: frozenset({FAULT}),
    Command.QUICK_STOP: frozenset({DISABLED, ENABLED, HOMING, STOPPING, FAULT}),
    Command.REBOOT: frozenset({BOOT, DISABLED, FAULT}),
}
MOVING = frozenset({ENABLED, HOMING})


class NodeStateMachine:
    """`state`, latched `faults`, `stop_target` (DISABLED or FAULT while STOPPING), counters.

    `on_change(old, new)` is called on every state change (the node logs and acts on it).
    """

    def __init__(self, on_change: Callable[[NodeState, NodeState], None] | None = None):
        self.state = BOOT
        self.faults = NO_FAULT
        self.stop_target = DISABLED
        self.rejected = 0
        self.blocking = NO_FAULT  # the causes that blocked the last command (CAUSE_ACTIVE)
        self._on_change = on_change

    def _go(self, new: NodeState) -> None:
        old, self.state = self.state, new
        if old != new and self._on_change is not None:
            self._on_change(old, new)

    def command(self, command: Command, blocking: Fault = NO_FAULT) -> AckResult:
        """Apply a host command; `blocking` = fault causes still active now. Returns the ack result."""
        self.blocking = NO_FAULT
        if command not in ALLOWED:
            self.rejected += 1
            return AckResult.UNKNOWN_COMMAND
        state = self.state
        if state not in ALLOWED[command]:
            self.rejected += 1
            return AckResult.WRONG_STATE
        if command == Command.ENABLE:
            if blocking:
                return self._blocked(blocking)
            self._go(ENABLED)
        elif command == Command.CLEAR_FAULT:
            if blocking & self.faults:
                return self._blocked(blocking & self.faults)
            self.faults = NO_FAULT
            self._go(DISABLED)
        elif command == Command.HOME:
            self._go(HOMING)
        elif command == Command.REBOOT:
            if self.faults & Fault.ESTOP:
                return self._blocked(Fault.ESTOP)
            self.reboot()
        elif state in (DISABLED, ENABLED, HOMING):  # DISABLE or QUICK_STOP
            self.stop_target = DISABLED
            self._go(STOPPING)
        return AckResult.ACCEPTED

    def _blocked(self, causes: Fault) -> AckResult:
        self.rejected += 1
        self.blocking = causes
        return AckResult.CAUSE_ACTIVE

    def boot_done(self) -> None:
        """BOOT -> DISABLED after the boot time."""
        if self.state == BOOT:
            self._go(DISABLED)

    def homing_done(self) -> None:
        """HOMING -> ENABLED at extension 0."""
        if self.state == HOMING:
            self._go(ENABLED)

    def trip(self, bits: Fault) -> Fault:
        """A protection tripped: latch `bits` and stop to FAULT (only while moving). Returns new bits."""
        if self.state not in MOVING:
            return NO_FAULT
        return self._latch(bits)

    def estop(self) -> Fault:
        """Broadcast emergency stop, any state: latch ESTOP, stop to FAULT. Returns new bits."""
        return self._latch(Fault.ESTOP)

    def internal_error(self) -> Fault:
        """A firmware error, any state: latch INTERNAL, stop to FAULT. Returns new bits."""
        return self._latch(Fault.INTERNAL)

    def _latch(self, bits: Fault) -> Fault:
        new = bits & ~self.faults
        self.faults |= bits
        if self.state != FAULT:  # in FAULT the leg is at rest already: a stop of no length
            self.stop_target = FAULT
            self._go(STOPPING)
        return new

    def stopped(self) -> None:
        """STOPPING finished (leg at rest): DISABLED or FAULT."""
        if self.state == STOPPING:
            self._go(self.stop_target)

    def reboot(self) -> None:
        """Power cycle: BOOT, faults cleared."""
        old = self.state
        self.faults = NO_FAULT
        self.stop_target = DISABLED
        self.state = BOOT
        if self._on_change is not None:
            self._on_change(old, BOOT)
