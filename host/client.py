"""The Python client of `stewart-host serve` (docs/serve.md):

    from host.client import Hexapod
    rig = Hexapod()                                   # the one server on this machine
    rig.move({"z": 0.01, "theta": 0.02}, velocity=0.02).wait()
    print(rig.pose()["measured"])                     # {"x": .., ..., "theta": .., "frame": "home"}
    rig.run_trajectory("scan.csv", record=True).wait()
    data = rig.recording()                            # {"t_s": array, "desired_x_m": array, ...}
    print(rig.wave("x", 1e-3, 2.0, 5)["phase_lag"])   # 1 mm at 2 Hz, 5 cycles: rad
    with rig.stream(rate=100) as s:                   # paced: send() waits for the next period
        for k in range(500):
            s.send({"z": 0.002 * k / 500})

Poses are dicts {"x", "y", "z", "alpha", "beta", "theta"} (m, rad; missing axes 0) or six
numbers, with an optional "frame" (default "home": the platform relative to its home pose).
Errors raise stewart_common.errors.InputError (bad input, refused before anything moved) or JobError
(the job failed: the platform is stopped or faulted, no server), each one line.
Only the standard library and numpy are used, so any Python on this machine can be a client."""

from __future__ import annotations

import http.client
import json
import os
import socket
import time
import urllib.error
import urllib.parse
import urllib.request

import numpy as np

from host.serve.serverfile import NoServer, read_server_file
from stewart_common.errors import InputError, JobError

#: host.kinematics.POSE_AXES (a test checks it), not imported: the kinematics load scipy.
POSE_AXES = ("x", "y", "z", "alpha", "beta", "theta")

#: Seconds a request may take (a stop waits for the legs to come to rest; limits compute).
TIMEOUT = 60.0
#: Seconds a motion's request may take: a long trajectory is checked whole twice first.
MOTION_TIMEOUT = 3600.0
#: Rows read from the server per request of a recording.
PAGE_ROWS = 20_000


