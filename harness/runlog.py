"""Reading what a bench run left, for benchmarks and tests: the host's CAN log (candump
format, both directions, host time stamps), firmware_sim's `--record` file, and the figures
taken from them: SYNC periods, the nodes' DIAGNOSTIC reports, the refused frames the host
counted, the bus load per SYNC window, the setpoints the host sent.

A CAN log carries no direction: frames are told apart by their identifiers (host-to-node
kinds are the host's; a stray device on those ids is told from the host by the codec, since
the host's frames always decode).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from protocol import NodeState, ProtocolError, default_codec
from protocol.busload import PEAK_BUDGET, WINDOW, frame_bits_worst
from protocol.frames import TIME_WRAP

REFUSAL_FIELDS = ("bad_crc", "bad_counter", "implausible", "malformed", "foreign")


def kind_ids(kind: str) -> set[int]:
    """The identifiers of a frame kind (all six nodes' for a per-node kind)."""
    codec = default_codec()
    if kind in ("sync", "host_heartbeat", "estop"):
        return {codec.frame_id(kind)}
    return {codec.frame_id(kind, node) for node in range(1, 7)}


@dataclass(frozen=True)
class Point:
    """A setpoint the host sent: log time, node, bus time it applies at (s), m, m/s."""

    logged: float
    node: int
    t: float
    position: float
    velocity: float


@dataclass
class Diagnostics:
    """One node's DIAGNOSTIC reports: refused frames summed by reason (over the whole log),
    the smallest LeadMin and the largest SyncGap over a span (ms), reports counted."""

    node: int
    refused: Counter = field(default_factory=Counter)
    lead_min: int | None = None
    sync_gap: int | None = None
    reports: int = 0

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())


