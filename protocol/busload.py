"""Worst-case CAN bus load of stewart.dbc (classic CAN 2.0A, worst-case bit stuffing): the
steady state of the cyclic frames, the busiest 5 ms window of each situation under the host's
pacing rule, and the time the six STATUS replies to a SYNC take. Pure functions; bits at
1 Mbit/s are microseconds."""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass

from cantools.database import Database

from protocol.frames import KINDS, NODE_IDS, SYNC_PERIOD, kind

BITRATE = 1_000_000  # bit/s
BUDGET = 0.40  # the protocol's steady-state bus-load budget
PEAK_BUDGET = 0.60  # the most any one window (a SYNC period) may carry
WINDOW = SYNC_PERIOD  # s, the window the peak budget applies to
STATUS_DEADLINE = 0.0025  # s, SYNC to the last STATUS, as the frame table states it
NODE_PROCESSING = 0.0003  # s, a node's time from a received SYNC to its STATUS queued for sending
NODES = len(NODE_IDS)


def frame_bits_worst(dlc: int) -> int:
    """Worst-case length in bits of a standard-id data frame with `dlc` bytes, including the
    3-bit interframe space: 47 fixed bits + 8*dlc data + floor((34 + 8*dlc - 1) / 4) stuff bits
    (the 34 + 8*dlc bits from SOF to the CRC are subject to stuffing; Davis et al. 2007)."""
    if not 0 <= dlc <= 8:
        raise ValueError(f"dlc: must be 0..8, got {dlc}")
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


def kind_bits(name: str) -> int:
    """Worst-case bits of one frame of a kind ("SETPOINT"), or the longest of alternatives
    ("HEARTBEAT|DIAGNOSTIC")."""
    return max(frame_bits_worst(kind(k).dlc) for k in name.split("|"))


# -- the steady state -------------------------------------------------------------------------


@dataclass(frozen=True)
class LoadRow:
    """One cyclic message: name, DLC, period (s), worst-case bits, bit/s."""

    name: str
    dlc: int
    period: float
    bits: int

    @property
    def bit_rate(self) -> float:
        return self.bits / self.period


def cyclic_rows(db: Database) -> list[LoadRow]:
    """A LoadRow for every message of a cantools database with a cycle time (GenMsgCycleTime)."""
    return [
        LoadRow(m.name, m.length, m.cycle_time / 1000.0, frame_bits_worst(m.length))
        for m in db.messages
        if m.cycle_time
    ]


def bus_load(db: Database, bitrate: float = BITRATE) -> float:
    """Worst-case load (0..1) of all cyclic frames of `db` at `bitrate` bit/s."""
    return sum(r.bit_rate for r in cyclic_rows(db)) / bitrate


def load_table(db: Database, bitrate: float = BITRATE) -> str:
    """Markdown table of the cyclic frames grouped by (DLC, period), and the total load."""
    groups: dict[tuple[int, float, int], list[str]] = {}
    for r in cyclic_rows(db):
        groups.setdefault((r.dlc, r.period, r.bits), []).append(r.name)
    lines = ["| frames | DLC | period | worst-case bits each | bit/s | load |", "|---|---|---|---|---|---|"]
    for (dlc, period, bits), names in sorted(groups.items(), key=lambda g: (g[0][1], -g[0][0])):
        rate = len(names) * bits / period
        label = names[0] if len(names) == 1 else f"{names[0]} .. {names[-1]} ({len(names)})"
        lines.append(
            f"| {label} | {dlc} | {period * 1000:g} ms | {bits} | {rate:,.0f} | {rate / bitrate:.2%} |"
        )
    lines.append(
        f"| **total** | | | | {bus_load(db, bitrate) * bitrate:,.0f} | **{bus_load(db, bitrate):.2%}** |"
    )
    return "\n".join(lines)


# -- the busiest window -------------------------------------------------------------------------


