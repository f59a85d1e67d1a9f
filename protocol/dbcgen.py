"""Writes protocol/stewart.dbc from the frame table below: `python -m protocol.dbcgen [PATH]`.

The DBC is the contract; this module only avoids typing the six per-node copies of each frame
by hand. A test checks the committed stewart.dbc equals what this module writes.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from protocol.enums import (
    AckResult,
    Command,
    EStopReason,
    Fault,
    NodeState,
    Param,
    ParamResult,
)

PROTOCOL_VERSION = 1
NODES = tuple(range(1, 7))
HOST = "HOST"
LINKS = tuple(f"LINK{n}" for n in NODES)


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


CRC = Sig("CRC", 0, 8, comment="E2E CRC-8 SAE J1850 over the data id (frame id, 2 bytes little-endian) and bytes 1..7")
ALIVE = Sig("Alive", 8, 4, minimum=0, maximum=14,
            comment="E2E alive counter, 0..14 then 0 again, +1 per frame sent")
STATE = dict(minimum=0, maximum=5, comment="Node state", table="NodeState")

KINDS: tuple[Kind, ...] = (
    Kind("ESTOP", 0x000, 1, False, True, 0,
         "Emergency stop, broadcast, highest priority: every node stops its leg and latches ESTOP",
         (Sig("Reason", 0, 8, maximum=4, minimum=0, comment="Why the host stopped", table="EStopReason"),)),
    Kind("SYNC", 0x080, 2, False, True, 5,
         "Control tick, 200 Hz: each node applies the setpoint it holds and replies with STATUS",
         (Sig("Tick", 0, 16, comment="SYNC counter, +1 per tick, wraps at 65536"),)),
    Kind("EMCY", 0x080, 8, True, False, 0,
         "Emergency: sent once when a node latches a fault",
         (Sig("Fault", 0, 16, comment="Fault bits latched by this event", table="Fault"),
          Sig("Faults", 16, 16, comment="All latched fault bits after this event", table="Fault"),
          Sig("State", 32, 4, **STATE),
          Sig("Position", 36, 20, True, 1e-6, -0.524288, 0.524287, "m",
              "Measured actuator extension when the fault tripped"),
          Sig("Count", 56, 8, comment="EMCY counter of this node, +1 per EMCY, wraps at 256"))),
    Kind("SETPOINT", 0x100, 8, True, True, 5,
         "Leg setpoint, sent by the host before each SYNC, applied at the SYNC",
         (CRC, ALIVE,
          Sig("Position", 16, 24, True, 1e-7, -0.8, 0.8, "m", "Commanded actuator extension"),
          Sig("Velocity", 40, 24, True, 1e-6, -1.0, 1.0, "m/s", "Velocity feed-forward"))),
    Kind("STATUS", 0x180, 8, True, False, 5,
         "Leg status, the reply of a node to each SYNC (within 1 ms)",
         (CRC, ALIVE,
          Sig("State", 12, 4, **STATE),
          Sig("Position", 16, 20, True, 1e-6, -0.524288, 0.524287, "m", "Measured actuator extension"),
          Sig("Velocity", 36, 14, True, 5e-5, -0.4096, 0.40955, "m/s",
              "Measured actuator velocity, saturated at the range"),
          Sig("FollowingError", 50, 10, True, 1e-5, -0.00512, 0.00511, "m",
              "Held setpoint minus measured extension, saturated at the range"),
          Sig("Fault", 60, 4, comment="Lowest latched fault bit: 0 none, 1..8 bits 0..7, 15 INTERNAL",
              table="FaultCode"))),
    Kind("COMMAND", 0x200, 2, True, True, 0,
         "Command to one node; always answered by COMMAND_ACK",
         (Sig("Command", 0, 8, minimum=1, maximum=6, comment="What to do", table="Command"),
          Sig("Sequence", 8, 8, comment="Host sequence number, echoed in COMMAND_ACK"))),
    Kind("COMMAND_ACK", 0x280, 3, True, False, 0,
         "Acknowledgement of a COMMAND: accepted or rejected and why",
         (Sig("Command", 0, 8, comment="The command received (any value, unknown ones are rejected)",
              table="Command"),
          Sig("Sequence", 8, 8, comment="Sequence number of the command"),
          Sig("Result", 16, 4, minimum=0, maximum=3, comment="Accepted or why rejected", table="AckResult"),
          Sig("State", 20, 4, minimum=0, maximum=5, comment="Node state after the command", table="NodeState"))),
    Kind("PARAM_REPLY", 0x580, 8, True, False, 0,
         "Reply to PARAM_REQUEST: the parameter value after the access",
         (Sig("Param", 0, 8, comment="Parameter number", table="Param"),
          Sig("Write", 8, 1, comment="1 if the request was a write"),
          Sig("Result", 12, 4, minimum=0, maximum=4, comment="Outcome of the access", table="ParamResult"),
          Sig("Value", 32, 32, minimum=-1e6, maximum=1e6,
              comment="Parameter value in SI units (m, m/s, m/s2, s, 1/s or a count)", is_float=True))),
    Kind("PARAM_REQUEST", 0x600, 8, True, True, 0,
         "Parameter read (Write=0) or write (Write=1) request to one node",
         (Sig("Param", 0, 8, comment="Parameter number", table="Param"),
          Sig("Write", 8, 1, comment="0 read, 1 write Value"),
          Sig("Value", 32, 32, minimum=-1e6, maximum=1e6,
              comment="Value to write in SI units, ignored on a read", is_float=True))),
    Kind("HOST_HEARTBEAT", 0x700, 2, False, True, 100,
         "Host heartbeat, 100 ms; a node that misses it for 300 ms faults",
         (Sig("Version", 0, 8, comment="Protocol version of the host"),
          Sig("Counter", 8, 8, comment="+1 per heartbeat, wraps at 256"))),
    Kind("HEARTBEAT", 0x700, 8, True, False, 100,
         "Node heartbeat, 100 ms; the first one ends BOOT",
         (Sig("State", 0, 4, **STATE),
          Sig("Version", 8, 8, comment="Protocol version of the node firmware"),
          Sig("Faults", 16, 16, comment="All latched fault bits", table="Fault"),
          Sig("Uptime", 32, 24, scale=0.01, unit="s", comment="Time since power-on, wraps after 46.6 h"),
          Sig("Dropped", 56, 8, comment="Frames dropped by the node (DLC, CRC, counter, range), saturates at 255"))),
)

TABLES: dict[str, dict[int, str]] = {
    "NodeState": {m.value: m.name for m in NodeState},
    "Command": {m.value: m.name for m in Command},
    "Fault": {m.value: m.name for m in Fault},
    "FaultCode": {0: "NONE", **{i + 1: Fault(1 << i).name for i in range(8)}, 15: "INTERNAL"},
    "AckResult": {m.value: m.name for m in AckResult},
    "Param": {m.value: m.name for m in Param},
    "ParamResult": {m.value: m.name for m in ParamResult},
    "EStopReason": {m.value: m.name for m in EStopReason},
}

NODE_COMMENTS = {HOST: "Host computer: kinematics, vision, SYNC master", **{
    link: f"Link microcontroller of leg {n}, node id {n}" for n, link in zip(NODES, LINKS)}}


def _num(x: float) -> str:
    """A number as the DBC writes it (shortest repr, no trailing .0)."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def frames() -> list[tuple[int, str, Kind, str, list[str]]]:
    """(frame id, message name, kind, sender, receivers) of every frame, by id."""
    out = []
    for kind in KINDS:
        for node in (NODES if kind.per_node else (0,)):
            fid = kind.base_id + node
            name = f"{kind.name}_{node}" if kind.per_node else kind.name
            link = [f"LINK{node}"] if kind.per_node else list(LINKS)
            sender, receivers = (HOST, link) if kind.from_host else (link[0], [HOST])
            out.append((fid, name, kind, sender, receivers))
    return sorted(out, key=lambda f: f[0])


