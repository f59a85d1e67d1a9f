"""The two queues between the control process and the web process. Requests go to the
control process, which takes them without ever blocking; replies, status snapshots and
camera pictures come back. Messages are plain dicts (a move carries its trajectory)."""

from __future__ import annotations

import multiprocessing
import queue

#: Requests the control process takes in one cycle at most (the rest wait a cycle).
REQUESTS_PER_CYCLE = 4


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
        """A status snapshot ("status") or camera pictures ("images") for every client."""
        self.events.put({kind: data})

    def abandon(self) -> None:
        """The web process is gone: what is still queued for it is dropped, so this process
        does not wait at exit for a reader that will never come."""
        self.events.cancel_join_thread()
