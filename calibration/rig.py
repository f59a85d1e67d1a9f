"""Driving the rig for calibration: a tour of poses in one open-loop run (checked moves, a
settling hold and a measuring hold at each pose) and the session around it (bus or in-process
simulated rig, link nodes brought up, cameras and vision beside the SYNC loop, everything
stopped again).

Used by `collect` (extensions + measured poses) and `register` (measured markers).
Lengths m, angles rad, times s.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from host.geometry import Geometry
from host.kinematics import forward_kinematics
from protocol.frames import SYNC_PERIOD
from stewart_common.errors import InputError, JobError

Log = Callable[[str], None]

#: Moves keep the legs below this fraction of the leg speed and acceleration limits.
LEG_SPEED_MARGIN = 0.8


@dataclass(frozen=True)
class VisitSettings:
    """Timing (s) and speeds of a visit."""

    settle: float = 1.0  # held at each pose before measuring
    measure: float = 0.5  # then held this long, measuring
    min_measurements: int = 3  # fewer valid measurements: the pose counts as not measured
    max_velocity: tuple = (0.15, 0.15, 0.15, 0.3, 0.3, 0.3)  # of the moves, m/s and rad/s per axis
    max_acceleration: tuple = (0.5, 0.5, 0.5, 1.0, 1.0, 1.0)  # m/s², rad/s² (the legs' limits may slow them)


class _Windows:
    """The vision feed (host.vision_feed) as the loop sees it during a tour: measurements are
    taken only inside each pose's measuring window (clock s from the run's start) and handed to
    `on_pose(index, measurements)` when the window closes; everything else is the feed's own
    (publish_extensions goes through, so simulated cameras render what the legs report)."""

    def __init__(self, feed, clock, windows: list[tuple[float, float]], on_pose: Callable) -> None:
        self.feed, self.clock, self.windows, self.on_pose = feed, clock, windows, on_pose
        self.start: float | None = None
        self.current = 0
        self.inside = False
        self.measurements: list = []

    def poll(self) -> list:
        now = self.clock.now()
        self.start = now if self.start is None else self.start
        elapsed = now - self.start
        while self.current < len(self.windows) and elapsed >= self.windows[self.current][1] - 1e-9:
            self._close()
        if self.current >= len(self.windows) or elapsed < self.windows[self.current][0] - 1e-9:
            return []
        if not self.inside:
            self.feed.poll()  # what was measured before the window: the platform may have been moving
            self.inside = True
            return []
        found = self.feed.poll()
        self.measurements.extend(found)
        return found

    def finish(self) -> None:
        """Close the windows the run did not reach (the last one ends with the run)."""
        while self.current < len(self.windows):
            self._close()

    def _close(self) -> None:
        self.on_pose(self.current, self.measurements)
        self.current, self.inside, self.measurements = self.current + 1, False, []

    def __getattr__(self, name):
        return getattr(self.feed, name)


def plan_tour(geometry: Geometry, start: np.ndarray, targets: np.ndarray, settings: VisitSettings):
    """One trajectory through every target (each move checked, then `settle` + `measure` s
    held) and each target's measuring window (start, end) in s from the trajectory's start."""
    from host.trajectory import concatenate, hold

    pieces, windows, elapsed, here = [], [], 0.0, np.asarray(start, dtype=float)
    for target in np.asarray(targets, dtype=float):
        piece = checked_move(geometry, here, hold(target, settings.settle + settings.measure), settings)
        windows.append((elapsed + piece.lead_time + settings.settle, elapsed + piece.duration))
        pieces.append(piece)
        elapsed += piece.duration
        here = target
    return concatenate(*pieces), windows


def run_tour(
    manager,
    geometry: Geometry,
    targets: np.ndarray,
    vision,
    on_pose: Callable,
    settings: VisitSettings = VisitSettings(),
    stop_signals=None,
    log: Log = lambda message: None,
) -> None:
    """Drive the rig through every target in one open-loop run and call on_pose(index,
    measurements) after each measuring window. The whole tour is planned and checked
    (workspace, leg speeds) before the legs are enabled, and the SYNC cycle never pauses
    between poses (a real node faults after 15 ms without a setpoint); the legs are disabled
    at the end. Any failure stops the legs in a controlled way (host.loop.ClosedLoop)."""
    from host.loop.closed_loop import ClosedLoop, LoopSettings

    if len(targets) == 0:
        return
    trajectory, windows = plan_tour(geometry, current_pose(geometry, manager), targets, settings)
    log(f"tour of {len(targets)} poses: {trajectory.duration:.1f} s")
    watched = _Windows(vision, manager.clock, windows, on_pose)
    # planning took a while without SYNC: heartbeats first, or the nodes refuse to enable
    started = manager.clock.now()
    manager.idle_until(lambda: manager.clock.now() - started >= REVIVE_TIME, timeout=2 * REVIVE_TIME)
    manager.enable()
    ClosedLoop(manager, geometry, watched, settings=LoopSettings(closed_loop=False)).run(
        trajectory, stop_signals=stop_signals
    )
    watched.finish()
    manager.disable()


def checked_move(geometry: Geometry, here: np.ndarray, then, settings: VisitSettings):
    """The move from `here` into `then`, as fast as the settings allow but slowed down so the
    legs stay within LEG_SPEED_MARGIN of host.trajectory's leg speed and acceleration limits;
    checked with check_motion (workspace and limits) before it is returned."""
    from host.kinematics import leg_lengths_batch
    from host.trajectory import (
        DEFAULT_MAX_LEG_ACCELERATION,
        DEFAULT_MAX_LEG_VELOCITY,
        check_motion,
        lead_in,
    )

    velocity, acceleration = (
        np.asarray(settings.max_velocity, float),
        np.asarray(settings.max_acceleration, float),
    )
    move = lead_in(here, then, velocity, acceleration)
    period = SYNC_PERIOD
    lengths = leg_lengths_batch(
        geometry, move.sample_many(np.arange(-1, move.duration / period + 2) * period)
    )
    speed = np.max(np.abs(np.diff(lengths, axis=0))) / period
    accel = np.max(np.abs(np.diff(lengths, n=2, axis=0))) / period**2
    scale = min(
        1.0,
        LEG_SPEED_MARGIN * DEFAULT_MAX_LEG_VELOCITY / max(speed, 1e-12),
        np.sqrt(LEG_SPEED_MARGIN * DEFAULT_MAX_LEG_ACCELERATION / max(accel, 1e-12)),
    )
    if scale < 1.0:
        move = lead_in(here, then, velocity * scale, acceleration * scale**2)
    check_motion(geometry, move)
    return move


def current_pose(geometry: Geometry, manager) -> np.ndarray:
    """Where the platform is, from the extensions the legs report (with `geometry`)."""
    reported = np.asarray(manager.extensions(), dtype=float)
    if not np.all(np.isfinite(reported)):
        raise JobError("the legs have not reported their extensions")
    return forward_kinematics(geometry, geometry.leg_length_at_zero + reported).pose


def add_rig_arguments(parser, required: bool = True) -> None:
    """The options that say which rig and cameras to drive (shared by collect and register):
    the host's bus and camera options (host.commands.run) and the in-process simulated rig."""
    from host.commands.run import add_bus_options, add_camera_options

    bus = parser.add_mutually_exclusive_group(required=required)
    add_bus_options(parser, can_group=bus)
    bus.add_argument(
        "--sim",
        nargs="?",
        const=True,
        metavar="T",
        help="instead of a bus: six firmware_sim nodes in this process, in lockstep, on a simulated "
        "rig of true geometry --true-geometry, watched by simulated cameras (`--sim T` is the "
        "older spelling of `--sim --true-geometry T`)",
    )
    parser.add_argument(
        "--true-geometry", metavar="T", help="with --sim: the simulated rig's real geometry (a geometry file)"
    )
    add_camera_options(
        parser, required=False, default_note=" (default with --sim: sim:T, T the true geometry)"
    )
    parser.add_argument(
        "--render-cameras", dest="true_cameras", help=argparse.SUPPRESS
    )  # --true-cameras before
    parser.add_argument(
        "--settle",
        type=float,
        default=VisitSettings.settle,
        metavar="S",
        help=f"hold before measuring at each pose (s, default {VisitSettings.settle:g})",
    )
    parser.add_argument(
        "--measure",
        type=float,
        default=VisitSettings.measure,
        metavar="S",
        help=f"measure for this long at each pose (s, default {VisitSettings.measure:g})",
    )


