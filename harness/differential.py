"""The differential test of the C firmware against firmware_sim: one stream of events (frames,
each with its arrival within the step, and control steps with their encoder readings) fed to
the Python node (firmware_sim.logic.NodeLogic, the reference) and to the C node
(firmware_sim.cengine), every frame each sends and every actuator command compared.

A stream is drawn period by period (a SYNC period of five steps): what a host sends (heartbeats,
points of a path, commands of every kind, parameter reads and writes, emergency stops, SYNC),
and what a hostile bus adds (junk identifiers and lengths, flipped bits, repeated and stale
alive counters, remote, error, FD and extended frames, implausible setpoints), with readings
that follow the reference's setpoint, with noise, jumps and a lost encoder now and then.
`Choices` draws from a random.Random or from hypothesis (`HypothesisChoices`), so the same
streams serve the property-based tests and the 100 000-frame benchmark.

    streams = Stream(RandomChoices(seed), periods=200)
    result = compare(stream, CEngine(path))          # Result: frames, mismatches, drive error
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import can

from firmware_sim.config import PARAMETERS, FirmwareConfig, default_config
from firmware_sim.logic import NodeLogic
from protocol import Command, E2ESender, NodeState, default_codec
from protocol.frames import BROADCAST, HOST_TO_NODE, NODE_IDS, wire_time

CODEC = default_codec()
#: The float32 build's frames: the measurements it scales may land one count off (a float32
#: position near 0.5 m is good to 3e-8 m, a count of 1e-6 m; its velocity and following error
#: are differences of such positions); every other signal is exact.
FLOAT32_FRAMES = {
    ("status", "position"): 1e-6,
    ("status", "velocity"): 5e-5,
    ("status", "following_error"): 1e-5,
    ("emcy", "position"): 2e-5,
}
#: The float32 build's drive commands (u, of a range of +-1): its integrator sums float32
#: errors, and where an error sits on the integral band's edge the two builds may integrate or
#: not; in these open-loop streams (the readings follow the reference's setpoint, so nothing
#: pulls the C's integral back) that stays below 0.5 % of the drive's range.
FLOAT32_DRIVE = 5e-3
STEPS = 5  # control steps per SYNC period
PERIOD_US = 5000
#: One host action per draw, by weight: what fills a period besides its SYNC.
ACTIONS = (
    ("point", 8),
    ("heartbeat", 3),
    ("command", 2),
    ("param", 1),
    ("random_point", 1),
    ("junk", 2),
    ("corrupt", 2),
    ("replay", 1),
    ("stale", 1),
    ("wrong_dlc", 1),
    ("flags", 1),
    ("estop", 1),
)
#: What the host does for a while, by weight: runs a path, falls silent, stops its heartbeat,
#: has most of its points damaged on the way, jams the leg (the readings stop), or goes wild.
MODES = (("run", 10), ("silent", 1), ("no_heartbeat", 1), ("storm", 1), ("jam", 1), ("chaos", 2))
#: Commands by weight (values the node does not know included).
COMMANDS = (
    (Command.ENABLE, 6),
    (Command.DISABLE, 1),
    (Command.HOME, 1),
    (Command.CLEAR_FAULT, 4),
    (Command.QUICK_STOP, 1),
    (Command.REBOOT, 1),
    (0, 1),
    (9, 1),
)


class RandomChoices:
    """Draws from a seeded random.Random."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def integer(self, low: int, high: int) -> int:
        return self.rng.randint(low, high)

    def real(self, low: float, high: float) -> float:
        return self.rng.uniform(low, high)

    def weighted(self, table):
        return self.rng.choices([value for value, _ in table], [weight for _, weight in table])[0]

    def chance(self, p: float) -> bool:
        return self.rng.random() < p


class HypothesisChoices:
    """Draws from hypothesis (`st.data()`), so a failing stream shrinks."""

    def __init__(self, data) -> None:
        from hypothesis import strategies as st

        self._data, self._st = data, st

    def integer(self, low: int, high: int) -> int:
        return self._data.draw(self._st.integers(low, high))

    def real(self, low: float, high: float) -> float:
        return self._data.draw(self._st.floats(low, high, allow_nan=False))

    def weighted(self, table):
        expanded = [value for value, weight in table for _ in range(weight)]
        return expanded[self._data.draw(self._st.integers(0, len(expanded) - 1))]

    def chance(self, p: float) -> bool:
        return self._data.draw(self._st.integers(0, 999)) < p * 1000


@dataclass(frozen=True)
class Frame:
    """A frame as the node receives it: id, flags (firmware_sim.cengine: EXTENDED, REMOTE,
    ERROR, FD), data, and when it arrived (us after the step began)."""

    message: can.Message
    since: int


