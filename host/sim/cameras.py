"""Simulated stereo cameras that behave like cameras: rendered images of the simulated rig at
its true pose (forward kinematics of the true geometry, legs grown as they are by then, on the
extensions the legs really reached in process or report on a bench), exposed, delivered and
stamped as a CameraBehaviour (host.sim.world) says. The `sim:T` / `sim:WORLD` camera kind of
host.vision.sources.

Timing (s on the source's clock): exposure k is centred on k / rate, the right camera's
`skew` after the left's; the pair is delivered `latency` after the middle of the left
exposure, stamped with that middle plus Gaussian jitter (with `stamp_each_view`, the right
image with its own middle plus the same error), or lost (a share `drop`). The true pose is
sampled each time the source is polled (every SYNC in lockstep, every few ms while `read()`
waits in real time) and interpolated at any instant of an exposure; a moving platform is
rendered at several instants across the exposure and averaged (motion blur), as many as its
markers' images need to move at most BLUR_STEP px between two, so a still one costs one
render. Each camera turns about its optical centre at its mount drift; the lighting changes
the exposure gain slowly.
"""

from __future__ import annotations

import math
import time
from bisect import bisect_left
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

from host.geometry import Geometry, load_geometry
from host.kinematics import platform_points_in_base
from host.sim.render import RenderOptions, StereoRenderer
from host.sim.rig import PoseFromExtensions, turned_camera
from host.sim.world import (
    CameraBehaviour,
    is_world,
    load_world,
    truth_of,
    with_camera_overrides,
)
from host.vision.cameras import StereoCameras
from host.vision.sources import CameraContext, ClosingSource, StereoFrame
from stewart_common.errors import InputError

#: Largest image motion (px) of a marker between two sub-renders of one exposure.
BLUR_STEP = 0.1
#: Most sub-renders of one exposure.
MAX_SUBRENDERS = 16
#: Clock tolerance (s): a delivery this close after `now` counts as delivered.
EPSILON = 1e-9
#: While read() waits in real time, the true pose is sampled at least this often (s).
SAMPLE_PERIOD = 0.002


class TruthHistory:
    """True poses sampled at increasing times (s); the pose at any instant between two samples
    by linear interpolation (the samples are a SYNC period apart, the motion smooth)."""

    def __init__(self) -> None:
        self.times: deque[float] = deque()
        self.poses: deque[np.ndarray] = deque()

    def covers(self, t: float) -> bool:
        """True when a sample at or after t is already recorded."""
        return bool(self.times) and t <= self.times[-1]

    def add(self, t: float, pose: np.ndarray) -> None:
        self.times.append(t)
        self.poses.append(np.asarray(pose, float))

    def forget_before(self, t: float) -> None:
        """Drop the samples no longer needed for instants >= t (one before t is kept)."""
        while len(self.times) > 1 and self.times[1] <= t:
            self.times.popleft()
            self.poses.popleft()

    def at(self, t: float) -> np.ndarray:
        times = self.times
        index = bisect_left(times, t)
        if index == 0:
            return self.poses[0]
        if index >= len(times):
            return self.poses[-1]
        share = (t - times[index - 1]) / (times[index] - times[index - 1])
        return self.poses[index - 1] + share * (self.poses[index] - self.poses[index - 1])