class CanLog:
    """A candump .log read in one pass (a 10-minute run is two million frames): per frame its
    log time, identifier, length and whether the codec decodes it, kept as arrays; the
    DIAGNOSTIC reports decoded; the frames the host's receiver refuses counted by reason
    (LinkManager.receive's rule: every codec refusal but an unknown id below 0x080; the
    host's own frames always decode, so replaying its log gives its counts, which it does
    not write itself); with `points`, the setpoints the host sent, their bus times unwrapped
    (`wall_minus_bus` = time.time() - time.monotonic() on this machine: the log is stamped
    with the one, bus time is the other; a point lies about `lead` after it is sent)."""

    def __init__(
        self, path: Path, points: bool = False, wall_minus_bus: float = 0.0, lead: float = 0.1
    ) -> None:
        codec = default_codec()
        self.path = Path(path)
        times, ids, lengths, decoded = [], [], [], []
        self.reports: list[tuple[float, int, dict]] = []  # (log time, node, DIAGNOSTIC signals)
        self.host_refusals: Counter = Counter()
        self.points: list[Point] = []
        self.emcy: list[tuple[float, int, int]] = []  # (log time, node, fault bits)
        setpoint_ids, diagnostic_ids, emcy_ids = (
            kind_ids("setpoint"),
            kind_ids("diagnostic"),
            kind_ids("emcy"),
        )
        for msg in can.LogReader(str(path)):
            times.append(msg.timestamp)
            ids.append(msg.arbitration_id)
            lengths.append(msg.dlc)
            try:
                frame = codec.decode(msg)
            except ProtocolError as error:
                decoded.append(False)
                if error.reason != "unknown_id" or msg.arbitration_id >= 0x080:
                    self.host_refusals[error.reason] += 1
                continue
            decoded.append(True)
            if msg.arbitration_id in diagnostic_ids:
                self.reports.append((msg.timestamp, frame.node, frame.signals))
            elif msg.arbitration_id in emcy_ids:
                self.emcy.append((msg.timestamp, frame.node, int(frame.signals["fault"])))
            elif points and msg.arbitration_id in setpoint_ids:
                near = msg.timestamp - wall_minus_bus + lead
                base = frame.signals["time"] / 1000.0
                t = base + round((near - base) / TIME_WRAP) * TIME_WRAP
                self.points.append(
                    Point(msg.timestamp, frame.node, t, frame.signals["position"], frame.signals["velocity"])
                )
        self.t = np.array(times, dtype=float)
        self.id = np.array(ids, dtype=np.int32)
        self.dlc = np.array(lengths, dtype=np.int8)
        self.ok = np.array(decoded, dtype=bool)

    def __len__(self) -> int:
        return len(self.t)

    def of(self, kind: str) -> np.ndarray:
        """Mask of the frames of a kind that decode (a stray device's on its ids do not)."""
        return np.isin(self.id, list(kind_ids(kind))) & self.ok

    def setpoint_span(self) -> tuple[float, float] | None:
        """(first, last) log time of a SETPOINT the host sent, or None."""
        stamps = self.t[self.of("setpoint")]
        return (float(stamps[0]), float(stamps[-1])) if len(stamps) else None

    def sync_times(self, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
        """Log times of the host's SYNC frames within [start, end]."""
        stamps = self.t[self.of("sync")]
        return stamps[(stamps >= start) & (stamps <= end)]

    def sync_periods(self, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
        """SYNC periods (ms) within [start, end]."""
        return np.diff(self.sync_times(start, end)) * 1e3

    def status_gap(self, start: float = -math.inf, end: float = math.inf) -> float:
        """The longest gap (ms) between two STATUS frames of one node logged within [start,
        end]: how long the replies were held up on their way (relay, firmware)."""
        codec, longest = default_codec(), 0.0
        inside = (self.t >= start) & (self.t <= end) & self.ok
        for node in range(1, 7):
            stamps = self.t[inside & (self.id == codec.frame_id("status", node))]
            if len(stamps) > 1:
                longest = max(longest, float(np.diff(stamps).max()) * 1e3)
        return longest

    def reply_latency(self, start: float = -math.inf, end: float = math.inf, node: int = 1) -> np.ndarray:
        """ms from each host SYNC to the node's STATUS that answers it, for the replies logged
        within [start, end]: the k-th reply from the end answers the k-th SYNC from the end (a
        node answers every SYNC it gets, in every state). The host logs a SYNC when it sends it;
        a received frame carries the time the remote server put it on its bus, so this is the
        way there and back but for the last hop. A backlog on that way shows here long before
        it shows as a gap: replies keep coming, later and later, while the nodes' buffers
        (100 ms ahead) drain. Empty when the pairing fails (a reply went missing)."""
        syncs = self.t[self.of("sync")]
        replies = self.t[self.of("status") & (self.id == default_codec().frame_id("status", node))]
        shift = len(syncs) - len(replies)
        if shift < 0 or not len(replies):
            return np.array([])
        latency = (replies - syncs[shift:]) * 1e3
        if latency.min() < -1.0:  # a reply missing somewhere: the pairing no longer holds
            return np.array([])
        return latency[(replies >= start) & (replies <= end)]

    def enable_to_stream(self) -> float | None:
        """ms from the first COMMAND the host sent (ENABLE) to its first SETPOINT."""
        commands, span = self.t[self.of("command")], self.setpoint_span()
        if not len(commands) or span is None or commands[0] > span[0]:
            return None
        return (span[0] - commands[0]) * 1e3

    def first_emcy(self) -> float | None:
        return self.emcy[0][0] if self.emcy else None

    def diagnostics(self, start: float = -math.inf, end: float = math.inf) -> dict[int, Diagnostics]:
        """Per node: refusals over the whole log, lead_min and sync_gap from the reports
        logged within [start, end] (the streaming span: outside ENABLED a node reports lead 0)."""
        found = {node: Diagnostics(node) for node in range(1, 7)}
        for stamp, node, signals in self.reports:
            view = found[node]
            view.reports += 1
            for name in REFUSAL_FIELDS:
                view.refused[name] += int(signals[name])
            if start <= stamp <= end:
                lead, gap = int(signals["lead_min"]), int(signals["sync_gap"])
                view.lead_min = lead if view.lead_min is None else min(view.lead_min, lead)
                view.sync_gap = gap if view.sync_gap is None else max(view.sync_gap, gap)
        return found

    def bus_load(self, start: float, end: float) -> BusLoad:
        """Steady state: every frame logged in [start, end], worst-case bits / seconds.
        Windows: the frames after one host SYNC up to and including the next (one host cycle
        and the replies to the SYNC before it), in log order."""
        inside = (self.t >= start) & (self.t <= end)
        bits = np.array([frame_bits_worst(d) for d in range(9)])[self.dlc[inside]]
        is_sync = self.of("sync")[inside]
        is_status = self.of("status")[inside]
        total = int(bits.sum())
        ends = np.flatnonzero(is_sync)
        cumulative = np.concatenate(([0], np.cumsum(bits)))
        statuses = np.concatenate(([0], np.cumsum(is_status)))
        window_bits = cumulative[ends[1:] + 1] - cumulative[ends[:-1] + 1]
        window_status = statuses[ends[1:] + 1] - statuses[ends[:-1] + 1]
        gaps = np.diff(self.t[inside][ends])
        seconds = max(end - start, 1e-9)
        return BusLoad(seconds, total / seconds, window_bits, window_status, gaps)


def period_stats(periods_ms: np.ndarray) -> dict:
    """mean, std, p50, p99, max (ms) and the count of a series of periods."""
    if len(periods_ms) == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "p50": math.nan, "p99": math.nan, "max": math.nan}
    return {
        "n": len(periods_ms),
        "mean": float(periods_ms.mean()),
        "std": float(periods_ms.std()),
        "p50": float(np.median(periods_ms)),
        "p99": float(np.percentile(periods_ms, 99)),
        "max": float(periods_ms.max()),
    }


@dataclass
class BusLoad:
    """Bus load of a span of a CAN log, worst-case bit stuffing at 1 Mbit/s: the steady state,
    and per SYNC window (log order) its bits, its STATUS frames and the SYNC gap closing it.
    A window holding more than six STATUS frames holds replies to earlier SYNCs that the
    remote bench delivered late in one burst: on a CAN bus they would have been spread out."""

    seconds: float
    bits_per_second: float
    window_bits: np.ndarray
    window_status: np.ndarray
    window_gap: np.ndarray  # s

    @property
    def load(self) -> float:
        return self.bits_per_second / 1_000_000

    @property
    def windows(self) -> int:
        return len(self.window_bits)

    def busiest(self, unbunched: bool = False) -> float:
        """The largest window's load of 5 ms; `unbunched`: of windows with at most six STATUS."""
        bits = self.window_bits[self.window_status <= 6] if unbunched else self.window_bits
        return float(bits.max()) / (WINDOW * 1_000_000) if len(bits) else math.nan

    def percentile(self, q: float) -> float:
        return float(np.percentile(self.window_bits, q)) / (WINDOW * 1_000_000) if self.windows else math.nan

    def above(self, budget: float = PEAK_BUDGET, unbunched: bool = False) -> int:
        over = self.window_bits > budget * WINDOW * 1_000_000
        return int((over & (self.window_status <= 6)).sum() if unbunched else over.sum())

    @property
    def bunched(self) -> int:
        return int((self.window_status > 6).sum())


class Record:
    """firmware_sim --record FILE.npz: per field an array (steps, nodes); node ids in order."""

    def __init__(self, path: Path) -> None:
        with np.load(path) as data:
            self.node_ids = [int(n) for n in data["node_ids"]]
            self.fields = {name: data[name] for name in data.files if name != "node_ids"}

    def wraps(self, monotonic_end: float) -> float:
        """What to subtract from a host bus time (time.monotonic) to get the nodes' bus time:
        a node takes its first SYNC's time (ms modulo 4096) as it stands, so its bus time is
        the host's less whole turns of 4.096 s. `monotonic_end`: about when the record ended
        (the firmware was told to stop), to within 2 s."""
        bus = self.fields["bus_time"]
        last = float(np.nanmax(bus)) if np.isfinite(bus).any() else 0.0
        return round((monotonic_end - last) / TIME_WRAP) * TIME_WRAP

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]

    def column(self, name: str, node: int) -> np.ndarray:
        return self.fields[name][:, self.node_ids.index(node)]

    def window(self, node: int, start: float, end: float) -> np.ndarray:
        """Boolean mask of the node's steps whose bus time lies in [start, end]."""
        bus = self.column("bus_time", node)
        return (bus >= start) & (bus <= end)

    def left_enabled(self, node: int, after: float) -> int | None:
        """Index of the node's first step at bus time >= `after` whose state is not ENABLED."""
        bus, state = self.column("bus_time", node), self.column("state", node)
        hits = np.flatnonzero((bus >= after) & (state != int(NodeState.ENABLED)))
        return int(hits[0]) if len(hits) else None


