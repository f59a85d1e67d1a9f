"""The HTTP API and the dashboard's stream (FastAPI on uvicorn, 127.0.0.1 only). Every
/api/ route needs the server's token (`Authorization: Bearer TOKEN`; the stream takes
`?token=`); a request for another host than 127.0.0.1/localhost is refused. Errors are
{"error": one line, "status": 1 or 2} with HTTP 409 (the job failed) or 400 (bad input).
Poses are {"x", .., "theta", "frame"} (m, rad); docs/serve.md lists the routes."""

from __future__ import annotations

import asyncio
import secrets
import threading
import time
from pathlib import Path

import numpy as np
from fastapi import (
    Body,
    Depends,
    FastAPI,
    HTTPException,
    Query,
    Request,
    WebSocket,
    WebSocketDisconnect,
)
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.middleware.trustedhost import TrustedHostMiddleware

from host.serve.channel import REPLY_TIMEOUT, recheck_time
from host.serve.planner import HOME, Planner, parse_pose, pose_dict, velocity_scale
from host.serve.recordings import page_json
from host.serve.retarget import MAX_SPLICE_MARGIN, SPLICE_MARGIN, TOO_LATE
from host.serve.stream import TIMEOUT as STREAM_TIMEOUT
from stewart_common.errors import InputError, JobError, StewartError

STATIC = Path(__file__).with_name("static")
ALLOWED_HOSTS = ["127.0.0.1", "localhost"]
#: Longest wait a client may ask for (s).
MAX_WAIT = 3600.0
#: Waves whose plans are kept for reading their response (the newest).
WAVES_KEPT = 16
#: Signals a wave records for its response: the measured pose with its exposure, the desired
#: pose, and the true pose in simulation.
WAVE_SIGNALS = ["desired", "measured"]


def status_in(status: dict | None, planner: Planner, frame: str) -> dict:
    """A control-process snapshot with its poses in `frame` (pose dicts naming it), those of
    `at_stop` (the last held before a stop) too."""
    if status is None:
        raise JobError("the control process has not reported yet")
    view = dict(status)
    for key in ("desired", "measured", "commanded"):
        view[key] = pose_dict(planner.from_home(status[key], frame), frame)
    if status.get("at_stop") is not None:
        view["at_stop"] = {
            **status["at_stop"],
            **{
                key: pose_dict(planner.from_home(status["at_stop"][key], frame), frame)
                for key in ("desired", "measured")
            },
        }
    return view


def measured_at_rest(status: dict) -> bool:
    """Whether the newest measurement in a holding status was exposed after the platform came
    to rest, or the wait for one is over (the loop's vision timeout: beyond it closed loop
    faults, open loop reports a measurement older than the rest, `measured_age`)."""
    age = status["measured_age"]
    return (age is not None and age < status["at_rest_for"]) or status["at_rest_for"] > status[
        "vision_timeout"
    ]


def _field(body: dict, name: str, kind, default=None):
    """body[name] (or `default`) if it is a `kind` (bool, str, or (int, float) for a number);
    InputError naming the field otherwise."""
    value = body.get(name, default)
    if value is not None and (not isinstance(value, kind) or (kind is not bool and isinstance(value, bool))):
        expected = {bool: "true or false", str: "a name"}.get(kind, "a number")
        raise InputError(f"{name}: expected {expected}, got {value!r}")
    return value


def _record_field(body: dict) -> dict | None:
    """body["record"]: None or false (no recording), true (every signal at the control rate)
    or {"signals"?, "rate"?} (the control process checks them)."""
    value = body.get("record")
    if value is None or value is False:
        return None
    if value is True:
        return {}
    if not isinstance(value, dict) or set(value) - {"signals", "rate"}:
        raise InputError(f'record: expected true or {{"signals", "rate"}}, got {value!r}')
    return value