@dataclass(frozen=True)
class Step:
    """A control step: the encoder's reading (counts) and whether its signal is there; with
    `lost`, a step the MCU loses (it hung: its clock runs on, nothing else happens)."""

    counts: int
    ok: bool
    lost: bool = False


class InternalError:
    """The firmware fails handling a frame (the runtime latches INTERNAL)."""


class StreamHal:
    """A node's hardware for the stream: the encoder the stream sets, the frames it sends."""

    def __init__(self) -> None:
        self.counts = 0
        self.encoder_ok = True
        self.sent: list[can.Message] = []

    def read_encoder(self) -> int:
        return self.counts

    def send(self, msg: can.Message) -> None:
        self.sent.append(msg)


@dataclass
class Result:
    """What one comparison found: frames fed, frames sent by the reference, steps, mismatches
    (each a line saying where and what), the largest drive command difference."""

    frames: int = 0
    sent: int = 0
    steps: int = 0
    mismatches: list[str] = field(default_factory=list)
    drive_error: float = 0.0
    states: set = field(default_factory=set)  # the reference's states along the stream
    faults: int = 0  # every fault bit it latched


def config_of(choices) -> FirmwareConfig:
    """The stream's configuration: the defaults, now and then a ball screw or straight segments."""
    config = default_config()
    if choices.chance(0.2):
        config = config.with_changes(actuator="ballscrew")
    if choices.chance(0.2):
        config = config.with_changes(timing={"interpolation": "linear"})
    return config


