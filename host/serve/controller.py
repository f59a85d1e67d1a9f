"""The control process's side of `serve`: hold the platform in closed loop and run the moves
clients ask for, one after another, until told to stop.

Every cycle of the closed loop (host.loop.closed_loop) calls `Controller._on_cycle`, which
takes the waiting requests off the channel without blocking, appends checked moves to the
Timeline, publishes a status snapshot ten times a second and camera pictures three times a
second. A stop request, a fault, a lost camera or a signal ends the loop the way it ends a
`run`: the legs stop in a controlled way. The controller then keeps the bus alive and
reports why; nothing moves again before an `enable` request (a fault) and a new move.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from host.kinematics import forward_kinematics
from host.loop.closed_loop import ClosedLoop, LoopResult, StopRequested
from host.loop.correction import apply_correction
from host.loop.link import CONTROL_PERIOD
from host.serve.channel import Channel
from host.serve.pictures import MeasurementTap, picture_message
from host.serve.timeline import Timeline
from protocol.enums import describe_faults, name_of
from stewart_common.errors import InputError, JobError, StewartError

#: Seconds between status snapshots and between camera pictures.
STATUS_PERIOD = 0.1
PICTURE_PERIOD = 0.33
#: Cycle periods kept for the timing statistics (10 s at 200 Hz).
TIMING_WINDOW = 2000
#: Seconds between prunings of the finished moves.
PRUNE_PERIOD = 10.0


class StopCommand(JobError):
    """A client asked for a stop: the platform was stopped in a controlled way."""


class WebProcessLost(JobError):
    """The web process ended: no client can reach the server, so it stops the platform and
    ends (exit 1) rather than hold with no way to be told anything but a signal."""


class Controller:
    """Serve one rig: `run(stop_signals)` returns the line that says why it ended.
    `pace`: slow a lockstep clock to wall time, so a simulated rig moves in real time;
    `frames`: where the newest camera pair is (`.last`: a FrameTap, a ProcessVision), or None."""

    def __init__(
        self,
        loop: ClosedLoop,
        channel: Channel,
        *,
        pace: bool,
        frames=None,
        on_listening=None,
        web_alive=None,
    ) -> None:
        self.loop, self.manager, self.geometry = loop, loop.manager, loop.geometry
        self.channel = channel
        self.vision = loop.vision
        self.pace = pace
        self.frames = frames
        self.on_listening = on_listening
        self.web_alive = web_alive  # () -> bool, checked with every status; None: not watched
        self.state, self.reason = "starting", ""
        self.timeline: Timeline | None = None
        self._result = LoopResult()
        self._arm_requests: list[dict] = [{}]  # arm once at the start
        self._stop_requests: list[dict] = []
        self._shutdown = False
        self._periods: deque[float] = deque(maxlen=TIMING_WINDOW)
        self._last_wall: float | None = None
        self._next_status = self._next_picture = self._next_prune = 0.0
        self._rate_mark = (time.monotonic(), 0, 0)
        self.rates = {"loop": 0.0, "vision": 0.0}
        self._wall_zero: float | None = None  # s, monotonic and the manager's clock when pacing began
        self._clock_zero = 0.0

    # -- the outer loop ----------------------------------------------------------------------

    def run(self, stop_signals) -> str:
        """Arm, hold and move until a client's stop with shutdown, or a signal."""
        while True:
            if stop_signals.received:
                return f"{stop_signals.received} received: platform stopped"
            if self._shutdown:
                return "stopped by a client: platform stopped"
            if self._arm_requests:
                self._arm_and_run(stop_signals)
            else:
                self.manager.idle_cycle()
                self._between_cycles()

    def _arm_and_run(self, stop_signals) -> None:
        requests, self._arm_requests = self._arm_requests, []
        try:
            self.manager.clear_faults()
            here = forward_kinematics(
                self.geometry, self.geometry.leg_length_at_zero + np.array(self.manager.extensions())
            ).pose
            # hold the desired pose that the correction in force commands to where the legs are
            self.timeline = Timeline(apply_correction(here, -self.loop.corrector.applied))
            self.loop.forget_setpoints()
            self.manager.enable()
        except StewartError as exc:
            self._stopped("fault", str(exc))
            for request in requests:
                self.channel.reply(request, error=exc)
            return
        self.state, self.reason = "holding", ""
        for request in requests:
            self.channel.reply(request, self._summary())
        try:
            self._result = LoopResult()
            self.loop.run(self.timeline, stop_signals=stop_signals, on_cycle=self._on_cycle)
        except WebProcessLost:
            raise
        except StopCommand as exc:
            self._stopped("stopped", str(exc))
        except StopRequested as exc:
            self._stopped("stopped", str(exc))
        except StewartError as exc:
            self._stopped("fault", str(exc))
        for request in self._stop_requests:
            self.channel.reply(request, self._summary())
        self._stop_requests = []

    def _stopped(self, state: str, reason: str) -> None:
        self.state, self.reason = state, reason
        self.timeline = None
        self._publish_status()

    # -- every cycle -------------------------------------------------------------------------

    def _on_cycle(self, result: LoopResult) -> None:
        self._result = result
        if self.timeline is not None:
            self.state = "moving" if self.timeline.moving_at(self._tau()) else "holding"
        self._between_cycles()
        if self._stop_requests:
            raise StopCommand("stopped by a client: platform stopped")

    def _between_cycles(self) -> None:
        """The work of every cycle, armed or not: pacing, timing, requests, publishing."""
        wall = time.monotonic()
        if self.pace:
            self._pace_to_wall_time()
        if self._last_wall is not None:
            self._periods.append(wall - self._last_wall)
        self._last_wall = wall
        for request in self.channel.take():
            self._handle(request)
        if wall >= self._next_status:
            self._next_status = wall + STATUS_PERIOD
            if self.web_alive is not None and not self.web_alive():
                raise WebProcessLost(
                    "the web process ended (no client can reach the server): platform stopped"
                )
            self._publish_status()
        if wall >= self._next_picture:
            self._next_picture = wall + PICTURE_PERIOD
            message = (
                picture_message(self.frames, self.vision) if isinstance(self.vision, MeasurementTap) else None
            )
            if message is not None:
                self.channel.publish("pictures", message)
        if wall >= self._next_prune and self.timeline is not None:
            self._next_prune = wall + PRUNE_PERIOD
            self.timeline.forget_before(self._tau())

    def _pace_to_wall_time(self) -> None:
        now = self.manager.clock.now()
        if self._wall_zero is None:
            self._wall_zero, self._clock_zero = time.monotonic(), now
        ahead = (now - self._clock_zero) - (time.monotonic() - self._wall_zero)
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -1.0:  # a second behind (a slow machine): do not rush to catch up
            self._wall_zero, self._clock_zero = time.monotonic(), now

    def _tau(self) -> float:
        """The timeline's time now (s)."""
        return self.manager.clock.now() - self.loop.origin

    # -- requests ------------------------------------------------------------------------------

    def _handle(self, request: dict) -> None:
        op = request.get("op")
        try:
            if op == "listening":
                if self.on_listening is not None:
                    self.on_listening(request["port"])
            elif op == "base":
                timeline = self._require_armed()
                self.channel.reply(request, {"pose": timeline.end.tolist(), "sequence": timeline.sequence})
            elif op == "append":
                self.channel.reply(request, self._append(request))
            elif op == "stop":
                self._shutdown = self._shutdown or bool(request.get("shutdown"))
                if self.timeline is None:
                    self.channel.reply(request, self._summary())
                else:
                    self._stop_requests.append(request)
            elif op == "enable":
                if self.timeline is None:
                    self._arm_requests.append(request)
                else:
                    self.channel.reply(request, self._summary())
            else:
                raise InputError(f"op: unknown request {op!r}")
        except StewartError as exc:
            self.channel.reply(request, error=exc)

    def _require_armed(self) -> Timeline:
        """The timeline moves are added to; JobError while the platform is stopped or stopping."""
        if self.timeline is None or self._stop_requests:
            raise JobError(
                f"platform {self.state}"
                + (f" ({self.reason})" if self.reason else "")
                + ": moves are refused until `stewart-host enable`"
            )
        return self.timeline

    def _append(self, request: dict) -> dict:
        timeline = self._require_armed()
        if request.get("sequence") != timeline.sequence:
            raise JobError("move: another move was planned meanwhile; plan it again")
        # the first point not yet planned: the move starts there, from rest
        earliest = self._tau() + self.manager.lead + 2 * CONTROL_PERIOD
        start = timeline.append(request["move"], earliest)
        self.state = "moving"
        return {
            "start_in": start - self._tau(),
            "duration": float(request["move"].duration),
            "sequence": timeline.sequence,
        }

    # -- status -----------------------------------------------------------------------------

    def _summary(self) -> dict:
        return {"state": self.state, "reason": self.reason}

    def snapshot(self) -> dict:
        """The status clients see (home convention poses, m and rad; extensions m)."""
        manager, result = self.manager, self._result
        timeline = self.timeline
        armed = timeline is not None
        effect = self.loop.history.at(manager.clock.now()) if armed else None
        commanded = effect[0].tolist() if effect is not None else None
        commanded_extensions = effect[2].tolist() if effect is not None else [None] * 6
        legs = []
        for node, command in zip(manager.node_ids, commanded_extensions):
            view = manager.nodes[node]
            legs.append(
                {
                    "node": node,
                    "state": name_of(view.state) if view.state is not None else "UNKNOWN",
                    "extension": _number(view.position),
                    "commanded": command,
                    "following_error": _number(view.following_error),
                    "faults": describe_faults(view.faults) if view.faults else "",
                }
            )
        periods = np.array(self._periods) * 1e3 if self._periods else np.zeros(1)
        self._update_rates()
        return {
            "t": manager.clock.now(),
            "state": self.state,
            "reason": self.reason,
            "desired": result.last_desired.tolist() if armed and result.last_desired is not None else None,
            "measured": result.last_measured.tolist() if armed and result.last_measured is not None else None,
            "commanded": commanded,
            "legs": legs,
            "rates": dict(self.rates),
            "timing": {
                "period_ms_p50": float(np.percentile(periods, 50)),
                "period_ms_p99": float(np.percentile(periods, 99)),
                "period_ms_max": float(periods.max()),
                "cycles": manager.cycles,
            },
            "moving_for": max(0.0, timeline.end_time - self._tau()) if timeline is not None else 0.0,
            "sequence": timeline.sequence if timeline is not None else None,
            "vision_failure": getattr(self.vision, "last_failure", "") or "",
        }

    def _update_rates(self) -> None:
        wall, cycles, measurements = time.monotonic(), self.manager.cycles, self._result.measurements
        then, cycles_then, measurements_then = self._rate_mark
        if wall - then >= 1.0:
            self.rates = {
                "loop": (cycles - cycles_then) / (wall - then),
                "vision": max(0, measurements - measurements_then) / (wall - then),
            }
            self._rate_mark = (wall, cycles, measurements)

    def _publish_status(self) -> None:
        self.channel.publish("status", self.snapshot())


def _number(value: float):
    return float(value) if np.isfinite(value) else None