def make_app(bridge, planner: Planner, token: str) -> FastAPI:
    """The application for one server: `bridge` to the control process (host.serve.web)."""
    app = FastAPI(title="stewart-host serve", docs_url=None, redoc_url=None, openapi_url=None)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=ALLOWED_HOSTS)
    moving = threading.Lock()  # one move planned at a time
    rest: dict = {}  # where the last move queued by this process ends, and the timeline's count of moves then
    waves: dict[int, tuple] = {}  # recording number -> (WavePlan, the motion's start s), the newest
    streams: dict[int, dict] = {}  # stream number -> {"frame", "points"}
    watchers = 0  # the dashboards' streams open (counted on the event loop's thread)

    def watching(change: int) -> None:
        """A dashboard's stream opened (+1) or closed (-1): the control process makes camera
        pictures only while one is open, and a picture from before is not shown again."""
        nonlocal watchers
        watchers += change
        if not watchers:
            bridge.pictures = None
        bridge.send("watch", pictures=watchers > 0)

    def hand_over(motion, sequence: int, record: dict | None, **extra) -> dict:
        """Give the control process a checked motion planned on its timeline's `sequence`;
        its answer with "motion": the trajectory. Called holding `moving`."""
        if record is not None:
            extra["record"] = record
        result = bridge.call(
            "append",
            reply_within=recheck_time(motion.duration) + REPLY_TIMEOUT,
            move=motion,
            sequence=sequence,
            **extra,
        )
        rest.update(pose=motion.end.tolist(), sequence=result["sequence"])
        return {**result, "motion": motion}

    def append(plan, record: dict | None = None) -> dict:
        """Plan a motion from where the platform comes to rest (`plan(start pose)` -> a
        trajectory, checked) and hand it to the control process. Planned from where the last
        motion queued here ends (one hop to the control process) unless the timeline changed
        meanwhile."""

        def queue(base: dict) -> dict:
            return hand_over(plan(np.array(base["pose"])), base["sequence"], record)

        with moving:
            if rest:
                known = dict(rest)
                rest.clear()
                try:
                    return queue(known)
                except StewartError:
                    pass  # the timeline changed meanwhile (a stop, an enable): plan from what it says
            return queue(bridge.call("base"))

    def retarget(pose, frame: str, relative: bool, velocity, record: dict | None) -> dict:
        """A move that replaces the motion in progress (host.serve.retarget) rather than
        queuing after it: planned from where the control process says it would take over."""
        with moving:
            rest.clear()
            margin = SPLICE_MARGIN
            while True:
                splice = bridge.call("splice", margin=margin)
                approach, goal = planner.retarget(splice, pose, frame, relative, velocity)
                try:
                    result = hand_over(approach, splice["sequence"], record, at=splice["at"])
                    break
                except JobError as exc:  # checked too late on a loaded machine: more margin
                    if not str(exc).startswith(TOO_LATE) or 2 * margin > MAX_SPLICE_MARGIN:
                        raise
                    margin *= 2
        return {**_answer(result), "goal": pose_dict(goal, frame)}

    def authorised(request: Request) -> None:
        given = request.headers.get("authorization", "")
        if not secrets.compare_digest(given.encode(), f"Bearer {token}".encode()):
            raise HTTPException(401, "missing or wrong token (see the server file)")

    @app.exception_handler(StewartError)
    def stewart_error(_request, exc: StewartError):
        return JSONResponse(
            {"error": str(exc), "status": exc.exit_status}, status_code=400 if exc.exit_status == 2 else 409
        )

    @app.exception_handler(HTTPException)
    def http_error(_request, exc: HTTPException):
        return JSONResponse({"error": str(exc.detail), "status": 1}, status_code=exc.status_code)

    @app.exception_handler(RequestValidationError)
    def bad_request(_request, exc: RequestValidationError):
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(
            str(part) for part in first.get("loc", ()) if part != "body" and not isinstance(part, int)
        )
        return JSONResponse(
            {"error": f"{where or 'body'}: {first.get('msg', 'invalid')}", "status": 2}, status_code=400
        )

    @app.get("/", include_in_schema=False)
    def dashboard():
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    api = [Depends(authorised)]

    @app.get("/api/status", dependencies=api)
    def status(frame: str = Query(HOME)):
        return {**status_in(bridge.status, planner, frame), "frames": planner.frames()}

    @app.post("/api/move", dependencies=api)
    def move(body: dict = Body(...)):
        pose, frame = parse_pose(body.get("pose"))
        relative = _field(body, "relative", bool, False)
        if _field(body, "retarget", bool, False):
            return retarget(pose, frame, relative, body.get("velocity"), _record_field(body))

        goal = {}

        def plan(start):
            goal["pose"] = planner.from_home(start, frame) + pose if relative else pose
            return planner.plan(start, planner.to_home(goal["pose"], frame), body.get("velocity"))

        result = append(plan, _record_field(body))
        return {**_answer(result), "goal": pose_dict(goal["pose"], frame)}

    @app.post("/api/trajectory", dependencies=api)
    def trajectory(body: dict = Body(...)):
        path = planner.trajectory(body)
        result = append(lambda start: planner.lead_in(start, path), _record_field(body))
        return {**_answer(result), "lead_in": result["motion"].lead_time}

    @app.post("/api/wave", dependencies=api)
    def wave(body: dict = Body(...)):
        planned = {}

        def plan(start):
            motion, planned["wave"] = planner.wave(start, body)
            return motion

        asked = _record_field(body)
        if asked is not None and "rate" in asked:
            raise InputError(
                "record.rate: a wave records at the control rate (its response needs every measurement)"
            )
        simulated = bool(bridge.status and bridge.status.get("simulated"))
        needed = WAVE_SIGNALS + (["true"] if simulated else [])
        if asked is None:  # only what its response needs
            signals: list[str] | None = needed
        else:  # what was asked (every signal: none named) and what the response needs
            signals = list(asked["signals"]) + needed if asked.get("signals") else None
        result = append(plan, {"signals": signals})
        number = result["recording"]["recording"]
        waves[number] = (planned["wave"], result["start"])
        while len(waves) > WAVES_KEPT:
            del waves[min(waves)]
        return {**_answer(result), "lead_in": planned["wave"].lead_time, "wave": number}

    @app.get("/api/waves/{number}", dependencies=api)
    def wave_response(number: int, wait: float = Query(0.0)):
        if number not in waves:
            raise InputError(f"wave: no wave {number} (kept: {', '.join(map(str, waves)) or 'none'})")
        if not 0 <= wait <= MAX_WAIT:
            raise InputError(f"wait: expected 0..{MAX_WAIT:g} s, got {wait}")
        recording = bridge.recordings.wait(number, wait)
        if recording.reason:
            raise JobError(f"wave {number}: {recording.reason}")
        plan, start = waves[number]
        return {**planner.wave_response(plan, bridge.recordings.arrays(number), start), "wave": number}

    @app.post("/api/record", dependencies=api)
    def record(body: dict = Body(...)):
        duration = _field(body, "duration", (int, float))
        return bridge.call("record", duration=duration, signals=body.get("signals"), rate=body.get("rate"))

    @app.get("/api/recordings/{number}", dependencies=api)
    def recording(number: int, start: int = Query(0), count: int = Query(10_000), wait: float = Query(0.0)):
        if not 0 <= wait <= MAX_WAIT:
            raise InputError(f"wait: expected 0..{MAX_WAIT:g} s, got {wait}")
        if wait > 0:
            bridge.recordings.wait(number, wait)
        # encoded here, in the thread pool, not by FastAPI on the event loop (seconds for a page)
        return Response(
            page_json(bridge.recordings.page(number, start, count)), media_type="application/json"
        )

    @app.post("/api/streams", dependencies=api)
    def open_stream(body: dict = Body(...)):
        frame = _field(body, "frame", str, HOME)
        planner.to_home(np.zeros(6), frame)  # an unknown frame is named now
        opened = bridge.call(
            "stream_open",
            rate=_field(body, "rate", (int, float)),
            timeout=_field(body, "timeout", (int, float), STREAM_TIMEOUT),
            scale=velocity_scale(body.get("velocity")),
        )
        streams[opened["stream"]] = {"frame": frame, "points": 0}
        return opened

    @app.post("/api/streams/{number}", dependencies=api)
    async def stream_point(number: int, body: dict = Body(...)):
        ended = bridge.stream_ended(number)
        if ended is None and number not in streams:
            raise InputError(f"stream: no stream {number}")
        if ended is not None:
            streams.pop(number, None)
            raise (InputError if ended["status"] == 2 else JobError)(
                f"stream {number} ended: {ended['reason']}"
            )
        known = streams[number]
        pose, frame = parse_pose(body.get("pose"))
        named = isinstance(body.get("pose"), dict) and "frame" in body["pose"]
        known["points"] += 1
        try:
            home = planner.stream_point(pose, frame if named else known["frame"])
        except InputError as exc:
            reason = f"point {known['points']}: {exc}: stopped at the last point"
            bridge.end_stream(number, reason, 2)
            raise InputError(f"stream {number} ended: {reason}") from None
        bridge.send("stream_point", stream=number, pose=home.tolist())
        return {"stream": number, "points": known["points"]}

    @app.post("/api/streams/{number}/close", dependencies=api)
    def close_stream(number: int):
        streams.pop(number, None)
        return bridge.call("stream_close", stream=number)

    @app.post("/api/wait", dependencies=api)
    def wait(body: dict = Body(default={})):
        timeout = _field(body, "timeout", (int, float), MAX_WAIT)
        if not 0 <= timeout <= MAX_WAIT:
            raise InputError(f"timeout: expected 0..{MAX_WAIT:g} s, got {timeout}")
        deadline = time.monotonic() + timeout
        seen = bridge.wait_for_update(bridge.updates, timeout)  # a status made after this request
        while True:
            now = bridge.status
            if now is None:
                raise JobError("the control process has not reported yet")
            if now["state"] in ("stopped", "fault"):
                raise JobError(f"platform {now['state']}: {now['reason']}")
            if now["state"] == "holding" and now["moving_for"] == 0 and measured_at_rest(now):
                return status_in(now, planner, HOME)
            if time.monotonic() > deadline:
                raise JobError(f"wait: still moving after {timeout:g} s")
            seen = bridge.wait_for_update(seen, max(0.0, min(1.0, deadline - time.monotonic())))

    @app.post("/api/stop", dependencies=api)
    def stop(body: dict = Body(default={})):
        return bridge.call("stop", shutdown=_field(body, "shutdown", bool, False))

    @app.post("/api/enable", dependencies=api)
    def enable(body: dict = Body(default={})):
        return bridge.call("enable", open_loop=_field(body, "open_loop", bool, False))

    @app.get("/api/frames", dependencies=api)
    def frames():
        return planner.frames()

    @app.post("/api/frames", dependencies=api)
    def define_frame(body: dict = Body(...)):
        name = body.get("name")
        return {"name": name, **planner.define_frame(name, {k: v for k, v in body.items() if k != "name"})}

    @app.post("/api/pivot", dependencies=api)
    def set_pivot(body: dict = Body(...)):
        name = _field(body, "frame", str, "work")
        return {"name": name, **planner.set_pivot(name, body.get("pivot"))}

    @app.post("/api/reachable", dependencies=api)
    def reachable(body: dict = Body(...)):
        pose, frame = parse_pose(body.get("pose"))
        return {**planner.reachable(pose, frame), "pose": pose_dict(pose, frame)}

    @app.post("/api/limits", dependencies=api)
    def limits(body: dict = Body(...)):
        if body.get("from_pose") is not None:
            start, frame = parse_pose(body["from_pose"], "from_pose")
        else:
            frame = _field(body, "frame", str, HOME)
            now = bridge.status
            if now is None or now["desired"] is None:
                raise JobError("limits: the platform is not held; give from_pose")
            start = planner.from_home(now["desired"], frame)
        return planner.limits(body.get("axis"), start, frame)

    @app.websocket("/api/stream")
    async def stream(socket: WebSocket, token_given: str = Query("", alias="token")):
        if not secrets.compare_digest(token_given.encode(), token.encode()):
            await socket.close(code=1008)
            return
        await socket.accept()
        watching(+1)
        seen, pictures = 0, None
        try:
            while True:
                seen = await asyncio.to_thread(bridge.wait_for_update, seen, 1.0)
                if bridge.status is not None:
                    await socket.send_json({"status": bridge.status})
                if bridge.pictures is not None and bridge.pictures is not pictures:
                    pictures = bridge.pictures
                    await socket.send_json({"pictures": pictures})
        except WebSocketDisconnect:
            return
        finally:
            watching(-1)

    return app


def _answer(result: dict) -> dict:
    """The control process's answer to a motion, for the client: its start, duration,
    sequence and recording (the trajectory itself stays here)."""
    return {key: value for key, value in result.items() if key != "motion"}
