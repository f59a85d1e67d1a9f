"""The simulated rig: six firmware_sim nodes in lockstep on a synchronous in-process bus, a
true geometry only the simulation knows, and the ground-truth pose from forward kinematics
of that true geometry on the extensions the actuators really reached.

`perturbed_geometry` makes the manufacturing errors `stewart-host sim` simulates:
every joint coordinate and every leg zero off by a seeded amount up to ±2 mm.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim import FirmwareRuntime
from firmware_sim.runtime import ENGINES
from host.geometry import Geometry
from host.kinematics import forward_kinematics
from host.loop.link import DEFAULT_LEAD, LinkManager, LockstepClock
from host.vision.cameras import Camera, StereoCameras
from stewart_common.directbus import DirectBus

MANUFACTURING_ERROR = 0.002  # m, largest error per joint coordinate and per leg zero
#: What a board calibration good by the usual standard leaves, largest error of each kind:
BOARD_PRINCIPAL_ERROR = 0.5  # px, on cx and cy
BOARD_ROTATION_ERROR = 0.2e-3  # rad, each camera's rotation (about its centre)
BOARD_FOCAL_ERROR = 1e-3  # relative, on fx and fy
BOARD_BASELINE_ERROR = 1e-4  # m, the right camera along the baseline


def perturbed_geometry(
    nominal: Geometry,
    seed: int,
    error: float = MANUFACTURING_ERROR,
    leg_zero_error: float | None = None,
    normal: bool = False,
) -> Geometry:
    """`nominal` with each base/platform joint coordinate moved by an independent uniform draw
    in [-error, +error] (m) and each leg_length_at_zero by one in ±leg_zero_error (m; None:
    ±error), or, `normal`, by normal draws of those standard deviations (issue 25's rigs).
    Markers stay where they are: they are the measurement's reference and are surveyed on the
    real platform."""
    rng = np.random.default_rng(seed)
    legs = error if leg_zero_error is None else leg_zero_error

    def draw(size: float, shape) -> np.ndarray:
        return rng.normal(0.0, size, shape) if normal else rng.uniform(-size, size, shape)

    kind = "normal sigma " if normal else ""
    errors = f"{kind}{error * 1e3:g} mm errors" + ("" if legs == error else f", leg zeros {legs * 1e3:g} mm")
    return nominal.with_changes(
        base_joints=nominal.base_joints + draw(error, (6, 3)),
        platform_joints=nominal.platform_joints + draw(error, (6, 3)),
        leg_length_at_zero=nominal.leg_length_at_zero + draw(legs, 6),
        source=f"{nominal.source} + {errors} (seed {seed})",
    )


def perturbed_cameras(
    cameras: StereoCameras,
    seed: int,
    principal: float = BOARD_PRINCIPAL_ERROR,
    rotation: float = BOARD_ROTATION_ERROR,
    focal: float = BOARD_FOCAL_ERROR,
    baseline: float = BOARD_BASELINE_ERROR,
) -> StereoCameras:
    """`cameras` with seeded errors of a good board calibration, each a uniform draw within ±
    its bound: cx, cy (px), fx, fy (relative), each camera turned about its optical centre by
    an angle (rad) about a random axis, the right camera moved along the baseline (m).
    Distortion is left as it is."""
    rng = np.random.default_rng([seed, 17])
    along = (cameras.right.centre - cameras.left.centre) / cameras.baseline
    moved = []
    for index, camera in enumerate(cameras.views):
        K = camera.K.copy()
        K[0, 0] *= 1 + rng.uniform(-focal, focal)
        K[1, 1] *= 1 + rng.uniform(-focal, focal)
        K[:2, 2] += rng.uniform(-principal, principal, 2)
        axis = rng.normal(size=3)
        turn = axis / np.linalg.norm(axis) * rng.uniform(-rotation, rotation)
        centre = camera.centre + (along * rng.uniform(-baseline, baseline) if index == 1 else 0.0)
        moved.append(
            turned_camera(
                Camera(camera.name, K, camera.dist, camera.R, camera.t, camera.image_size), turn, centre
            )
        )
    return StereoCameras(
        moved[0], moved[1], source=f"{cameras.source} + board-calibration errors (seed {seed})"
    )


def turned_camera(camera: Camera, rotation_vector, centre=None) -> Camera:
    """`camera` turned by a rotation vector (rad, camera frame) about its optical centre, and
    moved to `centre` (m, base frame) if given."""
    import cv2

    centre = camera.centre if centre is None else np.asarray(centre, float)
    R = cv2.Rodrigues(np.asarray(rotation_vector, float).reshape(3, 1))[0] @ camera.R
    return Camera(camera.name, camera.K, camera.dist, R, -R @ centre, camera.image_size)


def check_engine(engine: str) -> None:
    """A JobError now if firmware_sim's `engine` cannot run here (the C engine's library not
    built): before a run directory is made."""
    ENGINES[engine]()


class PoseFromExtensions:
    """The platform pose (relative to home) of `geometry` for six actuator extensions (m),
    by forward kinematics warm-started from the previous answer. `leg_growth(t)` (m, (6,)):
    how much longer each leg really is at time t (s) than the geometry says (thermal growth)."""

    def __init__(self, geometry: Geometry, leg_growth: Callable[[float], np.ndarray] | None = None) -> None:
        self.geometry = geometry
        self.leg_growth = leg_growth
        self._last = np.zeros(6)

    def __call__(self, extensions, t: float = 0.0) -> np.ndarray:
        lengths = self.geometry.leg_length_at_zero + np.asarray(extensions, dtype=float)
        if self.leg_growth is not None:
            lengths = lengths + self.leg_growth(t)
        self._last = forward_kinematics(self.geometry, lengths, self._last).pose
        return self._last


class SimulatedRig:
    """The nodes' side of the simulation: six firmware_sim nodes in lockstep on a synchronous
    in-process bus (stewart_common.directbus: each frame reaches the others inside `send`, so a
    lockstep cycle runs in one thread), their logic run by `engine` (firmware_sim's "python" or
    "c"), and the true geometry (None: no truth is asked for).
    `link()` is the host's end: a LinkManager on `host_bus`; `node_bus` and `host_bus` carry
    the DirectBus fault hooks (filter, gone) for tests."""

    def __init__(
        self,
        true_geometry: Geometry | None,
        seed: int = 0,
        firmware_config=None,
        leg_growth: Callable[[float], np.ndarray] | None = None,
        engine: str = "python",
    ) -> None:
        self.true_geometry = true_geometry
        self._hub: list = []
        self.node_bus = DirectBus(self._hub)
        self.host_bus = DirectBus(self._hub)
        try:
            self.firmware = FirmwareRuntime(
                self.node_bus, clock="lockstep", config=firmware_config, seed=seed, engine=engine
            )
        except BaseException:  # e.g. the C engine's library missing: the buses go with the rig
            self.host_bus.shutdown()
            self.node_bus.shutdown()
            raise
        self.node_bus.deliver = self.firmware.on_message_received
        self._truth = PoseFromExtensions(true_geometry, leg_growth) if true_geometry is not None else None

    def link(self, listeners=(), lead: float = DEFAULT_LEAD) -> LinkManager:
        """The host's LinkManager on this rig, in lockstep; `listeners` (a CAN log) see every
        frame on the bus in bus order. Every reply arrives inside send(), so the manager never
        waits for one (a missing reply cannot come later)."""
        for listener in listeners:
            DirectBus.monitor(self._hub, listener)
        manager = LinkManager(self.host_bus, clock=LockstepClock(), lead=lead, reply_timeout=0.0)
        self.host_bus.deliver = manager.receive
        return manager

    def true_extensions(self) -> list[float]:
        """The actuators' real extensions (m), node order 1..6."""
        return [self.firmware.nodes[n].true_extension for n in sorted(self.firmware.nodes)]

    def true_pose(self, t: float = 0.0) -> np.ndarray:
        """The platform's real pose now (relative to home): FK of the true geometry, its legs
        grown as they are at clock time t (s)."""
        if self._truth is None:
            raise RuntimeError("SimulatedRig.true_pose: the rig was made without its true geometry")
        return self._truth(self.true_extensions(), t)

    def close(self) -> None:
        for end in self._hub:  # the nodes', the host's and any monitors'
            end.shutdown()

    def __enter__(self) -> SimulatedRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