def most_in_window(series: list[tuple[float, float]], window: float = WINDOW) -> int:
    """The most events of periodic series, each (first time s, period s), that any window of
    `window` s holds (events exactly `window` apart are not in one window)."""
    us = [(round(first * 1e6), round(period * 1e6)) for first, period in series]
    span = math.lcm(*(period for _, period in us))
    times = sorted(first % period + k * period for first, period in us for k in range(span // period))
    wrapped = times + [t + span for t in times]
    return max(bisect_left(wrapped, t + round(window * 1e6)) - i for i, t in enumerate(times))


def node_periodic_frames(
    stagger: float, diagnostic_delay: float | None = None, window: float = WINDOW
) -> int:
    """The most node HEARTBEAT and DIAGNOSTIC frames in any window, when node n sends its
    heartbeats (n - 1) * `stagger` s after node 1's and its diagnostics `diagnostic_delay` s
    after one of its heartbeats (default half a stagger, the protocol's schedule), at the frame
    table's periods."""
    heartbeat, diagnostic = (kind(name).cycle_ms / 1000.0 for name in ("HEARTBEAT", "DIAGNOSTIC"))
    delay = stagger / 2 if diagnostic_delay is None else diagnostic_delay
    return most_in_window(
        [(n * stagger, heartbeat) for n in range(NODES)]
        + [(n * stagger + delay, diagnostic) for n in range(NODES)],
        window,
    )


def node_bits(periodic: int) -> int:
    """Worst-case bits the nodes may send in a window besides command replies: six STATUS,
    six EMCY and `periodic` heartbeats or diagnostics."""
    return NODES * (kind_bits("STATUS") + kind_bits("EMCY")) + periodic * kind_bits("HEARTBEAT|DIAGNOSTIC")


@dataclass(frozen=True)
class Pacing:
    """The host's pacing rule: per cycle SYNC, the host heartbeat when due and setpoints, at
    most `points_per_cycle` per node, within `window_bits` less `node_bits` (bits); commands
    (only while setpoints do not stream) at most `commands_per_cycle` per window."""

    window_bits: float
    node_bits: float
    points_per_cycle: int
    commands_per_cycle: int = NODES

    def setpoints(self, heartbeat: bool) -> int:
        """Setpoints sent in one cycle when every node has points due (with the heartbeat due or not)."""
        budget = (
            self.window_bits
            - self.node_bits
            - kind_bits("SYNC")
            - (kind_bits("HOST_HEARTBEAT") if heartbeat else 0)
        )
        return min(self.points_per_cycle * NODES, max(0, int(budget // kind_bits("SETPOINT"))))


Frames = tuple[tuple[str, int], ...]  # (kind, or alternatives "A|B", count)


@dataclass(frozen=True)
class Window:
    """What one situation puts on the bus in its busiest window: frames of the host and of the nodes."""

    situation: str
    host: Frames
    nodes: Frames

    @property
    def bits(self) -> int:
        """Worst-case bits of all its frames."""
        return sum(count * kind_bits(name) for name, count in self.host + self.nodes)

    def load(self, bitrate: float = BITRATE) -> float:
        """Share (0..1) of the window's bits at `bitrate` bit/s."""
        return self.bits / (bitrate * WINDOW)


def busiest_windows(pacing: Pacing, periodic: int) -> list[Window]:
    """The busiest window of each situation, the host heartbeat due or not, whichever is worse;
    `periodic` = the most node heartbeats and diagnostics in one window (node_periodic_frames).
    Commands and their acks, and ESTOP, come only while setpoints are not streaming."""
    status = (("STATUS", NODES), ("HEARTBEAT|DIAGNOSTIC", periodic))
    emcy, acks = (("EMCY", NODES),), (("COMMAND_ACK", pacing.commands_per_cycle),)

    def cycle(heartbeat: bool, *frames: tuple[str, int]) -> Frames:
        return (("SYNC", 1),) + ((("HOST_HEARTBEAT", 1),) if heartbeat else ()) + frames

    def steady(heartbeat: bool) -> Frames:
        return cycle(heartbeat, ("SETPOINT", NODES))

    def paced(heartbeat: bool) -> Frames:
        return cycle(heartbeat, ("SETPOINT", pacing.setpoints(heartbeat)))

    def commands(heartbeat: bool) -> Frames:
        return cycle(heartbeat, ("COMMAND", pacing.commands_per_cycle))

    def estop(heartbeat: bool) -> Frames:
        return (("ESTOP", 1),) + cycle(heartbeat)

    situations = {
        "steady streaming": (steady, status),
        "refill after a stall": (paced, status),
        "six EMCY while streaming": (paced, emcy + status),
        "command round": (commands, acks + status),
        "quick stop after six EMCY": (commands, acks + emcy + status),
        "emergency stop": (estop, emcy + status),
    }
    return [
        max((Window(name, host(hb), nodes) for hb in (False, True)), key=lambda w: w.bits)
        for name, (host, nodes) in situations.items()
    ]


def _listed(frames: Frames) -> str:
    return ", ".join(
        name.replace("|", " or ") if count == 1 else f"{count} {name.replace('|', ' or ')}"
        for name, count in frames
        if count
    )


def window_table(windows: list[Window], bitrate: float = BITRATE) -> str:
    """Markdown table of the busiest windows: what the host and the nodes send, bits, load."""
    lines = [
        f"| situation | host sends | nodes send | worst-case bits | load of {WINDOW * 1000:g} ms |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {w.situation} | {_listed(w.host)} | {_listed(w.nodes)} | {w.bits:,} | {w.load(bitrate):.1%} |"
        for w in windows
    ]
    return "\n".join(lines)


# -- the STATUS reply -----------------------------------------------------------------------------


def lower_priority_than_status_bits() -> int:
    """The longest frame of the kinds with ids above STATUS's (bits): one of them already on
    the bus delays a STATUS that became ready meanwhile (CAN does not pre-empt)."""
    return max(frame_bits_worst(k.dlc) for k in KINDS if k.base_id > kind("STATUS").base_id)


def status_reply_frames(emcy: int = NODES) -> list[tuple[str, int]]:
    """What may be on the bus from the start of a SYNC until the last of the six STATUS
    replies has been sent, as (what, worst-case bits): the SYNC, one lower-priority frame
    already sending when the replies are ready, up to `emcy` EMCY (lower ids win) and the six
    STATUS. The host's frames of the cycle leave before its SYNC (it sends them first, in
    order), so none of them competes."""
    return [
        ("SYNC", kind_bits("SYNC")),
        ("a lower-priority frame already sending", lower_priority_than_status_bits()),
        (f"{emcy} EMCY", emcy * kind_bits("EMCY")),
        (f"{NODES} STATUS", NODES * kind_bits("STATUS")),
    ]


def status_reply_worst(
    emcy: int = NODES, processing: float = NODE_PROCESSING, bitrate: float = BITRATE
) -> float:
    """Worst-case time (s) from the start of a SYNC until the last STATUS has been sent: the
    frames of status_reply_frames at `bitrate` bit/s plus the nodes' `processing` (s)."""
    return sum(bits for _, bits in status_reply_frames(emcy)) / bitrate + processing
