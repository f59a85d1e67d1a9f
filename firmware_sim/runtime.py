"""The firmware runtime: several link nodes on one python-can bus, on one of two clocks.

API (what the host's simulator and the CLI call)::

    from firmware_sim import FirmwareRuntime, load_firmware_config
    runtime = FirmwareRuntime(bus, node_ids=(1, 2, 3, 4, 5, 6), clock="lockstep",
                              config=None, seed=0, initial_extensions=None, engine="python")
    with runtime:                      # start() ... stop()
        runtime.nodes[3].state         # protocol.NodeState
        runtime.nodes[3].faults        # protocol.Fault (latched bits)
        runtime.nodes[3].true_extension  # m, the actuator's real position (ground truth)
        runtime.nodes[3].inject_frame_loss(0.2)   # also: inject_corruption(share), freeze(),
                                                  # unfreeze(), inject_encoder_fault(),
                                                  # clear_encoder_fault(), reboot()

- `bus`: any python-can bus (virtual, socketcan, remote, ...); the runtime only receives
  (`can.Notifier` in lockstep, `bus.recv` in its own thread in real time) and sends with
  `bus.send`; it neither opens nor shuts the bus.
- `config`: a `FirmwareConfig` (`load_firmware_config(path)`), None = packaged defaults.
- `initial_extensions`: per node extension at power-on (m): a sequence in node_ids order or
  a dict id -> m; None = 0 (home).
- `seed`: encoder noise and fault-injection draws; lockstep runs are repeatable for a seed.
- `engine`: what runs the nodes' logic (`ENGINES`): "python", firmware_sim/logic.py (the
  reference, the default), or "c", the C firmware (firmware/) through firmware_sim/cengine.py. Each
  node is a board (firmware_sim/node.py: the actuator and encoder models, injected faults)
  around its engine's firmware; the engine steps all the boards at once (`step`, `advance`).

Clocks. ``lockstep``: simulated time advances only with the host's SYNC; at each SYNC every
node latches its setpoint and sends STATUS at once, then every node runs the control steps
of one SYNC period (5 x 1 ms); heartbeats and watchdogs count those steps. ``realtime``: one
thread runs the 1 kHz step on the wall clock (monotonic, catching up at most
`MAX_CATCH_UP` steps, counting `overruns`) and serves each frame as it arrives: it waits in
`bus.recv` until the next step that must run on time, all nodes at once (one thread: no
hand-over of the GIL between a receiver and a stepper). That is every step while a leg may
move; while every node is in BOOT, DISABLED or FAULT (the legs held) it is the next heartbeat,
diagnostic or end of BOOT, at most IDLE_WAKE_STEPS ahead, and the steps before it run just
before it or just before a frame is handled: the same steps in the same order, so an idle
process wakes some 60 times a second instead of a thousand.

Every frame is handled, and every step run, under one lock; the node properties take it too,
so a reader never sees a half-done SYNC period: after the six STATUS replies of a SYNC,
`true_extension` waits for that period's steps and returns the extension at the next SYNC.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterable, Mapping, Sequence

import can

from firmware_sim.cengine import CEngine
from firmware_sim.config import FirmwareConfig, default_config
from firmware_sim.logic import PythonEngine
from firmware_sim.node import LinkNode
from firmware_sim.record import StepRecorder
from protocol import Codec, E2EReceiver, ProtocolError, default_codec
from protocol.frames import BROADCAST, HOST_TO_NODE, NODE_IDS

log = logging.getLogger("firmware_sim")

CLOCKS = ("lockstep", "realtime")
#: engine name -> what makes it
ENGINES: dict[str, type[PythonEngine] | type[CEngine]] = {"python": PythonEngine, "c": CEngine}
BUS_ERRORS_FATAL = 10  # receive errors in a row that mean the bus is gone
BUS_ERROR_PAUSE = 0.05  # s, no receiving after a receive error
MAX_CATCH_UP = 20  # realtime: steps run at once after a stall before giving up on the lost time
IDLE_WAKE_STEPS = (
    20  # realtime: the most steps left to run late while every leg is held (a frame waits for them)
)


class FirmwareRuntime:
    """Hosts link nodes on a bus; `.nodes` id -> LinkNode; `.start()`, `.stop()`, context manager."""

    def __init__(
        self,
        bus: can.BusABC,
        node_ids: Iterable[int] = NODE_IDS,
        clock: str = "lockstep",
        config: FirmwareConfig | None = None,
        seed: int = 0,
        initial_extensions: Sequence[float] | Mapping[int, float] | None = None,
        codec: Codec | None = None,
        recorder: StepRecorder | None = None,
        engine: str = "python",
    ):
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        node_ids = tuple(node_ids)
        if not node_ids or len(set(node_ids)) != len(node_ids) or any(n not in NODE_IDS for n in node_ids):
            raise ValueError(f"node_ids must be distinct ids within 1..6, got {node_ids}")
        self.bus = bus
        self.clock = clock
        self.config = config if config is not None else default_config()
        self.codec = codec if codec is not None else default_codec()
        self.lock = threading.RLock()
        self.counters = {"tx_errors": 0, "foreign": 0, "internal_errors": 0}
        self.overruns = 0
        self.bus_failed = threading.Event()  # set after BUS_ERRORS_FATAL receive errors in a row
        self._bus_errors = 0
        starts = _initial(initial_extensions, node_ids)
        self.engine = ENGINES[engine]()
        self.nodes: dict[int, LinkNode] = {
            n: LinkNode(
                n,
                self.config,
                codec=self.codec,
                send=self._send,
                lock=self.lock,
                seed=seed,
                initial_extension=starts[n],
                engine=self.engine.firmware,
            )
            for n in node_ids
        }
        self._node_list = tuple(self.nodes.values())
        self.recorder = recorder  # a firmware_sim.record.StepRecorder, sampled after every step
        self._routes: dict[int, tuple[str, LinkNode | None]] = {}
        for kind in BROADCAST:
            self._routes[self.codec.frame_id(kind)] = (kind, None)
        for kind in HOST_TO_NODE:
            for n, node in self.nodes.items():
                self._routes[self.codec.frame_id(kind, n)] = (kind, node)
        self._sync_steps = round(self.config.timing.sync_period / self.config.timing.control_period)
        self._dt = self.config.timing.control_period
        self._epoch = time.monotonic()  # realtime: wall time when step 0 is due (moves on after a stall)
        self._steps = 0  # realtime: steps run
        self._on_time = 0  # realtime: the step the thread wakes to run on time
        self._protocol_ids = {message.frame_id for message in self.codec.db.messages}
        self._sync_check = E2EReceiver()  # lockstep: which SYNCs move the clock
        self._notifier: can.Notifier | None = None
        self._thread: threading.Thread | None = None
        self._running = threading.Event()

    # -- life cycle -------------------------------------------------------------------------

    def start(self) -> FirmwareRuntime:
        """Listen on the bus: a Notifier in lockstep, the 1 kHz thread in real time."""
        if self._running.is_set():
            return self
        self._running.set()
        if self.clock == "realtime":
            self._epoch, self._steps, self._on_time = time.monotonic(), 0, 0
            self._thread = threading.Thread(target=self._realtime_loop, name="firmware-1kHz", daemon=True)
            self._thread.start()
        else:
            self._notifier = can.Notifier(self.bus, [_Receiver(self)], timeout=0.02)
        log.info(
            "firmware_sim: nodes %s on %s, %s clock",
            ",".join(map(str, self.nodes)),
            getattr(self.bus, "channel_info", "bus"),
            self.clock,
        )
        return self

    def stop(self) -> None:
        """Stop listening and stepping; the bus stays open (its owner shuts it)."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        if self._notifier is not None:
            self._notifier.stop(1.0)
            self._notifier = None

    def __enter__(self) -> FirmwareRuntime:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- receive path -----------------------------------------------------------------------

    def on_message_received(self, msg: can.Message) -> None:
        """Notifier callback: route the frame to its node(s); in lockstep a SYNC runs the steps."""
        self._bus_errors = 0
        route = self._routes.get(msg.arbitration_id)
        if route is None or msg.is_extended_id:
            if msg.is_extended_id or msg.arbitration_id not in self._protocol_ids:
                self.counters["foreign"] += 1
                with self.lock:
                    for each in self._node_list:
                        each.foreign()
            return
        kind, node = route
        with self.lock:
            try:
                since = self._since_step()
                if node is not None:
                    node.handle(msg, kind, since=since)
                else:
                    self._broadcast(kind, msg, since)
            except Exception as exc:  # a firmware bug must not kill the receive thread: latch INTERNAL
                self.counters["internal_errors"] += 1
                if self.counters["internal_errors"] == 1:
                    log.exception("firmware_sim: internal error handling frame 0x%03X", msg.arbitration_id)
                else:
                    log.error(
                        "firmware_sim: internal error #%d handling frame 0x%03X: %r",
                        self.counters["internal_errors"],
                        msg.arbitration_id,
                        exc,
                    )
                for each in self._node_list:
                    each.internal_error()

    def _since_step(self) -> int:
        """Real time: run the steps due by now, then the time since the last one was due (us,
        0..dt: frames arrive between steps; a node's local time is its own step count plus
        this); lockstep: 0 (the node's own step count)."""
        if self.clock != "realtime":
            return 0
        now = time.monotonic()
        self._run_due(now)
        return round(min(max(now - (self._epoch + (self._steps - 1) * self._dt), 0.0), self._dt) * 1e6)

    def _broadcast(self, kind: str, msg: can.Message, since: int) -> None:
        try:
            frame = self.codec.decode(msg)
        except ProtocolError:
            frame = None  # each node decodes it again and counts the drop itself
        self.engine.broadcast(self._node_list, msg, kind, frame, since)
        # in lockstep a SYNC that passes its checks moves time on (a corrupt one is a lost SYNC,
        # a repeated one no new tick); each node still checks it for itself
        if (
            kind == "sync"
            and self.clock == "lockstep"
            and frame is not None
            and self._sync_check.check(frame)
        ):
            self.advance(self._sync_steps)

    def on_error(self, exc: Exception) -> None:
        """A bus receive error (e.g. the remote server went away): log it once, and after
        BUS_ERRORS_FATAL in a row set `bus_failed` (the CLI then exits 1). Receiving pauses
        BUS_ERROR_PAUSE after each (in real time the steps go on meanwhile)."""
        self._bus_errors += 1
        if self._bus_errors == 1:
            log.error("firmware_sim: bus error: %s", str(exc) or type(exc).__name__)
        if self._bus_errors >= BUS_ERRORS_FATAL:
            self.bus_failed.set()

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            self.counters["tx_errors"] += 1
            count = self.counters["tx_errors"]
            if count in (1, 10, 100) or count % 1000 == 0:
                log.error("firmware_sim: send failed (%d so far): %s", count, exc)

    # -- clocks -----------------------------------------------------------------------------

    def advance(self, steps: int) -> None:
        """Run `steps` control periods on every node (lockstep does this on each SYNC)."""
        with self.lock:
            nodes = self._node_list
            if self.recorder is None:
                self.engine.advance(nodes, steps)
                return
            for _ in range(steps):  # every step recorded
                self.engine.step(nodes)
                self.recorder.sample(nodes)

    def _run_due(self, now: float) -> None:
        """Real time, under the lock: run every step due by `now` (monotonic s); after a stall
        of more than MAX_CATCH_UP steps past the one due on time, the rest of the lost time is
        skipped (counted in `overruns`)."""
        due = int((now - self._epoch) / self._dt) + 1  # steps due by now, in all
        late = due - self._on_time - 1
        if late > MAX_CATCH_UP:
            self.overruns += late - MAX_CATCH_UP
            self._epoch += (late - MAX_CATCH_UP) * self._dt
            due -= late - MAX_CATCH_UP
        if due > self._steps:
            self.advance(due - self._steps)
            self._steps = due

    def _next_on_time(self) -> int:
        """Real time: the next step that must run on time (the steps before it may run late)."""
        return self._steps + self.engine.deferrable_steps(self._node_list, IDLE_WAKE_STEPS)

    def _realtime_loop(self) -> None:
        """Receive until the next step due on time, serve what arrives, run the steps due."""
        retry = 0.0  # monotonic s: no receiving before this, after a bus error
        while self._running.is_set():
            with self.lock:
                self._on_time = self._next_on_time()
                wake = self._epoch + self._on_time * self._dt
            msg = None
            if time.monotonic() < retry:
                time.sleep(max(0.0, min(wake, retry) - time.monotonic()))
            else:
                try:
                    msg = self.bus.recv(max(0.0, wake - time.monotonic()))
                except Exception as exc:  # python-can raises many types; the bus may be gone
                    self.on_error(exc)
                    retry = time.monotonic() + BUS_ERROR_PAUSE
            if msg is not None:
                self.on_message_received(msg)  # runs the steps due by its arrival first
            now = time.monotonic()
            with self.lock:
                if msg is None and now - wake >= 2 * self._dt:
                    self.overruns += 1  # woke more than a whole step after the one due on time
                self._run_due(now)  # also when frames keep coming faster than the steps


class _Receiver(can.Listener):
    """The Notifier's listener: hands every frame and bus error to the runtime."""

    def __init__(self, runtime: FirmwareRuntime):
        self._runtime = runtime

    def on_message_received(self, msg: can.Message) -> None:
        self._runtime.on_message_received(msg)

    def on_error(self, exc: Exception) -> None:
        self._runtime.on_error(exc)
        time.sleep(BUS_ERROR_PAUSE)


def _initial(
    values: Sequence[float] | Mapping[int, float] | None, node_ids: tuple[int, ...]
) -> dict[int, float]:
    """Per-node start extension (m) from None, a sequence in node_ids order or a mapping."""
    if values is None:
        return dict.fromkeys(node_ids, 0.0)
    if isinstance(values, Mapping):
        return {n: float(values.get(n, 0.0)) for n in node_ids}
    values = [float(v) for v in values]
    if len(values) != len(node_ids):
        raise ValueError(f"initial_extensions: expected {len(node_ids)} values, got {len(values)}")
    return dict(zip(node_ids, values))
