"""A synchronous in-process CAN bus: every frame is handed to the other ends inside `send`, in
the sender's thread, so a lockstep simulation needs no receive threads (no thread hand-offs,
no copies) and no thread timing can change a result."""

from __future__ import annotations

import threading
import time

import can


class DirectBus(can.BusABC):
    """One end of a synchronous in-process CAN bus: `send` stamps the frame (wall time, as
    python-can's virtual bus does) and delivers it at once to the `deliver` callback (that
    end's receiver) of every other end of `hub`, in hub order. An end with no sender of its
    own (`monitor`) placed first sees every frame in bus order: a CAN log.

    Fault hooks for tests: `gone` = the adapter has vanished (send raises can.CanError, as it
    does after `shutdown()`); `filter(msg)` returns the frames to deliver instead of msg
    (none: lost; two: duplicated; a held one later: delayed or reordered)."""

    def __init__(self, hub: list, deliver=None) -> None:
        self.hub, self.deliver = hub, deliver
        self.gone = False
        self.filter = None
        self._closed = threading.Event()
        hub.append(self)
        super().__init__(channel="direct")
        self.channel_info = "direct"

    @classmethod
    def monitor(cls, hub: list, listener: can.Listener) -> DirectBus:
        """An end first in `hub` that hands every frame, in bus order, to `listener`."""
        end = cls(hub, listener.on_message_received)
        hub.insert(0, hub.pop())
        return end

    def send(self, msg: can.Message, timeout=None) -> None:
        if self.gone or self._closed.is_set():
            raise can.CanOperationError("adapter vanished (bus-off or unplugged)")
        msg.timestamp = time.time()
        frames = self.filter(msg) if self.filter is not None else (msg,)
        for frame in frames:
            for end in self.hub:
                if end is not self and end.deliver is not None:
                    end.deliver(frame)

    def recv(self, timeout=None):
        """Nothing ever arrives here (frames are delivered inside send); wait until shut down."""
        self._closed.wait(timeout)
        return None

    def _recv_internal(self, timeout):
        return self.recv(timeout), False

    def shutdown(self) -> None:
        self._closed.set()
        super().shutdown()