def deviation(record: Record, node: int, start: float, end: float) -> float:
    """Largest |true extension - setpoint| (m) of the node over bus time [start, end]."""
    mask = record.window(node, start, end)
    if not mask.any():
        return math.nan
    return float(
        np.max(np.abs(record.column("extension", node)[mask] - record.column("setpoint", node)[mask]))
    )


def path_versus_points(
    record: Record, points: list[Point], node: int, start: float, end: float, wraps: float = 0.0
) -> tuple[float, int]:
    """How far the node's setpoint path lies from the host's points that apply in [start, end]
    (node bus time; a point's time less `wraps`, Record.wraps): the largest |path(t) - p| (m),
    the path linearly interpolated between its 1 ms steps at each point's time t, and the
    number of points compared."""
    points = [Point(p.logged, p.node, p.t - wraps, p.position, p.velocity) for p in points]
    bus, path = record.column("bus_time", node), record.column("setpoint", node)
    ok = np.isfinite(bus) & (record.column("state", node) == int(NodeState.ENABLED))
    bus, path = bus[ok], path[ok]
    mine = [p for p in points if p.node == node and start <= p.t <= end and bus[0] <= p.t <= bus[-1]]
    if not mine:
        return math.nan, 0
    values = np.interp([p.t for p in mine], bus, path)
    return float(np.max(np.abs(values - np.array([p.position for p in mine])))), len(mine)


