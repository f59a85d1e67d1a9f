"""Enumerations of the protocol (the DBC's VAL_ tables, fixed by the contract)."""

from __future__ import annotations

from enum import IntEnum, IntFlag


class NodeState(IntEnum):
    """State of a link node (STATUS.State, HEARTBEAT.State)."""

    BOOT = 0
    DISABLED = 1
    HOMING = 2
    ENABLED = 3
    STOPPING = 4
    FAULT = 5


class Command(IntEnum):
    """Command a host sends to a node (COMMAND.Command)."""

    ENABLE = 1
    DISABLE = 2
    HOME = 3
    CLEAR_FAULT = 4
    QUICK_STOP = 5
    REBOOT = 6


class Fault(IntFlag):
    """Latched fault bits of a node, a 16-bit word (HEARTBEAT.Faults, EMCY.Faults)."""

    FOLLOWING_ERROR = 0x0001
    STROKE_LIMIT = 0x0002
    VELOCITY_LIMIT = 0x0004
    HOST_HEARTBEAT_TIMEOUT = 0x0008
    SETPOINT_TIMEOUT = 0x0010
    ENCODER = 0x0020
    ESTOP = 0x0040
    E2E_ERRORS = 0x0080
    INTERNAL = 0x8000


class AckResult(IntEnum):
    """Outcome of a command (COMMAND_ACK.Result)."""

    ACCEPTED = 0
    WRONG_STATE = 1
    CAUSE_ACTIVE = 2
    UNKNOWN_COMMAND = 3


class Param(IntEnum):
    """Parameters readable and writable over PARAM_REQUEST / PARAM_REPLY (SI units)."""

    POSITION_GAIN = 1
    VELOCITY_FEED_FORWARD = 2
    FOLLOWING_ERROR_LIMIT = 3
    VELOCITY_LIMIT = 4
    STROKE_MIN = 5
    STROKE_MAX = 6
    DECELERATION = 7
    HOMING_SPEED = 8
    HOST_HEARTBEAT_TIMEOUT = 9
    SETPOINT_TIMEOUT = 10
    E2E_ERROR_LIMIT = 11


class ParamResult(IntEnum):
    """Outcome of a parameter access (PARAM_REPLY.Result)."""

    OK = 0
    UNKNOWN_PARAM = 1
    READ_ONLY = 2
    OUT_OF_RANGE = 3
    WRONG_STATE = 4


class EStopReason(IntEnum):
    """Why the host broadcast an emergency stop (ESTOP.Reason)."""

    UNSPECIFIED = 0
    OPERATOR = 1
    HOST_FAULT = 2
    WORKSPACE = 3
    NODE_LOST = 4


def fault_code(faults: int) -> int:
    """STATUS.Fault code of a fault word: 0 none, else 1 + index of the lowest set bit (bit 15 -> 15)."""
    word = int(faults) & 0xFFFF
    if not word:
        return 0
    index = (word & -word).bit_length() - 1
    return min(index + 1, 15)


def fault_from_code(code: int) -> Fault:
    """The single Fault bit a STATUS.Fault code names (0 -> no fault; 9..14 are reserved bits 8..13)."""
    if code == 0:
        return Fault(0)
    return Fault(0x8000 if code == 15 else 1 << (code - 1))


def name_of(value: object) -> str:
    """An enum member's name, the value itself as text for a number the table does not know,
    or "?" for None (not known yet)."""
    if value is None:
        return "?"
    name = getattr(value, "name", None)
    return name if isinstance(name, str) and name else str(value)


def flag_name(flag: Fault) -> str:
    """A Fault's name, or its value for a combination of bits that has none."""
    return flag.name or str(flag.value)


def describe_faults(faults: int) -> str:
    """Fault bits as names, 'FOLLOWING_ERROR|SETPOINT_TIMEOUT', or 'none'."""
    names = [flag_name(flag) for flag in Fault if flag & Fault(int(faults))]
    return "|".join(names) if names else "none"
