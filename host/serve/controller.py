"""The control process's side of `serve`: hold the platform in closed loop and run the moves
clients ask for, one after another, until told to stop.

Every cycle of the closed loop (host.loop.closed_loop) calls `Controller._on_cycle`, which
takes the waiting requests off the channel without blocking, re-checks the motion it was handed
(a move, a trajectory, a wave) a few setpoints a cycle (the web process checked it too, but
nothing the control process sends is taken on trust) and appends it to the Timeline once
checked whole, follows a client's stream of target poses (host.serve.stream), feeds the data
recorder (host.serve.recorder), publishes a status snapshot ten times a second and, while a
dashboard is open, camera pictures three times a second. A stop request,
a fault, a lost camera or a signal ends the loop the way it ends a `run`: the legs stop in a
controlled way. The controller then keeps the bus alive and reports why; nothing moves again
before an `enable` request (a fault) and a new move. `enable` with `open_loop` holds and
moves without the vision correction: the way back after a vision fault.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections import deque
from collections.abc import Iterator

import numpy as np

from host.kinematics import forward_kinematics
from host.loop.closed_loop import ClosedLoop, LoopResult, StopRequested, VisionLost, correction_report
from host.loop.correction import apply_correction
from host.loop.link import CONTROL_PERIOD
from host.reach import Reachability
from host.serve.channel import Channel, recheck_time
from host.serve.pictures import MeasurementTap, picture_message
from host.serve.recorder import TAIL, Recorder
from host.serve.retarget import RETARGETABLE, SPLICE_MARGIN, TOO_LATE, Approach, splice_time
from host.serve.stream import Stream, stream_settings
from host.serve.timeline import Timeline
from host.telemetry.offthread import LogFailed
from host.trajectory import DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY, Trajectory, motion_checks
from protocol.enums import describe_faults, name_of
from stewart_common.errors import InputError, JobError, StewartError

#: Seconds between status snapshots and between camera pictures.
STATUS_PERIOD = 0.1
PICTURE_PERIOD = 0.33
#: Cycle periods kept for the timing statistics (10 s at 200 Hz).
TIMING_WINDOW = 2000
#: Seconds between prunings of the finished moves.
PRUNE_PERIOD = 10.0
#: Setpoints a move's re-check takes per step, and the time (s) a cycle spends on it at most
#: beyond one step: a 1.25 s move with the cameras' views is re-checked in about 7 cycles
#: (0.3-0.5 ms a step on the development machine), well within the lead. A re-check that
#: takes longer than host.serve.channel.recheck_time refuses the motion.
RECHECK_CHUNK = 20
RECHECK_BUDGET = 0.001
#: The longest recording asked for on its own (s).
MAX_RECORD = 3600.0


@dataclasses.dataclass
class _Recheck:
    """A move being re-checked: the request it came in, the move, the earliest timeline time
    (s) it may start, the check's remaining steps, and the wall time (s) it must end by."""

    request: dict
    move: Trajectory
    earliest: float
    steps: Iterator
    deadline: float
    record: dict | None  # {"signals", "rate"}: a recording of the motion, started with it
    at: float | None = None  # a retarget: the timeline time (s) it takes over at


class StopCommand(JobError):
    """A client asked for a stop: the platform was stopped in a controlled way."""


class WebProcessLost(JobError):
    """The web process ended: no client can reach the server, so it stops the platform and
    ends (exit 1) rather than hold with no way to be told anything but a signal."""


