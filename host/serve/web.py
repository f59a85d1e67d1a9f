"""The web process: uvicorn serving the API and the dashboard on 127.0.0.1, and the Bridge
to the control process. Started by `serve` with multiprocessing's spawn; it ends when the
control process does."""

from __future__ import annotations

import itertools
import os
import queue
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from host.serve.channel import REPLY_TIMEOUT, Channel
from host.serve.recordings import Recordings
from stewart_common.errors import InputError, JobError


@dataclass(frozen=True)
class WebSettings:
    """What the web process needs: the port (0: any free one), the token, the geometry and
    cameras files, the frames file (or None)."""

    port: int
    token: str
    geometry: str
    cameras: str
    frames: str | None = None


class Bridge:
    """The web process's end of the channel: `call(op, **args)` waits for the control
    process's answer (raising its error: InputError exit 2, JobError exit 1), `send(op,
    **args)` does not; `status` and `pictures` are the newest it published (pictures already
    drawn by `draw`), `recordings` what the data recorder sent, `stream_ends` why each stream
    ended ({"reason", "status"} by number); `on_exit()` is called when the control process
    says it is ending."""

    def __init__(self, channel: Channel, draw=None) -> None:
        self.channel = channel
        self.draw = draw
        self.on_exit: Callable[[], None] | None = None
        self.status: dict | None = None
        self.pictures: list[str] | None = None
        self.updates = 0  # status snapshots received
        self.recordings = Recordings()
        self.stream_ends: dict[int, dict] = {}
        self._ids = itertools.count(1)
        self._waiting: dict[int, list] = {}
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        threading.Thread(target=self._receive, name="bridge", daemon=True).start()

    def call(self, op: str, reply_within: float = REPLY_TIMEOUT, **args):
        request_id = next(self._ids)
        with self._lock:
            self._waiting[request_id] = []
        self.channel.requests.put({"id": request_id, "op": op, **args})
        deadline = time.monotonic() + reply_within
        with self._changed:
            while not self._waiting[request_id]:
                left = deadline - time.monotonic()
                if left <= 0:
                    del self._waiting[request_id]
                    raise JobError(f"{op}: the control process did not answer within {reply_within:g} s")
                self._changed.wait(left)
            reply = self._waiting.pop(request_id)[0]
        if reply["ok"]:
            return reply["result"]
        raise (InputError if reply["exit_status"] == 2 else JobError)(reply["error"])

    def send(self, op: str, **args) -> None:
        """A request the control process does not answer (a stream's point)."""
        self.channel.requests.put({"op": op, **args})

    def stream_ended(self, number: int) -> dict | None:
        with self._lock:
            return self.stream_ends.get(number)

    def end_stream(self, number: int, reason: str, status: int) -> None:
        """The web process ends a stream (a point out of reach): the control process is told."""
        with self._lock:
            self.stream_ends.setdefault(number, {"reason": reason, "status": status})
        self.send("stream_close", stream=number, reason=reason, status=status)

    def wait_for_update(self, seen: int, timeout: float) -> int:
        """Block until a status newer than update number `seen` arrives (or timeout s)."""
        with self._changed:
            self._changed.wait_for(lambda: self.updates > seen, timeout)
            return self.updates

    def _receive(self) -> None:
        parent = os.getppid()
        while True:
            try:
                event = self.channel.events.get(timeout=1.0)
            except queue.Empty:  # the parent's death ends this process
                if os.getppid() != parent:
                    os._exit(0)
                continue
            if "exit" in event and self.on_exit is not None:
                self.on_exit()
                continue
            if "pictures" in event and self.draw is not None:
                self.pictures = self.draw(event["pictures"])
                continue
            if "recording" in event:
                self.recordings.take(event["recording"])
                continue
            with self._changed:
                if "reply" in event:
                    if event["reply"] in self._waiting:
                        self._waiting[event["reply"]].append(event)
                elif "status" in event:
                    self.status = event["status"]
                    self.updates += 1
                elif "stream_end" in event:
                    ended = event["stream_end"]
                    self.stream_ends.setdefault(ended["stream"], ended)
                self._changed.notify_all()


def web_main(channel: Channel, settings: WebSettings) -> None:
    """The web process's entry point: listen on 127.0.0.1, say the port, serve until killed."""
    import uvicorn

    from host.frames import load_frames
    from host.geometry import load_geometry
    from host.serve.api import make_app
    from host.serve.pictures import draw_jpegs
    from host.serve.planner import Planner
    from host.vision.cameras import load_cameras

    geometry, cameras = load_geometry(settings.geometry), load_cameras(settings.cameras)
    frames = load_frames(settings.frames) if settings.frames else None
    planner = Planner(geometry, cameras, frames)
    bridge = Bridge(channel, draw=lambda message: draw_jpegs(message, geometry, cameras))
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    # the connections it accepts inherit it: without, uvicorn's answer (its headers and its
    # body written apart) waits for the client's delayed ACK, 40 ms a request on a kept-alive
    # connection (a stream's points)
    listener.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    listener.bind(("127.0.0.1", settings.port))
    listener.listen(64)
    channel.requests.put({"op": "listening", "port": listener.getsockname()[1]})
    config = uvicorn.Config(
        make_app(bridge, planner, settings.token),
        log_level="warning",
        lifespan="off",
        ws="websockets-sansio",
        access_log=False,
    )
    server = uvicorn.Server(config)

    def finish() -> None:  # answers in flight are still sent (uvicorn's graceful shutdown)
        server.should_exit = True

    bridge.on_exit = finish
    server.run(sockets=[listener])
