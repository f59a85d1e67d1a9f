"""Simulated stereo cameras: rendered images of the simulated rig at its true pose, which is
forward kinematics of the true geometry on the extensions the legs really reached (in
process) or report (on a bench). The `sim:T` camera kind of host.vision.sources."""

from __future__ import annotations

from typing import Callable, Sequence

from common.errors import InputError
from host.geometry import Geometry, load_geometry
from host.sim.render import RenderOptions, StereoRenderer
from host.sim.rig import PoseFromExtensions
from host.vision.sources import CameraContext, ClosingSource, StereoFrame


class SimulatedCameras(ClosingSource):
    """Renders the rig of `true_geometry`, seen by `cameras` (where they really are), at the
    pose its `extensions()` (m) give, stamped with `clock()` (s)."""

    def __init__(self, true_geometry: Geometry, cameras, extensions: Callable[[], Sequence[float]],
                 clock: Callable[[], float], seed: int = 0, options: RenderOptions | None = None):
        self.renderer = StereoRenderer(true_geometry, cameras, seed, options or RenderOptions())
        self._truth = PoseFromExtensions(true_geometry)
        self._extensions, self._clock = extensions, clock

    def pose_now(self):
        """(true pose relative to home, timestamp s) as the next frame will show it."""
        return self._truth(self._extensions()), self._clock()

    def read(self) -> StereoFrame:
        pose, timestamp = self.pose_now()
        left, right = self.renderer.render(pose)
        return StereoFrame(float(timestamp), left, right)


def check(argument: str, text: str) -> None:
    """`sim:T`: T must be a valid geometry file."""
    if not argument:
        raise InputError(f"--camera {text}: expected sim:T with T a true-geometry file")
    load_geometry(argument)


def open_simulated(argument: str, context: CameraContext) -> SimulatedCameras:
    """The `sim:T` source: needs the cameras and the rig's extensions in `context`."""
    if context.cameras is None or context.extensions is None:
        raise InputError(f"--camera sim:{argument}: simulated cameras need a cameras file and the rig's extensions")
    return SimulatedCameras(load_geometry(argument), context.true_cameras or context.cameras, context.extensions,
                            context.clock, context.seed, context.render_options)
