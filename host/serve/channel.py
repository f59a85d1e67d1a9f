"""The two queues between the control process and the web process. Requests go to the
control process, which takes them without ever blocking; replies, status snapshots and
camera pictures come back. Messages are plain dicts (a move carries its trajectory)."""

from __future__ import annotations

import multiprocessing
import queue

#: Requests the control process takes in one cycle at most (the rest wait a cycle).
REQUESTS_PER_CYCLE = 4
#: Seconds the web process waits for the control process's answer to a request (beyond a
#: motion's re-check, recheck_time).
REPLY_TIMEOUT = 30.0
#: The control process re-checks a motion in steps (host.serve.controller): it may take
#: RECHECK_TIMEOUT s plus the motion's duration over RECHECK_PACE (20 to 40 times faster than
#: real time on the development machine, 5 under load), then refuses it.
RECHECK_TIMEOUT = 20.0
RECHECK_PACE = 5.0


def recheck_time(duration: float) -> float:
    """Seconds the control process may take to re-check a motion of `duration` s; the web
    process waits longer for its answer, so no motion starts after its caller gave up."""
    return RECHECK_TIMEOUT + duration / RECHECK_PACE


class Channel:
    """Both ends use one Channel (it is passed to the web process at spawn)."""

    def __init__(self, context=None) -> None:
        context = context or multiprocessing.get_context("spawn")
        self.requests = context.Queue()
        self.events = context.Queue()

    # -- the control process's end
    def take(self) -> list[dict]:
        """The waiting requests, at most REQUESTS_PER_CYCLE, without blocking."""
        found = []
        for _ in range(REQUESTS_PER_CYCLE):
            try:
                found.append(self.requests.get_nowait())
            except queue.Empty:
                break
        return found

    def reply(self, request: dict, result=None, error: Exception | None = None) -> None:
        """Answer a request: its result, or the error (its one line and exit status)."""
        if "id" not in request:
            return
        if error is None:
            self.events.put({"reply": request["id"], "ok": True, "result": result})
        else:
            self.events.put(
                {
                    "reply": request["id"],
                    "ok": False,
                    "error": str(error),
                    "exit_status": getattr(error, "exit_status", 1),
                }
            )

    def publish(self, kind: str, data) -> None:
        """A status snapshot ("status"), camera pictures ("pictures"), a recording's chunk
        ("recording") or a stream's end ("stream_end") for the web process."""
        self.events.put({kind: data})

    def abandon(self) -> None:
        """The web process is gone: what is still queued for it is dropped, so this process
        does not wait at exit for a reader that will never come."""
        self.events.cancel_join_thread()