class Hexapod:
    """A connection to the running server (read from the server file, or `server_file`), or
    to `port` with `token`. `wait_for_server` (s): wait that long for a server to appear."""

    def __init__(
        self,
        port: int | None = None,
        token: str | None = None,
        wait_for_server: float = 0.0,
        server_file=None,
    ) -> None:
        if port is None or token is None:
            deadline = time.monotonic() + wait_for_server
            while True:
                try:
                    found = read_server_file(server_file)
                    break
                except NoServer:
                    if time.monotonic() >= deadline:
                        raise
                    time.sleep(0.2)
            port, token = found["port"], found["token"]
        self.port = int(port)
        self.url = f"http://127.0.0.1:{self.port}"
        self._token = token

    def _call(self, method: str, route: str, body: dict | None = None, timeout: float = TIMEOUT):
        data = None if body is None else json.dumps(body, allow_nan=False).encode()
        request = urllib.request.Request(
            self.url + route,
            data=data,
            method=method,
            headers={"Authorization": f"Bearer {self._token}", "Content-Type": "application/json"},
        )
        try:
            with urllib.request.urlopen(request, timeout=timeout) as response:
                return json.loads(response.read())
        except urllib.error.HTTPError as exc:
            raise _refusal(exc.code, exc.read()) from None
        except (urllib.error.URLError, OSError) as exc:
            raise JobError(
                f"cannot reach stewart-host serve at {self.url}: {getattr(exc, 'reason', exc)}"
            ) from None

    # -- motion
    def move(self, pose, frame: str | None = None, velocity: float | None = None, record=None) -> Hexapod:
        """Move to `pose` (in `frame`, or the pose's own "frame", default home), at most
        `velocity` m/s per translation axis (rotations scaled alike; default and most 0.05),
        after the moves already asked for. Returns at once; `wait()` for the end. `record`:
        True (every signal) or a list of signals, recorded with the move (`recording()`)."""
        return self._move(pose, frame, velocity, relative=False, record=record)

    def move_relative(
        self, delta, frame: str | None = None, velocity: float | None = None, record=None
    ) -> Hexapod:
        """Move by `delta`, added to the coordinates (in `frame`) of the pose the platform
        comes to rest at after the moves already asked for."""
        return self._move(delta, frame, velocity, relative=True, record=record)

    def _move(self, pose, frame, velocity, relative: bool, record) -> Hexapod:
        self.last_move = self._call(
            "POST",
            "/api/move",
            {
                "pose": _pose(pose, frame),
                "velocity": velocity,
                "relative": relative,
                "record": _record(record),
            },
        )
        return self

    def run_trajectory(self, path_or_points, frame: str | None = None, record=None) -> Hexapod:
        """Run a trajectory after the moves already asked for, led in from where the platform
        comes to rest, checked whole first: a trajectory file (the formats `stewart-host run
        --trajectory` reads; this client reads it and sends its text), or (times s, poses)
        waypoints (arrays (N,) and (N, 6), or a dict {"t", "poses"}), in `frame` (default home).
        Returns at once; `wait()` for the end; `record` as for move."""
        if isinstance(path_or_points, (str, os.PathLike)):
            body: dict[str, object] = {
                "file": {"name": os.fspath(path_or_points), "text": _read_text(path_or_points)}
            }
        else:
            times, poses = (
                (path_or_points["t"], path_or_points["poses"])
                if isinstance(path_or_points, dict)
                else path_or_points
            )
            body = {"t": np.asarray(times, float).tolist(), "poses": np.asarray(poses, float).tolist()}
        body.update(frame=frame, record=_record(record))
        self.last_move = self._call("POST", "/api/trajectory", body, timeout=MOTION_TIMEOUT)
        return self

    def wave(
        self,
        axis: str,
        amplitude: float,
        frequency: float,
        cycles: int,
        offset: float = 0.0,
        frame: str | None = None,
        shape: str = "sine",
        record=None,
    ) -> dict:
        """A periodic motion of one axis (x .. theta, in `frame`) about the pose the platform
        comes to rest at (+ `offset`): `amplitude` m or rad, `frequency` Hz, `cycles` at full
        amplitude, faded in and out over 1 s each, `shape` sine or triangle; checked whole
        first. Blocks until it has run and returns its response on that axis, measured over
        the full cycles: asked_amplitude, measured_amplitude, amplitude_ratio, phase_lag
        (rad), rms_error (m or rad) and, with serve --sim, the same of the true pose. Its
        recording (`recording()`) has the signals the response needs, or `record`'s."""
        body = {
            "axis": axis,
            "amplitude": amplitude,
            "frequency": frequency,
            "cycles": cycles,
            "offset": offset,
            "frame": frame,
            "shape": shape,
            "record": _record(record),
        }
        self.last_move = self._call("POST", "/api/wave", body, timeout=MOTION_TIMEOUT)
        self.wait()
        return self._call("GET", f"/api/waves/{self.last_move['wave']}?wait=30", timeout=MOTION_TIMEOUT)

    def record(self, duration: float, signals=None, rate: float | None = None) -> dict:
        """Record `duration` s from now (blocking), `signals` (telemetry column names such as
        desired_x_m or groups such as measured; default every one) at `rate` Hz (the control
        rate, 200, or a whole fraction of it; default 200): {"t_s": array, column: array}."""
        started = self._call("POST", "/api/record", {"duration": duration, "signals": signals, "rate": rate})
        time.sleep(duration)
        return self.recording(started["recording"], wait=duration + TIMEOUT)

    def recording(self, number: int | None = None, wait: float = TIMEOUT) -> dict:
        """A recording's arrays ({column: array}; node states as names; measured_* NaN in the
        rows without a measurement), by number, default the one of the last motion; waits
        up to `wait` s for it to be complete. `.info` of the result's dict: rows, lost, why."""
        if number is None:
            number = (getattr(self, "last_move", None) or {}).get("recording", {}).get("recording")
            if number is None:
                raise InputError("recording: the last motion was not recorded (record=True)")
        first, pages = 0, []
        while True:
            page = self._call(
                "GET",
                f"/api/recordings/{number}?start={first}&count={PAGE_ROWS}&wait={wait if first == 0 else 0}",
                timeout=wait + TIMEOUT,
            )
            pages.append(page["data"])
            first += len(page["data"]["t_s"])
            if first >= page["rows"]:
                break
        if page["reason"]:
            raise JobError(f"recording {number}: {page['reason']}")
        return Recording(
            {
                name: np.array(
                    [v for part in pages for v in part[name]],
                    dtype=object if name.startswith("state") else float,
                )
                for name in page["columns"]
            },
            {key: page[key] for key in ("recording", "rate", "start", "end", "rows", "cycles", "lost")},
        )

    def stream(
        self,
        rate: float,
        frame: str | None = None,
        timeout: float | None = None,
        velocity: float | None = None,
    ) -> Stream:
        """A stream of target poses over one connection, after the moves already asked for:
        `with rig.stream(rate=100) as s: s.send(pose)`; send() keeps `rate` (10-200 Hz),
        waiting for the next period. The server follows the newest pose within the legs'
        limits (`velocity` as for move); a stream with no point for `timeout` s (default 0.5)
        ends, the platform at rest at the last point, as it does when closed."""
        body = {"rate": rate, "frame": frame or "home", "velocity": velocity}
        if timeout is not None:
            body["timeout"] = timeout
        opened = self._call("POST", "/api/streams", body)
        return Stream(self, opened)

    def wait(self, timeout: float = 600.0) -> dict:
        """Block until every move asked for is done, the platform holds and vision has
        measured it at rest (or the vision timeout passed: `measured_age` then exceeds
        `at_rest_for`, s); the status then. JobError if it stops or faults meanwhile."""
        return self._call("POST", "/api/wait", {"timeout": timeout}, timeout=timeout + TIMEOUT)

    def stop(self, shutdown: bool = False) -> dict:
        """Stop the platform now in a controlled way (legs disabled); with `shutdown` the
        server ends too. Moves are refused until `enable()`."""
        return self._call("POST", "/api/stop", {"shutdown": shutdown})

    def enable(self, open_loop: bool = False) -> dict:
        """After a stop or a fault: clear the nodes' faults, enable the legs and hold where
        the platform is; {"state", "reason"} once the loop holds. `open_loop`: without the
        vision correction until the next enable (the way back after a vision fault; the status
        says "loop": "open")."""
        return self._call("POST", "/api/enable", {"open_loop": open_loop})

    # -- state
    def status(self, frame: str = "home") -> dict:
        """Everything the server reports: state and why, poses, legs, rates, loop timing, frames."""
        return self._call("GET", f"/api/status?frame={urllib.parse.quote(frame)}")

    def pose(self, frame: str = "home") -> dict:
        """{"desired", "measured", "commanded"} pose dicts in `frame` (None when unknown)."""
        found = self.status(frame)
        return {key: found[key] for key in ("desired", "measured", "commanded")}

    # -- frames and reach
    def set_pivot(self, pivot, frame: str = "work") -> dict:
        """The pivot point (3,) m in the platform frame of the named frames."""
        return self._call("POST", "/api/pivot", {"frame": frame, "pivot": list(pivot)})

    def define_frame(self, name: str, pivot=None, work=None, tool=None) -> dict:
        """Define the named frames: pivot (3,) in the platform frame, work (6,) pose in the
        base frame (default: the home frame), tool (6,) pose in the platform frame."""
        body = {
            "name": name,
            **{
                key: list(value)
                for key, value in (("pivot", pivot), ("work", work), ("tool", tool))
                if value is not None
            },
        }
        return self._call("POST", "/api/frames", body)

    def frames(self) -> dict:
        return self._call("GET", "/api/frames")

    def reachable(self, pose, frame: str | None = None) -> dict:
        """{"reachable": bool, "violations": [{"limit", "leg", "value", "bound", "excess", ...}]}."""
        return self._call("POST", "/api/reachable", {"pose": _pose(pose, frame)})

    def limits(self, axis: str, from_pose=None, frame: str = "home") -> dict:
        """Travel along `axis` both ways to the first limit, from `from_pose` (default: the
        desired pose now), in `frame`: {"low", "high", "negative", "positive", ...}."""
        body: dict[str, object] = {"axis": axis, "frame": frame}
        if from_pose is not None:
            body["from_pose"] = _pose(from_pose, frame)
        return self._call("POST", "/api/limits", body)


