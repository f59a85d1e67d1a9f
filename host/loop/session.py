"""A rig session: the one way every command drives the legs (run, calibration, the simulated
experiment). It opens the bus, or an in-process simulated rig; brings the link nodes up;
starts the cameras beside the SYNC loop; and on leaving, whatever ended it (a fault, a signal,
a bug), stops the legs in a controlled way, then closes the cameras, the link and the bus.

    with RigSession(RigTarget(can="can0"), listeners=[can_log]) as session:
        vision = session.open_vision(parse_camera_spec("opencv:0,1"), PoseMeter(g, c), rate=50,
                                     files=("rig.yaml", "cams.yaml"))
        session.manager.enable(); ...; session.manager.disable()
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import can
import numpy as np

from host.geometry import Geometry
from host.loop.closed_loop import StopSignals
from host.loop.link import DEFAULT_LEAD, LinkManager, LockstepClock, WallClock
from host.vision.feed import LockstepVision, ProcessVision, ThreadedVision
from host.vision.sources import CameraContext, CameraSpec
from protocol.frames import SYNC_RATE
from stewart_common.canbus import close_bus, open_bus

if TYPE_CHECKING:  # imported when a simulated rig is made: it brings firmware_sim and OpenCV
    from host.sim.rig import SimulatedRig

#: Seconds a vision child process may take to deliver its first pose before anything moves.
VISION_START_TIMEOUT = 30.0


@dataclass(frozen=True)
class RigTarget:
    """Which rig to drive: a CAN bus (python-can channel and interface; `lockstep` when SYNC
    drives the nodes' time, firmware_sim --lockstep), or, with `simulated` set, six
    firmware_sim nodes in this process, in lockstep, on a rig of that true geometry."""

    can: str | None = None
    interface: str | None = None
    lockstep: bool = False
    simulated: Geometry | None = None
    seed: int = 0
    firmware_config: object = None
    leg_growth: Callable[[float], np.ndarray] | None = (
        None  # simulated: each leg's thermal growth (m) at time t (s)
    )
    engine: str = "python"  # simulated: what runs the nodes' logic (firmware_sim.runtime.ENGINES)


class RigSession:
    """`manager` (the LinkManager, nodes up), `stop` (SIGINT/SIGTERM flags), `rig` (the
    in-process SimulatedRig, or None), `open_vision(...)`; a context manager."""

    def __init__(
        self,
        target: RigTarget,
        *,
        listeners: Iterable[can.Listener] = (),
        clear_faults: bool = False,
        bring_up: bool = True,
        lead: float = DEFAULT_LEAD,
    ) -> None:
        self.target = target
        self.lead = lead
        self._listeners = list(listeners)
        self._clear_faults = clear_faults
        self._bring_up = bring_up
        self._stack = contextlib.ExitStack()
        self.rig: SimulatedRig | None = None
        self._manager: LinkManager | None = None
        self._stop: StopSignals | None = None

    @property
    def linked(self) -> bool:
        """Was the link to the nodes made (the session entered, however it ended since)?"""
        return self._manager is not None

    @property
    def manager(self) -> LinkManager:
        """The link to the nodes (from entering the session on)."""
        if self._manager is None:
            raise RuntimeError("RigSession.manager: the session has not been entered")
        return self._manager

    @property
    def simulated_rig(self) -> SimulatedRig:
        """The in-process simulated rig of a session on RigTarget(simulated=...)."""
        if self.rig is None:
            raise RuntimeError("RigSession.simulated_rig: not a session on a simulated rig")
        return self.rig

    @property
    def stop(self) -> StopSignals:
        """The SIGINT/SIGTERM flags (from entering the session on)."""
        if self._stop is None:
            raise RuntimeError("RigSession.stop: the session has not been entered")
        return self._stop

    @property
    def lockstep(self) -> bool:
        return self.target.lockstep or self.target.simulated is not None

    def __enter__(self) -> RigSession:
        try:
            if self.target.simulated is not None:
                from host.sim.rig import SimulatedRig

                rig = self._stack.enter_context(
                    SimulatedRig(
                        self.target.simulated,
                        self.target.seed,
                        self.target.firmware_config,
                        self.target.leg_growth,
                        self.target.engine,
                    )
                )
                self.rig = rig
                self._manager = rig.link(self._listeners, self.lead)
            else:
                bus = open_bus(self.target.can, self.target.interface)
                self._stack.callback(close_bus, bus)
                self._manager = LinkManager(
                    bus,
                    clock=LockstepClock() if self.lockstep else WallClock(),
                    listeners=self._listeners,
                    lead=self.lead,
                )
            self._stack.callback(self.manager.close)
            self._stop = self._stack.enter_context(StopSignals())
            if self._bring_up:
                self.manager.bring_up(clear_faults=self._clear_faults)
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> Literal[False]:
        try:
            if exc_type is not None and self._manager is not None and self._manager.legs_may_move:
                self._manager.stop_after_failure()
        finally:
            self._stack.close()
        return False

    def extensions(self) -> Callable[[], Sequence[float]]:
        """What simulated cameras render from: the actuators' true extensions (m) of an
        in-process rig, else the extensions the legs report on the bus."""
        return self.rig.true_extensions if self.rig is not None else self.manager.extensions

    def open_vision(
        self,
        camera: CameraSpec | None,
        meter,
        rate: float,
        *,
        files: tuple[str, str] | None = None,
        true_cameras=None,
        true_cameras_path: str | None = None,
        simulated_cameras=None,
        start_timeout: float = VISION_START_TIMEOUT,
        picture_scale: float | None = None,
    ):
        """Start the cameras beside the SYNC loop and return the feed (host.vision.feed).
        In lockstep: measured in step with SYNC by `meter` (simulated cameras: each pair when
        it is delivered; others every 1/rate s). In real time: in a child process from `files`
        (geometry, cameras paths), so image processing never holds up the SYNC loop, or,
        without `files` (a caller that needs more than the pose), in a thread with `meter`;
        either way it waits (keeping the bus alive) for the first measurement. `rate` (Hz)
        is also the frame rate of simulated cameras. `camera` None: `simulated_cameras(truth
        extensions, clock)` makes the in-process simulated rig's own source. `true_cameras`
        (`true_cameras_path` for the child process): where simulated cameras really are
        (default: `meter`'s). `picture_scale`: the child process also keeps reduced pairs for a
        dashboard (ProcessVision)."""
        if files is not None and camera is not None and not self.lockstep:
            child = ProcessVision(
                camera.text,
                files[0],
                files[1],
                camera_rate=rate,
                true_cameras_path=true_cameras_path,
                seed=self.target.seed,
                picture_scale=picture_scale,
            )
            self._stack.callback(child.close)
            child.wait_for_first_pose(self.manager, camera.text, start_timeout, self.stop)
            return child
        clock = self.manager.clock.now
        if camera is None:
            source = simulated_cameras(self.simulated_rig.true_extensions, clock)
        else:
            source = camera.open(
                CameraContext(
                    cameras=meter.cameras,
                    true_cameras=true_cameras,
                    geometry=meter.geometry,
                    extensions=self.extensions(),
                    clock=clock,
                    seed=self.target.seed,
                    camera_rate=rate,
                )
            )
        vision: LockstepVision | ThreadedVision
        if self.lockstep:
            vision = LockstepVision(source, meter, max(1, round(SYNC_RATE / rate)), clock=clock)
        else:
            vision = ThreadedVision(source, meter)
        self._stack.callback(vision.close)
        return vision