@dataclass(frozen=True)
class SelfStop:
    """A node that ran dry (node bus times, s): its buffer's last point, its first step out of
    ENABLED, the leg's speed then (m/s), its travel from then on (m), the state it ended in."""

    node: int
    last_point: float
    left_enabled: float
    speed: float
    travel: float
    final_state: int

    @property
    def delay(self) -> float:
        return self.left_enabled - self.last_point


def self_stop(record: Record, node: int, after: float) -> SelfStop | None:
    """How the node stopped after bus time `after` (a host that froze): None if it stayed
    ENABLED."""
    k = record.left_enabled(node, after)
    if k is None:
        return None
    bus, lead, ext = (
        record.column("bus_time", node),
        record.column("lead", node),
        record.column("extension", node),
    )
    fed = np.flatnonzero(np.isfinite(lead[:k]) & (lead[:k] > 0))
    last_point = float(bus[fed[-1]] + lead[fed[-1]]) if len(fed) else math.nan
    step = float(bus[k] - bus[k - 1]) if k > 0 else 0.001
    speed = float(abs(ext[k] - ext[max(k - 5, 0)]) / (5 * step)) if k >= 5 else math.nan
    return SelfStop(
        node,
        last_point,
        float(bus[k]),
        speed,
        float(np.max(np.abs(ext[k:] - ext[k]))),
        int(record.column("state", node)[-1]),
    )