class Recording(dict):
    """A recording's arrays by column; `info`: its number, rate (Hz), start and end
    (timeline s), rows, the loop cycles it spanned, rows lost on the way."""

    def __init__(self, arrays: dict, info: dict) -> None:
        super().__init__(arrays)
        self.info = info


class Stream:
    """An open stream (Hexapod.stream): `send(pose)` paced to its rate, over one HTTP/1.1
    keep-alive connection; `close()` waits until the platform rests at the last point. A
    point out of reach raises InputError; a stream the server ended (a timeout, a stop)
    JobError, each with the reason."""

    def __init__(self, hexapod: Hexapod, opened: dict) -> None:
        self.number, self.rate = opened["stream"], opened["rate"]
        self.timeout = opened["timeout"]
        self._hexapod = hexapod
        self._route = f"/api/streams/{self.number}"
        self._connection = http.client.HTTPConnection(
            "127.0.0.1", int(hexapod.url.rsplit(":", 1)[1]), timeout=TIMEOUT
        )
        self._next = time.monotonic()
        self.sent = 0
        self.round_trip = 0.0  # s the last point took to be answered, the wait for its period left out

    def send(self, pose, frame: str | None = None) -> dict:
        """Send the next target pose (a dict or six numbers, missing axes 0, in the stream's
        frame or the pose's own), once the period since the last one is up."""
        wait = self._next - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        self._next = max(self._next + 1.0 / self.rate, time.monotonic())
        body = json.dumps({"pose": _pose(pose, frame)}, allow_nan=False).encode()
        headers = {"Authorization": f"Bearer {self._hexapod._token}", "Content-Type": "application/json"}
        began = time.monotonic()
        try:
            self._connection.request("POST", self._route, body, headers)
            response = self._connection.getresponse()
            data = response.read()
            self.round_trip = time.monotonic() - began
        except (OSError, http.client.HTTPException) as exc:
            self._connection.close()
            raise JobError(f"stream {self.number}: cannot reach stewart-host serve: {exc}") from None
        if response.status >= 400:
            raise _refusal(response.status, data)
        self.sent += 1
        return json.loads(data)

    def close(self) -> dict:
        """End the stream: the platform comes to rest at the last point; {"reason", "points"}."""
        self._connection.close()
        return self._hexapod._call("POST", f"{self._route}/close")

    def __enter__(self) -> Stream:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        try:
            self.close()
        except JobError:
            if kind is None:  # the stream ended already (its reason was raised by send)
                raise