def render() -> str:
    """The whole DBC text."""
    rows = frames()
    lines = [f'VERSION "stewart-{PROTOCOL_VERSION}"', "", "NS_ :", "\tCM_", "\tBA_DEF_", "\tBA_",
             "\tVAL_", "\tBA_DEF_DEF_", "\tSIG_VALTYPE_", "", "BS_:", "",
             f"BU_: {HOST} {' '.join(LINKS)}", ""]
    for fid, name, kind, sender, receivers in rows:
        lines.append(f"BO_ {fid} {name}: {kind.dlc} {sender}")
        for s in kind.signals:
            lo, hi = s.limits()
            sign = "-" if s.signed or s.is_float else "+"
            lines.append(f" SG_ {s.name} : {s.start}|{s.length}@1{sign} ({_num(s.scale)},0) "
                         f"[{_num(lo)}|{_num(hi)}] \"{s.unit}\" {','.join(receivers)}")
        lines.append("")
    lines.append(f'CM_ "Stewart platform CAN protocol version {PROTOCOL_VERSION}, see protocol/SPEC.md";')
    lines += [f'CM_ BU_ {node} "{text}";' for node, text in NODE_COMMENTS.items()]
    for fid, name, kind, sender, receivers in rows:
        lines.append(f'CM_ BO_ {fid} "{kind.comment}";')
        lines += [f'CM_ SG_ {fid} {s.name} "{s.comment}";' for s in kind.signals]
    lines += ['BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;', 'BA_DEF_ "ProtocolVersion" INT 0 255;',
              'BA_DEF_DEF_ "GenMsgCycleTime" 0;', 'BA_DEF_DEF_ "ProtocolVersion" 0;',
              f'BA_ "ProtocolVersion" {PROTOCOL_VERSION};']
    lines += [f'BA_ "GenMsgCycleTime" BO_ {fid} {kind.cycle_ms};' for fid, _, kind, _, _ in rows if kind.cycle_ms]
    for fid, _, kind, _, _ in rows:
        for s in kind.signals:
            if s.table:
                pairs = " ".join(f'{v} "{t}"' for v, t in sorted(TABLES[s.table].items()))
                lines.append(f"VAL_ {fid} {s.name} {pairs} ;")
    lines += [f"SIG_VALTYPE_ {fid} {s.name} : 1;" for fid, _, kind, _, _ in rows
              for s in kind.signals if s.is_float]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    """Write the DBC to argv[0] (default: stewart.dbc next to this module)."""
    path = Path(argv[0]) if argv else Path(__file__).with_name("stewart.dbc")
    tmp = path.with_suffix(".tmp")
    tmp.write_text(render(), encoding="ascii")
    tmp.replace(path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
