"""The node state machine over the bus: every transition of SPEC.md and every illegal command."""

import pytest

from firmware_sim.benchhost import in_process
from protocol import AckResult, Command, Fault, NodeState

S = NodeState
ACC = AckResult.ACCEPTED

# What each command does in each state: the state right after it, "-" = rejected WRONG_STATE,
# "!" = rejected CAUSE_ACTIVE (state unchanged). Columns: the Command members in order. FAULT
# is reached by an emergency stop, so REBOOT finds ESTOP latched: refused until CLEAR_FAULT.
TABLE = """
            ENABLE    DISABLE   HOME      CLEAR     QUICK     REBOOT
BOOT        -         -         -         -         -         BOOT
DISABLED    ENABLED   -         -         -         STOPPING  BOOT
ENABLED     -         STOPPING  HOMING    -         STOPPING  -
HOMING      -         STOPPING  -         -         STOPPING  -
STOPPING    -         -         -         -         STOPPING  -
FAULT       -         -         -         DISABLED  FAULT     !
"""
REFUSED = {"-": AckResult.WRONG_STATE, "!": AckResult.CAUSE_ACTIVE}


def _expected():
    rows = [line.split() for line in TABLE.strip().splitlines()[1:]]
    return {
        S[row[0]]: {
            command: (REFUSED[cell], S[row[0]]) if cell in REFUSED else (ACC, S[cell])
            for command, cell in zip(Command, row[1:])
        }
        for row in rows
    }


EXPECTED = _expected()


def reach(runtime, host, state):
    """Put node 1 in `state` (setpoints keep flowing so no watchdog trips meanwhile)."""
    if state is S.BOOT:
        return
    host.bring_up(enable=state is not S.DISABLED)
    if state is S.HOMING:
        assert host.command(1, Command.HOME).signals["result"] is ACC
    elif state is S.STOPPING:
        assert host.command(1, Command.DISABLE).signals["result"] is ACC
    elif state is S.FAULT:
        host.send("estop", None, reason=1)
        for _ in range(10):
            host.cycle(positions=0.05)
    assert runtime.nodes[1].state is state


@pytest.mark.parametrize("state", list(EXPECTED))
def test_every_command_in_every_state(state):
    for command, (result, after) in EXPECTED[state].items():
        with in_process((1,), initial_extensions=[0.05]) as (runtime, host):
            reach(runtime, host, state)
            ack = host.command(1, command)
            assert (ack.signals["result"], ack.signals["state"]) == (result, after), (state, command)
            assert ack.signals["command"] is command
            assert runtime.nodes[1].sm.rejected == (result is not ACC)
            assert runtime.nodes[1].counters["rejected_commands"] == (result is not ACC)


def test_boot_ends_with_first_heartbeat_after_boot_time():
    with in_process((1,)) as (_runtime, host):
        for k in range(12):  # noqa: B007 (k is the SYNC count at the break)
            status = host.cycle()[1]
            if status.signals["state"] is S.DISABLED:
                break
        assert k == 10  # 50 ms boot = 10 SYNC periods
        beats = host.frames["heartbeat"]
        host.drain(0.05)
        beats = host.frames["heartbeat"]
        assert beats and beats[0].signals["state"] is S.DISABLED and beats[0].signals["uptime"] == 0.05


def test_stops_end_in_disabled_or_fault_and_the_leg_is_held():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        for k in range(40):  # move at 30 mm/s
            host.cycle(positions=0.03 * 0.005 * k)
        assert host.command(1, Command.DISABLE).signals["state"] is S.STOPPING
        for _ in range(10):
            host.cycle(positions=0.0)
        assert runtime.nodes[1].state is S.DISABLED
        held = runtime.nodes[1].true_extension
        for _ in range(20):
            host.cycle(positions=0.0)
        assert runtime.nodes[1].true_extension == held
        assert host.command(1, Command.ENABLE).signals["result"] is ACC
        host.send("estop", None, reason=1)
        for _ in range(5):
            host.cycle(positions=held)
        assert runtime.nodes[1].state is S.FAULT and runtime.nodes[1].faults == Fault.ESTOP