class Controller:
    """Serve one rig: `run(stop_signals)` returns the line that says why it ended.
    `model`: what every move is re-checked against (the web process's planner uses the same);
    `pace`: slow a lockstep clock to wall time, so a simulated rig moves in real time;
    `frames`: where the newest camera pair is (`.last`: a FrameTap, a ProcessVision), or None."""

    def __init__(
        self,
        loop: ClosedLoop,
        channel: Channel,
        model: Reachability,
        *,
        pace: bool,
        frames=None,
        on_listening=None,
        web_alive=None,
    ) -> None:
        self.loop, self.manager, self.geometry = loop, loop.manager, loop.geometry
        self.model = model
        self.closed_loop_by_default = loop.settings.closed_loop  # the server's mode: what `enable` holds in
        self.channel = channel
        self.vision = loop.vision
        self.pace = pace
        self.frames = frames
        self.on_listening = on_listening
        self.web_alive = web_alive  # () -> bool, checked with every status; None: not watched
        self.state, self.reason = "starting", ""
        self.log_failure = ""  # why the telemetry stopped, once it has
        self.timeline: Timeline | None = None
        self._result = LoopResult()
        self._arm_requests: list[dict] = [{}]  # arm once at the start
        self._enabled: list[dict] = []  # enable requests answered once the loop holds
        self._recheck: _Recheck | None = None
        self._stop_requests: list[dict] = []
        self._shutdown = False
        self._periods: deque[float] = deque(maxlen=TIMING_WINDOW)
        self._last_wall: float | None = None
        self._next_status = self._next_picture = self._next_prune = 0.0
        self._watched = False  # whether a dashboard is open: camera pictures are made only then
        self._at_stop: dict | None = None  # the last poses held, once stopped
        self._rate_mark = (time.monotonic(), 0, 0)
        self.rates = {"loop": 0.0, "vision": 0.0}
        self._wall_zero: float | None = None  # s, monotonic and the manager's clock when pacing began
        self._clock_zero = 0.0
        self.recorder = loop.recorder = Recorder(channel.publish, has_truth=loop.truth is not None)
        self._stream: Stream | None = None  # the stream open, or coming to rest
        self._stream_timeout = 0.0
        self._last_point = 0.0  # wall time (s) the newest point of the stream came
        self._stream_numbers = itertools.count(1)
        self._closing: list[dict] = []  # close requests, answered once the stream is at rest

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
                self._drain_vision()
                self._between_cycles()

    def _drain_vision(self) -> None:
        """While stopped, take what vision delivers and drop it, as the loop would take it: the
        camera stays current (else an enable waits while a simulated camera renders every pair
        missed meanwhile, and a vision process's results pile up)."""
        if self.vision is not None:
            self.vision.publish_extensions(self.manager.extensions())
            self.vision.poll()

    def _arm_and_run(self, stop_signals) -> None:
        requests, self._arm_requests = self._arm_requests, []
        closed_loop = self.closed_loop_by_default and not requests[-1].get("open_loop")
        self._result = LoopResult()
        try:
            self.manager.clear_faults()
            here = forward_kinematics(
                self.geometry, self.geometry.leg_length_at_zero + np.array(self.manager.extensions())
            ).pose
            self.loop.settings = dataclasses.replace(self.loop.settings, closed_loop=closed_loop)
            # hold the desired pose that commands where the legs are: with the correction in
            # force in closed loop, as it is in open loop
            self.timeline = Timeline(
                apply_correction(here, -self.loop.corrector.applied) if closed_loop else here
            )
            self.loop.forget_setpoints()
            self.manager.enable()
        except StewartError as exc:
            self._stopped("fault", str(exc))
            for request in requests:
                self.channel.reply(request, error=exc)
            return
        self.state, self.reason = "holding", ""
        self._enabled = requests  # answered by the first cycle of the loop: the state reached
        try:
            # record_from inf: a day of serving keeps no list of the truth's errors
            self.loop.run(self.timeline, math.inf, stop_signals=stop_signals, on_cycle=self._on_cycle)
        except WebProcessLost:
            raise
        except StopCommand as exc:
            self._stopped("stopped", str(exc))
        except StopRequested as exc:
            self._stopped("stopped", str(exc))
        except LogFailed as exc:
            self.loop.telemetry, self.log_failure = None, str(exc)
            self._stopped(
                "fault", f"{exc}; the platform was stopped and serves on without logs after an enable"
            )
        except VisionLost as exc:
            self._stopped("fault", f"{exc}; `stewart-host enable --open-loop` holds and moves without vision")
        except StewartError as exc:
            self._stopped("fault", str(exc))
        for request in self._stop_requests:
            self.channel.reply(request, self._summary())
        self._stop_requests = []

    def _stopped(self, state: str, reason: str) -> None:
        self.state, self.reason = state, reason
        if self.timeline is not None and self._result.last_desired is not None:  # the loop ran
            self._at_stop = {
                "t": self.manager.clock.now(),
                "desired": _listed(self._result.last_desired),
                "measured": _listed(self._result.last_measured),
            }
        self.timeline = None
        refused = JobError(f"platform {state}: {reason}")
        for request in self._enabled:
            self.channel.reply(request, error=refused)
        self._enabled = []
        if self._recheck is not None:
            self.channel.reply(self._recheck.request, error=refused)
            self._recheck = None
        self.recorder.stop_all(str(refused))
        if self._stream is not None:
            self._end_stream(self._stream, str(refused), refused.exit_status)
            self._forget_stream(self._stream, refused)
        self._publish_status()

    # -- every cycle -------------------------------------------------------------------------

    def _on_cycle(self, result: LoopResult) -> None:
        self._result = result
        if self.timeline is not None:
            self.state = "moving" if self.timeline.moving_at(self._tau()) else "holding"
        if self._enabled:
            self._publish_status()
            for request in self._enabled:
                self.channel.reply(request, self._summary())
            self._enabled = []
        self._between_cycles()
        if self._recheck is not None:
            self._advance_recheck(self._recheck)
        if self._stream is not None:
            self._watch_stream(self._stream)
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
        if self._watched and wall >= self._next_picture:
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
                self._require_no_stream()
                self.channel.reply(request, {"pose": timeline.end.tolist(), "sequence": timeline.sequence})
            elif op == "append":
                self._append(request)
            elif op == "splice":
                self._splice_base(request)
            elif op == "watch":
                self._watched = bool(request.get("pictures"))
            elif op == "record":
                self._record(request)
            elif op == "stream_open":
                self._open_stream(request)
            elif op == "stream_point":
                self._stream_point(request)
            elif op == "stream_close":
                self._close_stream(request)
            elif op == "stop":
                self._shutdown = self._shutdown or bool(request.get("shutdown"))
                if self.timeline is None:
                    self.channel.reply(request, self._summary())
                else:
                    self._stop_requests.append(request)
            elif op == "enable":
                if self.timeline is None:
                    self._arm_requests.append(request)
                elif bool(request.get("open_loop")) and self.loop.settings.closed_loop:
                    raise JobError(
                        "enable --open-loop: the platform is held in closed loop; stop it first "
                        "(stewart-host stop --keep-serving)"
                    )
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

    def _require_no_stream(self) -> None:
        if self._stream is not None:
            raise JobError(
                f"stream {self._stream.number} is "
                + ("open: close it first" if not self._stream.ended else "coming to rest: wait for it")
            )

    def _earliest(self) -> float:
        """The first point not yet planned (timeline s): a new motion starts there, from rest."""
        return self._tau() + self.manager.lead + 2 * CONTROL_PERIOD

    def _append(self, request: dict) -> None:
        """Take a motion to re-check; it is appended (and the request answered) once checked."""
        timeline = self._require_armed()
        self._require_no_stream()
        if request.get("sequence") != timeline.sequence or self._recheck is not None:
            raise JobError("move: another move was planned meanwhile; plan it again")
        move = request.get("move")
        if not isinstance(move, Trajectory):
            raise InputError("move: expected a trajectory")
        record = request.get("record")
        if record is not None:  # a bad recording is refused before the move is taken
            self.recorder.check(record.get("signals"), record.get("rate"), move.duration + TAIL)
        at = request.get("at")
        if at is not None:
            self._check_takeover(timeline, move, at)
        steps = motion_checks(self.model, move, chunk=RECHECK_CHUNK)
        deadline = time.monotonic() + recheck_time(move.duration)
        self._recheck = _Recheck(request, move, self._earliest(), steps, deadline, record, at)

    def _splice_base(self, request: dict) -> None:
        """Where a retarget asked for now would take over, `margin` s after the first point not
        yet planned: {"at" (timeline s), "previous" and "pose" (the setpoints one control
        period before and at it), "sequence"}."""
        timeline = self._require_armed()
        self._require_no_stream()
        if self._recheck is not None:
            raise JobError("move: another move is being checked; plan it again")
        at = splice_time(self._earliest(), request.get("margin", SPLICE_MARGIN))
        self._require_retargetable(timeline, at)
        previous, pose = timeline.sample_many(np.array([at - CONTROL_PERIOD, at]))
        self.channel.reply(
            request,
            {
                "at": at,
                "previous": previous.tolist(),
                "pose": pose.tolist(),
                "sequence": timeline.sequence,
            },
        )

    def _require_retargetable(self, timeline: Timeline, at: float) -> None:
        for piece in timeline.running_from(at):
            if piece.source not in RETARGETABLE:
                raise JobError(
                    f"move: retarget: {piece.source} is running and runs to its end; wait for it or stop it"
                )

    def _check_takeover(self, timeline: Timeline, move, at) -> None:
        """A retarget must take over exactly where and as fast as this process's timeline is at
        `at` (what the re-check then sees across the junction), and only from a move."""
        if not isinstance(move, Approach) or isinstance(at, bool) or not isinstance(at, (int, float)):
            raise InputError("move: a retarget expects an approach and the time it takes over at")
        self._require_retargetable(timeline, at)
        expected = timeline.sample_many(np.array([at - CONTROL_PERIOD, at]))
        given = move.sample_many(np.array([-CONTROL_PERIOD, 0.0]))
        if not np.allclose(given, expected, rtol=0.0, atol=1e-12):
            raise InputError(f"move: a retarget does not take over where the platform is at t={at:.3f} s")

    def _advance_recheck(self, pending: _Recheck) -> None:
        """Run the re-check for up to RECHECK_BUDGET s; append the move once it passed whole."""
        deadline = time.perf_counter() + RECHECK_BUDGET
        try:
            while True:
                next(pending.steps)
                if time.monotonic() > pending.deadline:
                    raise InputError(
                        f"move: lasts {pending.move.duration:g} s, more than the control process can check "
                        f"in {recheck_time(pending.move.duration):g} s; split it"
                    )
                if time.perf_counter() >= deadline:
                    return
        except StopIteration:
            pass
        except InputError as exc:
            self._recheck = None
            self.channel.reply(pending.request, error=InputError(f"refused by the control process: {exc}"))
            return
        self._recheck = None
        try:
            timeline = self._require_armed()  # a stop may have come during the re-check
            if pending.record is not None:  # recordings may have filled the recorder meanwhile
                self.recorder.check(pending.record.get("signals"), pending.record.get("rate"), 0.0)
            if pending.at is None:
                start = timeline.append(pending.move, max(pending.earliest, self._earliest()))
            elif pending.at < self._earliest() - 1e-9:
                raise JobError(f"{TOO_LATE} at t={pending.at:.3f} s; plan it again")
            else:
                timeline.splice(pending.move, pending.at)
                start = pending.at
        except StewartError as exc:
            self.channel.reply(pending.request, error=exc)
            return
        self.state = "moving"
        answer: dict[str, object] = {
            "start_in": start - self._tau(),
            "start": start,
            "duration": float(pending.move.duration),
            "sequence": timeline.sequence,
        }
        if pending.record is not None:
            recording = self.recorder.start(
                pending.record.get("signals"),
                pending.record.get("rate"),
                start,
                start + pending.move.duration + TAIL,
            )
            answer["recording"] = recording.describe()
        self.channel.reply(pending.request, answer)

    # -- the data recorder and streams -----------------------------------------------------------

    def _record(self, request: dict) -> None:
        """A recording of `duration` s from now: answered at once with its number and columns."""
        self._require_armed()
        duration = request.get("duration")
        if (
            isinstance(duration, bool)
            or not isinstance(duration, (int, float))
            or not 0 < duration <= MAX_RECORD
        ):
            raise InputError(f"duration: expected (0, {MAX_RECORD:g}] s, got {duration!r}")
        first = self._tau() + CONTROL_PERIOD  # this cycle's row is written already
        recording = self.recorder.start(request.get("signals"), request.get("rate"), first, first + duration)
        self.channel.reply(request, recording.describe())

    def _open_stream(self, request: dict) -> None:
        """A stream from where the timeline comes to rest, after the moves queued."""
        timeline = self._require_armed()
        self._require_no_stream()
        if self._recheck is not None:
            raise JobError("stream: a move is being checked; open the stream once it is queued")
        rate, timeout = stream_settings(request.get("rate"), request.get("timeout"))
        scale = request.get("scale", 1.0)
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale <= 1:
            raise InputError(f"scale: expected a share (0, 1] of the fastest motion, got {scale!r}")
        stream = Stream(
            next(self._stream_numbers),
            timeline.end,
            self.model,
            np.array(DEFAULT_MAX_VELOCITY) * scale,
            np.array(DEFAULT_MAX_ACCELERATION) * scale,
        )
        start = timeline.append(stream, self._earliest(), grid=CONTROL_PERIOD)
        self._stream, self._stream_timeout, self._last_point = stream, timeout, time.monotonic()
        self.state = "moving"
        self.channel.reply(
            request,
            {"stream": stream.number, "start_in": start - self._tau(), "rate": rate, "timeout": timeout},
        )

    def _stream_point(self, request: dict) -> None:
        """A target for the open stream; one out of reach ends it (the web process checked it
        too). Points of a stream that ended meanwhile are dropped: its client is told why."""
        stream = self._stream
        if stream is None or stream.ended or request.get("stream") != stream.number:
            return
        self._last_point = time.monotonic()
        try:
            stream.point(request["pose"])
        except InputError as exc:
            self._end_stream(stream, f"refused by the control process: {exc}", exc.exit_status)

    def _close_stream(self, request: dict) -> None:
        """Its client closes it, or the web process ends it (`reason`, `status`: a point out of
        reach); a close request with an id is answered once the stream is at rest."""
        stream = self._stream
        if stream is None or request.get("stream") != stream.number:
            raise JobError(f"stream {request.get('stream')}: not open")
        if not stream.ended:
            self._end_stream(stream, request.get("reason", "closed by its client"), request.get("status", 0))
        if "id" in request:
            self._closing.append(request)

    def _watch_stream(self, stream: Stream) -> None:
        """Once a cycle: end a stream whose client has gone quiet; answer the close requests
        once it has come to rest."""
        quiet = time.monotonic() - self._last_point
        if not stream.ended and quiet > self._stream_timeout:
            self._end_stream(
                stream,
                f"no point for {quiet:.2f} s (timeout {self._stream_timeout:g} s): stopped at the last point",
                JobError.exit_status,
            )
        if stream.at_rest:
            self._forget_stream(stream, None)

    def _end_stream(self, stream: Stream, reason: str, status: int) -> None:
        """No more points: the stream comes to rest at its last target; its client is told why
        and the exit status its next point gets (0: it closed the stream itself)."""
        stream.finish(reason)
        self.channel.publish("stream_end", {"stream": stream.number, "reason": reason, "status": status})

    def _forget_stream(self, stream: Stream, error: StewartError | None) -> None:
        """The stream is at rest (or the platform stopped: `error`): answer who closed it."""
        self._stream = None
        for request in self._closing:
            if error is None:
                self.channel.reply(
                    request, {"stream": stream.number, "reason": stream.ended, "points": stream.points}
                )
            else:
                self.channel.reply(request, error=error)
        self._closing = []

    # -- status -----------------------------------------------------------------------------

    def _summary(self) -> dict:
        return {
            "state": self.state,
            "reason": self.reason,
            "loop": "closed" if self.loop.settings.closed_loop else "open",
        }

    def snapshot(self) -> dict:
        """The status clients see (home convention poses, m and rad; extensions m)."""
        manager, result = self.manager, self._result
        timeline = self.timeline
        armed = timeline is not None
        effect = self.loop.history.at(manager.clock.now()) if armed else None
        commanded = effect[0].tolist() if effect is not None else None
        commanded_extensions = effect[2].tolist() if effect is not None else [None] * 6
        following = (
            result.last_following if armed and result.last_following is not None else np.full(6, np.nan)
        )
        legs = []
        for node, command, lag in zip(manager.node_ids, commanded_extensions, following):
            view = manager.nodes[node]
            legs.append(
                {
                    "node": node,
                    "state": name_of(view.state) if view.state is not None else "UNKNOWN",
                    "extension": _number(view.position),
                    "commanded": command,
                    "following_error": _number(lag),
                    "faults": describe_faults(view.faults) if view.faults else "",
                }
            )
        periods = np.array(self._periods) * 1e3 if self._periods else np.zeros(1)
        self._update_rates()
        now, exposed = manager.clock.now(), result.last_measured_at
        return {
            "t": now,
            **self._summary(),
            "desired": _listed(result.last_desired) if armed else None,
            "measured": _listed(result.last_measured) if armed else None,
            "at_stop": None if armed else self._at_stop,
            "measured_age": now - exposed if armed and exposed is not None else None,
            "at_rest_for": max(0.0, self._tau() - timeline.end_time) if timeline is not None else 0.0,
            "vision_timeout": self.loop.settings.vision_timeout,
            "commanded": commanded,
            "legs": legs,
            "rates": dict(self.rates),
            "timing": {
                "period_ms_p50": float(np.percentile(periods, 50)),
                "period_ms_p99": float(np.percentile(periods, 99)),
                "period_ms_max": float(periods.max()),
                "cycles": manager.cycles,
            },
            "moving_for": self._moving_for(),
            "sequence": timeline.sequence if timeline is not None else None,
            "vision_failure": getattr(self.vision, "last_failure", "") or "",
            "correction": correction_report(self.loop, result) if armed else None,
            "log_failure": self.log_failure,
            "simulated": self.loop.truth is not None,
            "stream": self._stream_status(),
            "recordings": [recording.number for recording in self.recorder.active],
        }

    def _moving_for(self) -> float | None:
        """Seconds until the motions queued end; None while a stream goes on (no end known)."""
        if self.timeline is None:
            return 0.0
        left = self.timeline.end_time - self._tau()
        return max(0.0, left) if math.isfinite(left) else None

    def _stream_status(self) -> dict | None:
        stream = self._stream
        if stream is None:
            return None
        return {
            "stream": stream.number,
            "points": stream.points,
            "since_point": time.monotonic() - self._last_point,
            "timeout": self._stream_timeout,
            "ended": stream.ended,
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


def _listed(pose) -> list | None:
    return None if pose is None else np.asarray(pose, dtype=float).tolist()


def _number(value: float):
    return float(value) if np.isfinite(value) else None
