"""The hexapod for Bluesky: an ophyd device of six positioners on top of host.client.Hexapod
(the optional extra `ophyd`: pip install -e '.[ophyd]'; docs/serve.md).

    from bluesky import RunEngine
    from bluesky.plans import scan
    from host.ophyd_device import HexapodDevice

    hexapod = HexapodDevice(name="hexapod")          # the one stewart-host serve on this machine
    RunEngine()(scan([hexapod], hexapod.x, -0.002, 0.002, 5))

Each axis (x, y, z in m; alpha, beta, theta in rad, in `frame`) is a positioner: `set(v)` moves
the platform so that axis reaches v, the other axes staying where the platform rests (one move
of serve, with every check a move has), and its status completes once the platform has come
to rest and vision has measured it there; a refused move fails the status with the server's
one line. Reading an axis gives its `readback` (the measured pose, hinted, named as the axis)
and its `setpoint` (the desired pose); `position` is the desired one, which relative plans
return to. The RunEngine calls `stop()` at the end of every plan: it stops the platform (as
STOP does: nothing moves again before Enable) only when a move of this device is still
running, that is when a plan was interrupted in the middle of one."""

from __future__ import annotations

import math
import threading
import time

from ophyd import Component, Device, Kind
from ophyd.signal import SignalRO
from ophyd.status import DeviceStatus

from host.client import Hexapod
from host.kinematics import POSE_AXES
from stewart_common.errors import JobError

#: Seconds one status answer serves the signals read with it (reading the device reads twelve).
FRESH = 0.05
UNITS = dict(zip(POSE_AXES, ("m", "m", "m", "rad", "rad", "rad")))


class PoseSignal(SignalRO):
    """One axis of the desired or measured pose (m or rad; NaN while none is known), as the
    server reports it when it is read."""

    def __init__(self, *, group: str, **kwargs) -> None:
        super().__init__(value=math.nan, **kwargs)
        self._group = group

    def get(self, **kwargs):
        axis = self.parent
        pose = axis.parent.pose(self._group)
        self._readback = math.nan if pose is None else float(pose[axis.axis])
        self._metadata["timestamp"] = time.time()
        return self._readback

    def describe(self) -> dict:
        description = super().describe()
        description[self.name]["units"] = UNITS[self.parent.axis]
        return description


class HexapodAxis(Device):
    """One axis of the platform as an ophyd positioner (see the module's docstring)."""

    readback = Component(PoseSignal, group="measured", kind=Kind.hinted)
    setpoint = Component(PoseSignal, group="desired", kind=Kind.normal)

    def __init__(self, prefix: str = "", *, axis: str, **kwargs) -> None:
        self.axis = axis
        super().__init__(prefix, **kwargs)
        self.readback.name = self.name

    @property
    def position(self) -> float:
        """The desired pose's coordinate on this axis (m or rad)."""
        return self.setpoint.get()

    @property
    def egu(self) -> str:
        return UNITS[self.axis]

    def set(self, value, **kwargs) -> DeviceStatus:
        return self.parent.move_axis(self, float(value))

    def stop(self, *, success: bool = False) -> None:
        self.parent.stop_moving()


class HexapodDevice(Device):
    """The platform's six axes in `frame` (a frame of the server's: home, work or one a client
    defined), moved at most `velocity` m/s per translation axis (None: serve's default), over
    `client` (default: the server this machine's server file names)."""

    x = Component(HexapodAxis, axis="x")
    y = Component(HexapodAxis, axis="y")
    z = Component(HexapodAxis, axis="z")
    alpha = Component(HexapodAxis, axis="alpha")
    beta = Component(HexapodAxis, axis="beta")
    theta = Component(HexapodAxis, axis="theta")

    def __init__(
        self,
        prefix: str = "",
        *,
        name: str,
        client: Hexapod | None = None,
        frame: str = "home",
        velocity: float | None = None,
        **kwargs,
    ) -> None:
        self.client = client or Hexapod()
        self.frame, self.velocity = frame, velocity
        self._seen: tuple[float, dict | None] = (-math.inf, None)  # (monotonic s, a status)
        self._moves = threading.Lock()  # one move at a time
        self._running: DeviceStatus | None = None
        super().__init__(prefix, name=name, **kwargs)

    def pose(self, group: str) -> dict | None:
        """The server's `group` pose ("desired", "measured") in this device's frame, from a
        status at most FRESH s old."""
        seen, status = self._seen
        if status is None or time.monotonic() - seen > FRESH:
            status = self.client.status(self.frame)
            self._seen = (time.monotonic(), status)
        return status[group]

    def move_axis(self, axis: HexapodAxis, value: float) -> DeviceStatus:
        """Move `axis` to `value` (m or rad) from where the platform rests; a status that
        completes at rest, or fails with the server's line."""
        status = DeviceStatus(axis)

        def run() -> None:
            try:
                with self._moves:
                    self.client.wait()  # from rest: the desired pose is where it rests
                    rest = self.client.status(self.frame)
                    if rest["desired"] is None:
                        raise JobError(f"platform {rest['state']}: {rest['reason']}")
                    goal = {**rest["desired"], axis.axis: value}
                    self.client.move(goal, frame=self.frame, velocity=self.velocity)
                    self.client.wait()
                    self._seen = (-math.inf, None)  # read the pose at rest afresh
            except Exception as exc:  # the status carries it to the RunEngine
                status.set_exception(exc)
            else:
                status.set_finished()

        self._running = status
        threading.Thread(target=run, name=f"{axis.name} move", daemon=True).start()
        return status

    def stop_moving(self) -> None:
        """Stop the platform if a move of this device is running (a plan interrupted)."""
        running = self._running
        if running is not None and not running.done:
            self.client.stop()
