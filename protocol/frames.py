"""The protocol's facts, in one place: node ids, the frame table (every frame kind with its
id, length, sender, period and signal layout), which way each kind goes, and the periods the
timing is built on. `python -m protocol.dbcgen` writes stewart.dbc from this table; the codec
reads the DBC; everything else imports its facts from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypedDict

from protocol.enums import (
    AckResult,
    Command,
    EStopReason,
    Fault,
    NodeState,
    Param,
    ParamResult,
    flag_name,
)

PROTOCOL_VERSION = 2
NODE_IDS = (1, 2, 3, 4, 5, 6)
HOST = "HOST"
LINKS = tuple(f"LINK{n}" for n in NODE_IDS)


@dataclass(frozen=True)
class Sig:
    """One signal: bit layout (little-endian start bit, length), scaling to SI, range, unit."""

    name: str
    start: int
    length: int
    signed: bool = False
    scale: float = 1.0
    minimum: float | None = None
    maximum: float | None = None
    unit: str = ""
    comment: str = ""
    table: str | None = None
    is_float: bool = False

    def limits(self) -> tuple[float, float]:
        """Declared (min, max): the given ones or the full raw range times the scale."""
        if self.minimum is not None and self.maximum is not None:
            return self.minimum, self.maximum
        if self.signed:
            lo, hi = -(1 << (self.length - 1)), (1 << (self.length - 1)) - 1
        else:
            lo, hi = 0, (1 << self.length) - 1
        return lo * self.scale, hi * self.scale


@dataclass(frozen=True)
class Kind:
    """A frame kind: base id (+ node id for per-node kinds), DLC, sender, period, signals."""

    name: str
    base_id: int
    dlc: int
    per_node: bool
    from_host: bool
    cycle_ms: int
    comment: str
    signals: tuple[Sig, ...]


CRC = Sig(
    "CRC",
    0,
    8,
    comment="E2E CRC-8 SAE J1850 over the data id (frame id, 2 bytes little-endian) and the "
    "frame's other bytes",
)
ALIVE = Sig(
    "Alive", 8, 4, minimum=0, maximum=14, comment="E2E alive counter, 0..14 then 0 again, +1 per frame sent"
)


class StateSignal(TypedDict):
    """What every node-state signal is: Sig("State", start, 4, **STATE)."""

    minimum: float
    maximum: float
    comment: str
    table: str


class TimeSignal(TypedDict):
    """What every bus-time signal shares: Sig(name, start, 12, **TIME, comment=...)."""

    minimum: float
    maximum: float
    unit: str


STATE: StateSignal = {"minimum": 0, "maximum": 5, "comment": "Node state", "table": "NodeState"}
#: Bus time on the wire: milliseconds modulo 4096 (a receiver takes the value nearest its own clock).
TIME_WRAP = 4.096  # s
TIME: TimeSignal = {"minimum": 0, "maximum": 4095, "unit": "ms"}


def wire_time(t: float) -> int:
    """A bus time (s) as frames carry it: whole milliseconds modulo 4096."""
    return round(t * 1000.0) % 4096


KINDS: tuple[Kind, ...] = (
    Kind(
        "ESTOP",
        0x000,
        2,
        False,
        True,
        0,
        "Emergency stop, broadcast, highest priority: every node stops its leg and latches ESTOP; repeated "
        "by the host until every node reports it",
        (
            CRC,
            ALIVE,
            Sig("Reason", 12, 4, minimum=0, maximum=4, comment="Why the host stopped", table="EStopReason"),
        ),
    ),
    Kind(
        "SYNC",
        0x080,
        3,
        False,
        True,
        5,
        "Control tick, 200 Hz: carries the bus time, which disciplines each node's clock; each node replies "
        "with STATUS",
        (CRC, ALIVE, Sig("Time", 12, 12, **TIME, comment="Bus time when the SYNC was due, ms modulo 4096")),
    ),
    Kind(
        "EMCY",
        0x080,
        8,
        True,
        False,
        0,
        "Emergency: sent once when a node latches a fault",
        (
            CRC,
            ALIVE,
            Sig("State", 12, 4, **STATE),
            Sig("Fault", 16, 16, comment="Fault bits latched by this event", table="Fault"),
            Sig("Faults", 32, 16, comment="All latched fault bits after this event", table="Fault"),
            Sig(
                "Position",
                48,
                16,
                True,
                2e-5,
                -0.65536,
                0.65534,
                "m",
                "Measured actuator extension when the fault tripped",
            ),
        ),
    ),
    Kind(
        "SETPOINT",
        0x100,
        8,
        True,
        True,
        5,
        "A time-stamped point of the leg's path: buffered by the node and interpolated on its own clock; "
        "a point not later than the last one buffered replaces it and everything after it",
        (
            CRC,
            ALIVE,
            Sig("Time", 12, 12, **TIME, comment="Bus time at which the point applies, ms modulo 4096"),
            Sig("Position", 24, 24, True, 1e-7, -0.8, 0.8, "m", "Commanded actuator extension"),
            Sig(
                "Velocity", 48, 16, True, 1e-5, -0.32, 0.32, "m/s", "Commanded actuator velocity at that time"
            ),
        ),
    ),
    Kind(
        "STATUS",
        0x180,
        8,
        True,
        False,
        5,
        "Leg status, the reply of a node to each SYNC (within 2.5 ms)",
        (
            CRC,
            ALIVE,
            Sig("State", 12, 4, **STATE),
            Sig("Position", 16, 20, True, 1e-6, -0.524288, 0.524287, "m", "Measured actuator extension"),
            Sig(
                "Velocity",
                36,
                14,
                True,
                5e-5,
                -0.4096,
                0.40955,
                "m/s",
                "Measured actuator velocity, saturated at the range",
            ),
            Sig(
                "FollowingError",
                50,
                10,
                True,
                1e-5,
                -0.00512,
                0.00511,
                "m",
                "Present setpoint minus measured extension, saturated at the range",
            ),
            Sig(
                "Fault",
                60,
                4,
                comment="Lowest latched fault bit: 0 none, 1..8 bits 0..7, 15 INTERNAL",
                table="FaultCode",
            ),
        ),
    ),
    Kind(
        "COMMAND",
        0x200,
        3,
        True,
        True,
        0,
        "Command to one node; always answered by COMMAND_ACK",
        (
            CRC,
            ALIVE,
            Sig(
                "Command",
                12,
                4,
                comment="What to do (a value the node does not know is answered UNKNOWN_COMMAND)",
                table="Command",
            ),
            Sig("Sequence", 16, 8, comment="Host sequence number, echoed in COMMAND_ACK"),
        ),
    ),
    Kind(
        "COMMAND_ACK",
        0x280,
        7,
        True,
        False,
        0,
        "Acknowledgement of a COMMAND: accepted or rejected and why",
        (
            CRC,
            ALIVE,
            Sig("Result", 12, 4, minimum=0, maximum=3, comment="Accepted or why rejected", table="AckResult"),
            Sig("Command", 16, 8, comment="The command received", table="Command"),
            Sig("Sequence", 24, 8, comment="Sequence number of the command"),
            Sig(
                "State",
                32,
                4,
                minimum=0,
                maximum=5,
                comment="Node state after the command",
                table="NodeState",
            ),
            Sig(
                "Causes",
                40,
                16,
                comment="With CAUSE_ACTIVE: the fault causes that blocked the command",
                table="Fault",
            ),
        ),
    ),
    Kind(
        "DIAGNOSTIC",
        0x480,
        8,
        True,
        False,
        500,
        "A node's link diagnostics over the last period: frames refused by reason (counts saturate at 255), "
        "how far ahead its setpoint buffer reaches, the longest gap between SYNCs",
        (
            Sig("BadCrc", 0, 8, comment="Frames refused for a wrong E2E CRC"),
            Sig("BadCounter", 8, 8, comment="Frames refused for a repeated or stale alive counter"),
            Sig(
                "Implausible",
                16,
                8,
                comment="Setpoints refused: a jump beyond the leg's limits, too late or too "
                "far ahead, or no time base",
            ),
            Sig("Malformed", 24, 8, comment="Frames refused for a wrong length or a value out of range"),
            Sig("Foreign", 32, 8, comment="Frames seen on identifiers the protocol does not use"),
            Sig(
                "Lead",
                40,
                8,
                unit="ms",
                comment="Setpoint buffer: time from now to the last point, saturates",
            ),
            Sig("LeadMin", 48, 8, unit="ms", comment="The smallest Lead over the period (ENABLED only)"),
            Sig(
                "SyncGap",
                56,
                8,
                unit="ms",
                comment="The longest time between two SYNCs over the period, saturates",
            ),
        ),
    ),
    Kind(
        "PARAM_REPLY",
        0x580,
        8,
        True,
        False,
        0,
        "Reply to PARAM_REQUEST: the parameter value after the access",
        (
            CRC,
            ALIVE,
            Sig("Write", 12, 1, comment="1 if the request was a write"),
            Sig("Param", 16, 8, comment="Parameter number", table="Param"),
            Sig("Result", 24, 4, minimum=0, maximum=4, comment="Outcome of the access", table="ParamResult"),
            Sig(
                "Value",
                32,
                32,
                minimum=-1e6,
                maximum=1e6,
                comment="Parameter value in SI units (m, m/s, m/s2, s, 1/s or a count)",
                is_float=True,
            ),
        ),
    ),
    Kind(
        "PARAM_REQUEST",
        0x600,
        8,
        True,
        True,
        0,
        "Parameter read (Write=0) or write (Write=1) request to one node",
        (
            CRC,
            ALIVE,
            Sig("Write", 12, 1, comment="0 read, 1 write Value"),
            Sig("Param", 16, 8, comment="Parameter number", table="Param"),
            Sig(
                "Value",
                32,
                32,
                minimum=-1e6,
                maximum=1e6,
                comment="Value to write in SI units, ignored on a read",
                is_float=True,
            ),
        ),
    ),
    Kind(
        "HOST_HEARTBEAT",
        0x700,
        3,
        False,
        True,
        100,
        "Host heartbeat, 100 ms; a node that misses it for 300 ms faults",
        (CRC, ALIVE, Sig("Version", 16, 8, comment="Protocol version of the host")),
    ),
    Kind(
        "HEARTBEAT",
        0x700,
        8,
        True,
        False,
        100,
        "Node heartbeat, 100 ms, staggered by node; the first one ends BOOT",
        (
            CRC,
            ALIVE,
            Sig("State", 12, 4, **STATE),
            Sig("Version", 16, 8, comment="Protocol version of the node firmware"),
            Sig("Faults", 24, 16, comment="All latched fault bits", table="Fault"),
            Sig("Uptime", 40, 24, scale=0.01, unit="s", comment="Time since power-on, wraps after 46.6 h"),
        ),
    ),
)

TABLES: dict[str, dict[int, str]] = {
    "NodeState": {m.value: m.name for m in NodeState},
    "Command": {m.value: m.name for m in Command},
    "Fault": {m.value: flag_name(m) for m in Fault},
    "FaultCode": {0: "NONE", **{i + 1: flag_name(Fault(1 << i)) for i in range(8)}, 15: "INTERNAL"},
    "AckResult": {m.value: m.name for m in AckResult},
    "Param": {m.value: m.name for m in Param},
    "ParamResult": {m.value: m.name for m in ParamResult},
    "EStopReason": {m.value: m.name for m in EStopReason},
}


def kind(name: str) -> Kind:
    """The table row of a frame kind by its codec name ("setpoint") or DBC name ("SETPOINT")."""
    for row in KINDS:
        if row.name.lower() == name.lower():
            return row
    raise KeyError(name)


#: Kinds the host sends to one node, kinds it broadcasts to all, kinds a node sends.
HOST_TO_NODE = tuple(k.name.lower() for k in KINDS if k.from_host and k.per_node)
BROADCAST = tuple(k.name.lower() for k in KINDS if k.from_host and not k.per_node)
NODE_TO_HOST = tuple(k.name.lower() for k in KINDS if not k.from_host)
#: The control period: the SYNC frame's cycle (s), and the host heartbeat's (s).
SYNC_PERIOD = kind("sync").cycle_ms / 1000.0
SYNC_RATE = 1.0 / SYNC_PERIOD  # Hz
HOST_HEARTBEAT_PERIOD = kind("host_heartbeat").cycle_ms / 1000.0