class _KeepAlive(http.client.HTTPConnection):
    """One HTTP/1.1 connection kept open, without Nagle's algorithm: http.client writes a
    request's headers and body separately, and the second write would wait for the server's
    delayed ACK (40 ms a point)."""

    def connect(self) -> None:
        super().connect()
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


def _refusal(code: int, body: bytes) -> Exception:
    """The server's refusal as the error it names: InputError (status 2) or JobError."""
    try:
        answer = json.loads(body)
    except ValueError:
        answer = {"error": f"HTTP {code}", "status": 1}
    return (InputError if answer.get("status") == 2 else JobError)(answer.get("error", f"HTTP {code}"))


def _read_text(path) -> str:
    """A trajectory file's text; InputError naming it."""
    try:
        with open(path, encoding="utf-8") as handle:
            return handle.read()
    except FileNotFoundError:
        raise InputError(f"{os.fspath(path)}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{os.fspath(path)}: cannot read: {exc}") from None


def _record(value):
    """record= of the motion calls: None/False, True, a list of signals or {"signals", "rate"}."""
    if value is None or isinstance(value, (bool, dict)):
        return value
    return {"signals": list(value)}


def _pose(value, frame: str | None = None) -> dict:
    """A pose dict from a dict or six numbers, with `frame` set when given."""
    pose = dict(value) if isinstance(value, dict) else dict(zip(POSE_AXES, value))
    if frame is not None:
        pose["frame"] = frame
    return pose
