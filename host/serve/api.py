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
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.middleware.trustedhost import TrustedHostMiddleware

from host.serve.planner import HOME, Planner, parse_pose, pose_dict
from stewart_common.errors import InputError, JobError, StewartError

STATIC = Path(__file__).with_name("static")
ALLOWED_HOSTS = ["127.0.0.1", "localhost"]
#: Longest wait a client may ask for (s).
MAX_WAIT = 3600.0


def status_in(status: dict | None, planner: Planner, frame: str) -> dict:
    """A control-process snapshot with its poses in `frame` (pose dicts naming it)."""
    if status is None:
        raise JobError("the control process has not reported yet")
    view = dict(status)
    for key in ("desired", "measured", "commanded"):
        view[key] = pose_dict(planner.from_home(status[key], frame), frame)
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


def make_app(bridge, planner: Planner, token: str) -> FastAPI:
    """The application for one server: `bridge` to the control process (host.serve.web)."""
    app = FastAPI(title="stewart-host serve", docs_url=None, redoc_url=None, openapi_url=None)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=ALLOWED_HOSTS)
    moving = threading.Lock()  # one move planned at a time
    rest: dict = {}  # where the last move queued by this process ends, and the timeline's count of moves then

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

        def queue(base: dict) -> dict:
            start = np.array(base["pose"])
            goal_in_frame = planner.from_home(start, frame) + pose if relative else pose
            trajectory = planner.plan(start, planner.to_home(goal_in_frame, frame), body.get("velocity"))
            result = bridge.call("append", move=trajectory, sequence=base["sequence"])
            rest.update(pose=trajectory.end.tolist(), sequence=result["sequence"])
            return {**result, "goal": pose_dict(goal_in_frame, frame)}

        with moving:
            if rest:  # planned from where the last move queued here ends: one hop to the control process
                known = dict(rest)
                rest.clear()
                try:
                    return queue(known)
                except StewartError:
                    pass  # the timeline changed meanwhile (a stop, an enable): plan from what it says
            return queue(bridge.call("base"))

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

    return app