def true_geometry(args) -> str | None:
    """The simulated rig's true geometry file with --sim (`--sim T` or `--sim --true-geometry
    T`), None on a bus; InputError when --sim and --true-geometry disagree or one is missing."""
    old = args.sim if isinstance(args.sim, str) else None
    if old is not None and args.true_geometry is not None:
        raise InputError("--sim T and --true-geometry T: give the true geometry once")
    if args.sim is None:
        if args.true_geometry is not None:
            raise InputError("--true-geometry: only with --sim (the simulated rig)")
        return None
    path = old or args.true_geometry
    if path is None:
        raise InputError("--sim: needs --true-geometry T, the simulated rig's real geometry")
    return path


def visit_settings(args) -> VisitSettings:
    """VisitSettings from the parsed options, checked (and the camera rate: vision_rate)."""
    for option, value in (("--settle", args.settle), ("--measure", args.measure)):
        if not value > 0:
            raise InputError(f"{option}: must be > 0 s, got {value}")
    vision_rate(args)
    return VisitSettings(settle=args.settle, measure=args.measure)


def vision_rate(args) -> float:
    """The cameras' rate as `stewart-host run` takes it (host.commands.run.camera_rate), Hz."""
    from host.commands.run import camera_rate, simulated_world

    return camera_rate(args.camera_rate, simulated_world(camera_spec(args)))


