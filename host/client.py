"""The Python client of `stewart-host serve` (docs/serve.md):

    from host.client import Hexapod
    rig = Hexapod()                                   # the one server on this machine
    rig.move({"z": 0.01, "theta": 0.02}, velocity=0.02).wait()
    print(rig.pose()["measured"])                     # {"x": .., ..., "theta": .., "frame": "home"}

Poses are dicts {"x", "y", "z", "alpha", "beta", "theta"} (m, rad; missing axes 0) or six
numbers, with an optional "frame" (default "home": the platform relative to its home pose).
Errors raise stewart_common.errors.InputError (bad input, refused before anything moved) or JobError
(the job failed: the platform is stopped or faulted, no server), each one line.
Only the standard library is used, so any Python on this machine can be a client."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.parse
import urllib.request

from host.kinematics import POSE_AXES
from host.serve.serverfile import NoServer, read_server_file
from stewart_common.errors import InputError, JobError

#: Seconds a request may take (a stop waits for the legs to come to rest; limits compute).
TIMEOUT = 60.0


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
        self.url = f"http://127.0.0.1:{int(port)}"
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
            try:
                answer = json.loads(exc.read())
            except ValueError:
                answer = {"error": f"HTTP {exc.code}", "status": 1}
            raise (InputError if answer.get("status") == 2 else JobError)(
                answer.get("error", f"HTTP {exc.code}")
            ) from None
        except (urllib.error.URLError, OSError) as exc:
            raise JobError(
                f"cannot reach stewart-host serve at {self.url}: {getattr(exc, 'reason', exc)}"
            ) from None

    # -- motion
    def move(self, pose, frame: str | None = None, velocity: float | None = None) -> Hexapod:
        """Move to `pose` (in `frame`, or the pose's own "frame", default home), at most
        `velocity` m/s per translation axis (rotations scaled alike; default and most 0.05),
        after the moves already asked for. Returns at once; `wait()` for the end."""
        return self._move(pose, frame, velocity, relative=False)

    def move_relative(self, delta, frame: str | None = None, velocity: float | None = None) -> Hexapod:
        """Move by `delta`, added to the coordinates (in `frame`) of the pose the platform
        comes to rest at after the moves already asked for."""
        return self._move(delta, frame, velocity, relative=True)

    def _move(self, pose, frame, velocity, relative: bool) -> Hexapod:
        self.last_move = self._call(
            "POST", "/api/move", {"pose": _pose(pose, frame), "velocity": velocity, "relative": relative}
        )
        return self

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


def _pose(value, frame: str | None = None) -> dict:
    """A pose dict from a dict or six numbers, with `frame` set when given."""
    pose = dict(value) if isinstance(value, dict) else dict(zip(POSE_AXES, value))
    if frame is not None:
        pose["frame"] = frame
    return pose