class SimulatedCameras(ClosingSource):
    """Renders the rig of `true_geometry`, seen by `cameras` (where they really are), at the
    pose its `extensions()` (m) give at `clock()` (s), as `behaviour` says cameras behave.
    `poll(now)`: the pairs delivered by clock time `now` (lockstep); `read()`: the next pair,
    waiting (with `sleep`) until its delivery on the clock (real time). `leg_growth(t)`: the
    legs' thermal growth (m, (6,)) at clock time t; `since_calibration` (s): the mounts'
    drift time at clock zero."""

    def __init__(
        self,
        true_geometry: Geometry,
        cameras: StereoCameras,
        extensions: Callable[[], Sequence[float]],
        clock: Callable[[], float],
        seed: int = 0,
        behaviour: CameraBehaviour = CameraBehaviour(),
        leg_growth: Callable[[float], np.ndarray] | None = None,
        since_calibration: float = 0.0,
        options: RenderOptions | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        self.behaviour = behaviour
        options = options or RenderOptions(blur=behaviour.blur, noise=behaviour.noise)
        self.renderer = StereoRenderer(true_geometry, cameras, seed, options)
        self.cameras = cameras
        self._truth = PoseFromExtensions(true_geometry, leg_growth)
        self._extensions, self._clock, self._sleep = extensions, clock, sleep
        self._history = TruthHistory()
        self._next: int | None = None  # the next exposure's index
        self._rng = np.random.default_rng([seed, 23])
        self._drift_axes = [self._unit(self._rng.normal(size=3)) for _ in cameras.views]
        self._light_phase = float(self._rng.uniform(0.0, 2.0 * math.pi))
        self.since_calibration = since_calibration

    @staticmethod
    def _unit(vector: np.ndarray) -> np.ndarray:
        return vector / np.linalg.norm(vector)

    # ---------------------------------------------------------------- the timing model

    def exposure_middle(self, k: int, view: int = 0) -> float:
        """Middle of exposure k of a camera (s): k / rate, the right camera `skew` later."""
        return k / self.behaviour.rate + view * self.behaviour.skew

    def delivery(self, k: int) -> float:
        """When pair k is delivered (s)."""
        return self.exposure_middle(k) + self.behaviour.latency

    def sample(self, now: float) -> None:
        """Record the true pose at clock time `now` (once per instant)."""
        if self._history.covers(now):
            return
        self._history.add(now, self._truth(self._extensions(), now))
        if self._next is None:  # the first exposure that starts after the first sample
            b = self.behaviour
            self._next = math.ceil((now + b.exposure / 2) * b.rate - EPSILON)

    def _pending(self) -> int:
        """The index of the next pair (the first sample sets the first one)."""
        if self._next is None:
            raise RuntimeError("SimulatedCameras: no pair before the first sample")
        return self._next

    def poll(self, now: float) -> list[StereoFrame]:
        """The pairs delivered by clock time `now` (s), oldest first (lost ones left out)."""
        self.sample(now)
        frames = []
        while self.delivery(self._pending()) <= now + EPSILON:
            frame = self._take()
            if frame is not None:
                frames.append(frame)
        return frames

    def read(self) -> StereoFrame:
        """The next pair, returned at its delivery time on the clock (blocks, sampling the
        true pose meanwhile); lost pairs are waited through."""
        while True:
            self.sample(self._clock())
            k = self._pending()
            exposed = self.exposure_middle(k, 1) + self.behaviour.exposure / 2
            self._wait_until(exposed)
            frame = self._take()
            self._wait_until(self.delivery(k))
            if frame is not None:
                return frame

    def _wait_until(self, deadline: float) -> None:
        while True:
            now = self._clock()
            self.sample(now)
            if now >= deadline - EPSILON:
                return
            self._sleep(min(deadline - now, SAMPLE_PERIOD))

    def _take(self) -> StereoFrame | None:
        """Render pair `_next` (None when it is lost) and move on to the next."""
        k, b = self._pending(), self.behaviour
        self._next = k + 1
        lost = b.drop > 0 and self._rng.random() < b.drop
        jitter = (
            float(np.clip(self._rng.normal(0.0, b.jitter), -3 * b.jitter, 3 * b.jitter))
            if b.jitter > 0
            else 0.0
        )
        if lost:
            return None
        middle = self.exposure_middle(k)
        gain = b.lighting.gain(self.since_calibration + middle, self._light_phase)
        images = [
            self.renderer.render_view(view, self._exposure_poses(k, view, camera), camera, gain)
            for view, camera in enumerate(self.cameras_at(middle))
        ]
        self._history.forget_before(self.exposure_middle(k + 1) - b.exposure / 2)
        right = self.exposure_middle(k, 1) + jitter if b.stamp_each_view else None
        return StereoFrame(middle + jitter, images[0], images[1], right)

    def cameras_at(self, t: float):
        """(left, right) where the cameras really are at clock time t (s): each turned by its
        mount's drift since calibration about its own axis."""
        drift = self.behaviour.mount_drift
        elapsed = self.since_calibration + t
        return [
            camera
            if drift[view] == 0
            else turned_camera(camera, self._drift_axes[view] * drift[view] * elapsed)
            for view, camera in enumerate(self.cameras.views)
        ]

    def _exposure_poses(self, k: int, view: int, camera) -> list[np.ndarray]:
        """The true poses across one camera's exposure k: one for an instantaneous exposure or
        a still platform, else enough that the markers' images move <= BLUR_STEP px between two."""
        middle, half = self.exposure_middle(k, view), self.behaviour.exposure / 2
        if half == 0:
            return [self._history.at(middle)]
        start, end = self._history.at(middle - half), self._history.at(middle + half)
        geometry = self.renderer.geometry
        moved = camera.project(platform_points_in_base(geometry, end, geometry.markers)) - camera.project(
            platform_points_in_base(geometry, start, geometry.markers)
        )
        count = min(
            MAX_SUBRENDERS, max(1, math.ceil(float(np.max(np.linalg.norm(moved, axis=1))) / BLUR_STEP))
        )
        if count == 1:
            return [self._history.at(middle)]
        return [self._history.at(middle - half + (i + 0.5) * 2 * half / count) for i in range(count)]


# ---------------------------------------------------------------- the `sim:` camera kind


def check(argument: str, text: str) -> None:
    """`sim:T` (a true-geometry file) or `sim:WORLD` (a preset name or world file)."""
    if not argument:
        raise InputError(
            f"--camera {text}: expected sim:T with T a true-geometry file, or sim:WORLD "
            "(ideal, lab, paper or a world file)"
        )
    if is_world(argument):
        load_world(argument)
    else:
        load_geometry(argument)


def open_simulated(argument: str, context: CameraContext) -> SimulatedCameras:
    """The `sim:` source: renders the rig at the extensions `context` gives. With a world, its
    true geometry (a file, or the host's plus seeded manufacturing errors), true cameras and
    behaviour (the frame rate from `context.camera_rate` if given); with a geometry file T,
    cameras at `context.true_cameras` (default: the host's) that expose instantly."""
    if context.cameras is None or context.extensions is None:
        raise InputError(
            f"--camera sim:{argument}: simulated cameras need a cameras file and the rig's extensions"
        )
    if is_world(argument):
        if context.geometry is None:
            raise InputError(
                f"--camera sim:{argument}: a simulated world needs the geometry the host plans with"
            )
        world = with_camera_overrides(load_world(argument), rate=context.camera_rate)
        truth = truth_of(world, context.geometry, context.seed, true_cameras=context.true_cameras)
        return SimulatedCameras(
            truth.geometry,
            truth.cameras,
            context.extensions,
            context.clock,
            context.seed,
            truth.behaviour,
            truth.leg_growth,
            truth.since_calibration,
        )
    behaviour = (
        CameraBehaviour() if context.camera_rate is None else CameraBehaviour(rate=context.camera_rate)
    )
    cameras = context.true_cameras or context.cameras
    return SimulatedCameras(
        load_geometry(argument), cameras, context.extensions, context.clock, context.seed, behaviour
    )