#: Seconds of idle SYNC and heartbeats between planning a tour and enabling the legs.
REVIVE_TIME = 0.2


def camera_spec(args):
    """The --camera spec, or with --sim and no --camera the simulated cameras of that rig."""
    from host.vision.sources import parse_camera_spec

    if args.camera:
        return parse_camera_spec(args.camera)
    simulated = true_geometry(args)
    if simulated is not None:
        return parse_camera_spec(f"sim:{simulated}")
    raise InputError("--camera: needed with --can (opencv:I,J, files:DIR or sim:T)")


def true_cameras(args):
    """The cameras of --true-cameras (InputError unless the cameras are simulated), or None."""
    from host.vision.cameras import load_cameras

    if not args.true_cameras:
        return None
    if not camera_spec(args).simulated:
        raise InputError(f"--true-cameras: only for simulated cameras (sim:...), not {args.camera}")
    return load_cameras(args.true_cameras)


@contextlib.contextmanager
def rig_session(args, meter, seed: int = 0, files: tuple[str, str] | None = None):
    """(manager, vision feed, stop signals) for the rig the options name, the nodes up and the
    cameras started (host.loop.session.RigSession; run_tour enables and disables the legs).
    Simulated cameras are where --true-cameras says (default: `meter`'s cameras); `files`
    (geometry, cameras paths): in real time, vision in a child process; without them (the
    caller needs the markers, not just the pose) in a thread with `meter`."""
    from host.geometry import load_geometry
    from host.loop.session import RigSession, RigTarget

    camera = camera_spec(args)
    placed = true_cameras(args)
    simulated = true_geometry(args)
    target = RigTarget(
        args.can,
        args.interface,
        lockstep=args.lockstep,
        simulated=load_geometry(simulated) if simulated is not None else None,
        seed=seed,
    )
    with RigSession(target, clear_faults=args.clear_faults) as session:
        vision = session.open_vision(
            camera,
            meter,
            vision_rate(args),
            files=files,
            true_cameras=placed,
            true_cameras_path=args.true_cameras,
        )
        yield session.manager, vision, session.stop