class Stream:
    """Draws a node id, a configuration and `periods` SYNC periods of events, the readings
    following `reference` (the Python node the stream is played against)."""

    def __init__(self, choices, periods: int) -> None:
        self.choices = choices
        self.periods = periods
        self.node_id = choices.integer(NODE_IDS[0], NODE_IDS[-1])
        self.config = config_of(choices)
        self.sender = E2ESender(CODEC)
        self.last: can.Message | None = None
        self.host_time = choices.integer(0, 4095) * 1000  # us, the host's bus time
        self.path = 0.0  # m, the last point of the host's path
        self.velocity = 0.0  # m/s, its velocity
        self.counts = 0.0  # the plant's position in counts
        self.lost = 0  # steps the encoder stays lost
        self.mode, self.left = "run", 0  # what the host does, for how many more periods
        self.lead = choices.integer(4, 40)  # SYNC periods its path runs ahead (a storm outlasts 40)
        self.seen = None  # the reference's state the host last saw

    def _send(self, kind: str, node=None, **signals) -> can.Message:
        self.last = self.sender.encode(kind, node, **signals)
        return self.last

    def _point(self) -> can.Message:
        """The next point of a plausible path, 20 to 60 ms ahead."""
        c = self.choices
        if self.mode == "jam":  # the path moves on at speed while the leg is stuck
            self.velocity = 0.05 if self.velocity >= 0.0 else -0.05
        self.velocity = velocity = min(0.05, max(-0.05, self.velocity + c.real(-0.01, 0.01)))
        self.path = min(0.3, max(-0.28, self.path + velocity * 0.005))
        at = self.host_time + (self.lead if self.mode == "run" else c.integer(4, 12)) * PERIOD_US
        return self._send(
            "setpoint", self.node_id, time=wire_time(at * 1e-6), position=self.path, velocity=velocity
        )

    def _random_point(self) -> can.Message:
        c = self.choices
        return self._send(
            "setpoint",
            self.node_id,
            time=c.integer(0, 4095),
            position=c.real(-0.8, 0.8),
            velocity=c.real(-0.32, 0.32),
        )

    def _command(self) -> can.Message:
        command = self.choices.weighted(COMMANDS)
        return self._send("command", self.node_id, command=command, sequence=self.choices.integer(0, 255))

    def _param(self) -> can.Message:
        c = self.choices
        param = c.integer(0, 13)
        write = c.chance(0.6)
        value = c.real(-1.0, 2.0) if c.chance(0.5) else c.real(-1000.0, 1000.0)
        if param in PARAMETERS and c.chance(0.5):  # a value a write may take
            section, name = PARAMETERS[param]
            current = getattr(getattr(self.config, section), name)
            value = float(round(current)) if isinstance(current, int) else current * c.real(0.5, 1.5)
        return self._send("param_request", self.node_id, param=param, write=int(write), value=value)

    def _valid(self) -> can.Message:
        """A well-formed frame of a kind the node receives."""
        kind = self.choices.weighted((("point", 3), ("heartbeat", 1), ("command", 1), ("sync", 1)))
        if kind == "point":
            return self._point()
        if kind == "heartbeat":
            return self._send("host_heartbeat", version=CODEC.version)
        if kind == "command":
            return self._command()
        return self._send("sync", time=wire_time(self.host_time * 1e-6))

    def _hostile(self, action: str) -> can.Message:
        c = self.choices
        if action == "junk":
            length = c.integer(0, 8)
            ident = c.weighted(((c.integer(0, 0x7FF), 2), (self._own_id(), 3)))
            return can.Message(
                arbitration_id=ident,
                is_extended_id=False,
                data=bytes(c.integer(0, 255) for _ in range(length)),
                dlc=length,
            )
        if action == "replay":
            return self.last if self.last is not None else self._valid()
        msg = self._point() if action == "corrupt_point" else self._valid()
        data = bytearray(msg.data)
        if action in ("corrupt", "corrupt_point"):
            bit = c.integer(0, 8 * len(data) - 1)
            data[bit // 8] ^= 1 << (bit % 8)
        elif action == "stale":  # a valid frame whose alive counter jumped by 5..9 (a replay of an old one)
            frame = CODEC.decode(msg)
            signals = dict(frame.signals, alive=(frame.signals["alive"] + c.integer(5, 9)) % 15)
            return CODEC.encode(frame.kind, frame.node, **signals)
        elif action == "wrong_dlc":
            data = data[:-1] if c.chance(0.5) else data + b"\0"
        else:  # flags
            which = c.integer(0, 3)
            return can.Message(
                arbitration_id=msg.arbitration_id,
                data=data,
                is_extended_id=which == 0,
                is_remote_frame=which == 1,
                is_error_frame=which == 2,
                is_fd=which == 3,
                dlc=len(data),
            )
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=data, dlc=len(data))

    def _own_id(self) -> int:
        kind = self.choices.weighted((("setpoint", 2), ("command", 1), ("param_request", 1)))
        return CODEC.frame_id(kind, self.node_id)

    def _action(self, action: str) -> can.Message:
        if action == "point":
            return self._point()
        if action == "random_point":
            return self._random_point()
        if action == "heartbeat":
            version = CODEC.version if self.choices.chance(0.95) else CODEC.version + 1
            return self._send("host_heartbeat", version=version)
        if action == "command":
            return self._command()
        if action == "param":
            return self._param()
        if action == "estop":
            return self._send("estop", reason=self.choices.integer(0, 4))
        return self._hostile(action)

    def events(self, reference: NodeLogic):
        """The stream's events, one period at a time; the host answers the reference's state
        (ENABLE when DISABLED, CLEAR_FAULT in FAULT, now and then) and the readings follow its
        setpoint."""
        c = self.choices
        for _ in range(self.periods):
            if self.left == 0:
                self.mode, self.left = c.weighted(MODES), c.integer(5, 80)
            self.left -= 1
            frames = self._host(reference)
            while c.chance(0.5 if self.mode == "chaos" else 0.15):
                frames.append(self._action(c.weighted(ACTIONS)))
            if self.mode == "storm":  # a failing link: most of the host's points arrive damaged
                frames += [self._hostile("corrupt_point") for _ in range(c.integer(1, 4))]
            for msg in frames:
                yield Frame(msg, c.integer(0, 999) if c.chance(0.5) else 0)
            if c.chance(0.001):
                yield InternalError()
            hung = c.chance(0.003)
            for _ in range(STEPS):
                yield Step(0, True, lost=True) if hung else self._step(reference)
            self.host_time += PERIOD_US

    def _host(self, reference: NodeLogic) -> list[can.Message]:
        """What the host sends this period, in its mode: heartbeat, a path point, SYNC."""
        c, frames = self.choices, []
        if self.mode == "silent":
            return frames
        state = reference.state
        if state != self.seen:  # a new state: the path starts where the leg is
            self.seen, self.path = state, reference.setpoint
        if state is NodeState.DISABLED and c.chance(0.3):
            frames.append(
                self._send("command", self.node_id, command=Command.ENABLE, sequence=c.integer(0, 255))
            )
        elif state is NodeState.FAULT and c.chance(0.1):
            frames.append(
                self._send("command", self.node_id, command=Command.CLEAR_FAULT, sequence=c.integer(0, 255))
            )
        if self.mode != "no_heartbeat" and (self.host_time // PERIOD_US % 20 == 0 or c.chance(0.02)):
            frames.append(self._send("host_heartbeat", version=CODEC.version))
        if state is NodeState.ENABLED and (self.mode != "storm" or c.chance(0.3)):
            frames.append(self._point())
        if not c.chance(0.03):  # a SYNC, now and then late
            late = c.integer(1, 3000) if c.chance(0.1) else 0
            frames.append(self._send("sync", time=wire_time((self.host_time - late) * 1e-6)))
        return frames

    def _step(self, reference: NodeLogic) -> Step:
        """A reading of a plant that follows the reference's setpoint (a lag, 0..2 counts of
        noise) but when jammed, now and then a jump or a lost signal."""
        c = self.choices
        resolution = self.config.encoder.resolution
        if self.mode != "jam" and reference.state in (
            NodeState.ENABLED,
            NodeState.HOMING,
            NodeState.STOPPING,
        ):
            self.counts += (reference.setpoint / resolution - self.counts) * 0.5
        counts = round(self.counts) + c.integer(-2, 2)
        if c.chance(0.0005):
            self.counts += c.integer(-5000, 5000)  # the leg knocked: an encoder jump
        if self.lost:
            self.lost -= 1
        elif c.chance(0.0005):
            self.lost = c.integer(1, 30)
        return Step(counts, not self.lost)


def play(node, hal: StreamHal, event) -> float | str | None:
    """One event on one node, routed as firmware_sim.runtime routes it: a step's drive command
    (None: hold), or "frame"."""
    if isinstance(event, InternalError):
        node.internal_error()
        return "frame"
    if isinstance(event, Step):
        if event.lost:
            node.stall()
            return "stall"
        hal.counts, hal.encoder_ok = event.counts, event.ok
        return node.step()
    msg = event.message
    route = _ROUTES.get(msg.arbitration_id)
    if msg.is_extended_id or msg.arbitration_id not in _PROTOCOL_IDS:
        node.foreign()
    elif route is not None and route[1] in (None, node.node_id):
        node.handle(msg, route[0], None, event.since)
    return "frame"


#: every id the protocol uses; the ids a host sends -> (kind, node or None for all)
_PROTOCOL_IDS = {message.frame_id for message in CODEC.db.messages}
_ROUTES = {CODEC.frame_id(kind): (kind, None) for kind in BROADCAST} | {
    CODEC.frame_id(kind, n): (kind, n) for kind in HOST_TO_NODE for n in NODE_IDS
}


def compare(stream: Stream, engine, drive_tolerance: float = 0.0, frames_equal=None) -> Result:
    """Play `stream` on the reference and on `engine`'s node; `frames_equal(a, b)` (default:
    same id and bytes) says whether two sent frames agree, `drive_tolerance` how far two
    commands may differ."""
    frames_equal = frames_equal or (
        lambda a, b: (a.arbitration_id, bytes(a.data)) == (b.arbitration_id, bytes(b.data))
    )
    hal_py, hal_c = StreamHal(), StreamHal()
    reference = NodeLogic(stream.node_id, stream.config, codec=CODEC, hal=hal_py)
    node = engine.firmware(stream.node_id, stream.config, codec=CODEC, hal=hal_c)
    result = Result()
    for index, event in enumerate(stream.events(reference)):
        result.states.add(reference.state)
        result.faults |= int(reference.faults)
        expected, got = play(reference, hal_py, event), play(node, hal_c, event)
        if isinstance(event, Frame):
            result.frames += 1
        elif isinstance(event, Step) and not event.lost:
            result.steps += 1
            if (expected is None) != (got is None):
                result.mismatches.append(f"event {index}: drive {expected} vs {got}")
            elif expected is not None:
                difference = abs(expected - got)
                result.drive_error = max(result.drive_error, difference)
                if not difference <= drive_tolerance:
                    result.mismatches.append(f"event {index}: drive {expected!r} vs {got!r}")
        if len(hal_py.sent) != len(hal_c.sent) or not all(map(frames_equal, hal_py.sent, hal_c.sent)):
            result.mismatches.append(
                f"event {index} ({event}): sent {[_text(m) for m in hal_py.sent]} vs {[_text(m) for m in hal_c.sent]}"
            )
        result.sent += len(hal_py.sent)
        hal_py.sent.clear()
        hal_c.sent.clear()
        if result.mismatches:
            break  # the rest would only repeat the first difference
    if not result.mismatches:
        for name in ("state", "faults", "counters", "config"):
            if getattr(reference, name) != getattr(node, name):
                result.mismatches.append(
                    f"after the stream: {name} {getattr(reference, name)} vs {getattr(node, name)}"
                )
    return result


def _text(msg: can.Message) -> str:
    return f"{msg.arbitration_id:03X}#{bytes(msg.data).hex()}"


def frames_within(tolerances: dict[tuple[str, str], float]):
    """`frames_equal` for a float32 build: same id, and every decoded signal equal, but those
    in `tolerances` ((kind, signal) -> most difference, SI), the CRC left out (it covers the
    bytes that may differ)."""

    def equal(a: can.Message, b: can.Message) -> bool:
        if a.arbitration_id != b.arbitration_id:
            return False
        fa, fb = CODEC.decode(a), CODEC.decode(b)
        for name, value in fa.signals.items():
            other = fb.signals[name]
            most = tolerances.get((fa.kind, name), 0.0)
            if name != "crc" and not math.isclose(
                float(value), float(other), rel_tol=0.0, abs_tol=most + 1e-12
            ):
                return False
        return True

    return equal