def test_enable_holds_the_measured_position_without_a_jump():
    with in_process((1,), initial_extensions=[0.0421]) as (runtime, host):
        host.bring_up()
        for _ in range(40):
            status = host.cycle(positions=0.0421)[1]
        assert abs(runtime.nodes[1].true_extension - 0.0421) < 3e-6
        assert abs(status.signals["following_error"]) <= 1e-5


def test_homing_reaches_zero_then_enabled():
    with in_process((1,), initial_extensions=[0.01]) as (runtime, host):
        host.bring_up()
        host.command(1, Command.HOME)
        states = []
        for _ in range(200):  # no setpoints while homing; 0 once ENABLED again
            status = host.cycle(positions=0.0 if states and states[-1] is S.ENABLED else None)[1]
            states.append(status.signals["state"])
        assert S.HOMING in states and states[-1] is S.ENABLED
        assert abs(runtime.nodes[1].true_extension) < 5e-6
        assert abs(runtime.nodes[1].setpoint) < 1e-12


@pytest.mark.parametrize("state", [S.BOOT, S.DISABLED, S.ENABLED, S.HOMING, S.STOPPING, S.FAULT])
def test_estop_from_every_state_ends_in_fault_with_estop(state):
    with in_process((1,), initial_extensions=[0.05]) as (runtime, host):
        reach(runtime, host, state)
        host.send("estop", None, reason=1)
        host.cycle(positions=0.05)
        assert runtime.nodes[1].faults & Fault.ESTOP
        for _ in range(10):
            host.cycle(positions=0.05)
        assert runtime.nodes[1].state is S.FAULT


def test_quick_stop_keeps_a_latched_fault():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        host.send("estop", None, reason=1)
        assert host.command(1, Command.QUICK_STOP).signals["result"] is ACC
        for _ in range(10):
            host.cycle(positions=0.0)
        assert runtime.nodes[1].state is S.FAULT and runtime.nodes[1].faults == Fault.ESTOP


def test_enable_and_clear_are_refused_while_the_cause_is_active():
    with in_process((1,)) as (runtime, host):
        for _ in range(12):
            host.cycle(heartbeat=False)
        ack = host.command(1, Command.ENABLE)
        assert ack.signals["result"] is AckResult.CAUSE_ACTIVE and ack.signals["state"] is S.DISABLED
        host.host_heartbeat()
        assert host.command(1, Command.ENABLE).signals["result"] is ACC
        for _ in range(70):  # no more heartbeats: 300 ms -> HOST_HEARTBEAT_TIMEOUT
            host.cycle(positions=0.0, heartbeat=False)
        assert runtime.nodes[1].state is S.FAULT
        assert host.command(1, Command.CLEAR_FAULT).signals["result"] is AckResult.CAUSE_ACTIVE
        host.host_heartbeat()
        assert host.command(1, Command.CLEAR_FAULT).signals["result"] is ACC
        assert runtime.nodes[1].state is S.DISABLED and runtime.nodes[1].faults == Fault(0)


def test_reboot_in_fault_is_refused_only_while_an_estop_is_latched():
    with in_process((1,)) as (runtime, host):
        host.bring_up()
        for _ in range(50):  # ENABLED but no setpoint: SETPOINT_TIMEOUT after 0.2 s
            host.cycle()
        assert runtime.nodes[1].state is S.FAULT and runtime.nodes[1].faults == Fault.SETPOINT_TIMEOUT
        host.send("estop", None, reason=1)
        host.cycle()
        ack = host.command(1, Command.REBOOT)
        assert ack.signals["result"] is AckResult.CAUSE_ACTIVE and ack.signals["causes"] == Fault.ESTOP
        assert host.command(1, Command.CLEAR_FAULT).signals["result"] is ACC
        assert host.command(1, Command.REBOOT).signals["result"] is ACC
        assert runtime.nodes[1].state is S.BOOT
