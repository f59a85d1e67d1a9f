"""Desired-pose trajectories: the paper's experiment, smooth point-to-point moves, holds,
waypoint files, and the motion check that runs before the first frame is sent.

Poses are (x, y, z, alpha, beta, theta) relative to home, SI units
(m, rad); times in seconds from the trajectory's start. Every trajectory is clamped: before
0 it is at its first pose, after `duration` at its last, with zero velocity.

The maths is pure; `load_trajectory` is the only function that touches a file.
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from host.cliutil import format_pose
from host.geometry import Geometry
from host.kinematics import POSE_AXES, leg_lengths_batch
from host.reach import Reachability
from host.workspace import WorkspaceLimits
from protocol.frames import SYNC_RATE
from stewart_common.errors import InputError
from stewart_common.files import (
    as_array,
    as_float,
    check_keys,
    parse_csv_table,
    parse_yaml_mapping,
    read_text,
    require,
)

#: The paper's motion limits (§4): x, y 150 mm; z 50 mm; alpha, beta 5 deg; theta 10 deg.
PAPER_LIMITS = (0.150, 0.150, 0.050, math.radians(5), math.radians(5), math.radians(10))
#: Pose-space limits for moves when a caller has none of its own (m/s, rad/s; m/s², rad/s²).
DEFAULT_MAX_VELOCITY = (0.05, 0.05, 0.05, math.radians(5), math.radians(5), math.radians(5))
DEFAULT_MAX_ACCELERATION = (0.2, 0.2, 0.2, math.radians(20), math.radians(20), math.radians(20))
#: Leg-space limits (m/s, m/s²): below firmware_sim's 0.20 m/s pump-flow saturation.
DEFAULT_MAX_LEG_VELOCITY = 0.15
DEFAULT_MAX_LEG_ACCELERATION = 1.0
#: The longest trajectory check_motion takes (s): two hours is 1.44 M setpoints to check at 200 Hz.
MAX_DURATION = 7200.0
#: Setpoints check_motion checks at once (a block's arrays stay small).
CHECK_BLOCK = 4096
#: Relative slack on limit comparisons, so a move planned exactly at a limit passes.
_TOLERANCE = 1e-9
#: Axes moving less than this (m or rad) do not limit a move's duration.
_MIN_MOVE = 1e-12
#: Largest jump (m or rad) allowed where two concatenated pieces meet.
_JOIN_TOLERANCE = 1e-9


class Trajectory(ABC):
    """A desired pose as a function of time. Subclasses implement `_evaluate`; the public
    methods clamp times to [0, duration]."""

    duration: float = 0.0  # s
    source: str = "trajectory"  # named in error messages (a file name for loaded ones)
    lead_time: float = 0.0  # s of lead_in's move before the trajectory proper begins

    def sample(self, t: float) -> np.ndarray:
        """Pose (6,) at time t (s)."""
        return self.sample_many(np.array([t], dtype=float))[0]

    def sample_many(self, times) -> np.ndarray:
        """Poses (N, 6) at the times (N,) in s, vectorised."""
        return self._evaluate(self._clamp(times), 0)

    def velocity_many(self, times) -> np.ndarray:
        """Pose rates (N, 6) in m/s and rad/s (Euler-angle rates); zero outside [0, duration]."""
        times = np.asarray(times, dtype=float).reshape(-1)
        out = self._evaluate(self._clamp(times), 1)
        out[(times < 0) | (times > self.duration)] = 0.0
        return out

    def _clamp(self, times) -> np.ndarray:
        return _clamped(np.asarray(times, dtype=float).reshape(-1), self.duration)

    @abstractmethod
    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        """Poses (derivative 0) or their rates (1) at clamped times (N,) -> (N, 6)."""

    def targets(self) -> tuple[np.ndarray, np.ndarray]:
        """The poses it is sent to, with their times: (K,) s and (K, 6). Here its end (a
        move's goal, a hold's pose); waypoints and sequences say more."""
        return np.array([self.duration]), self.end[None, :]

    @property
    def start(self) -> np.ndarray:
        """First pose (6,)."""
        return self.sample(0.0)

    @property
    def end(self) -> np.ndarray:
        """Last pose (6,)."""
        return self.sample(self.duration)


class Profile:
    """A scalar motion profile s(t) from rest at s=0: consecutive segments of constant jerk,
    each given as (duration s, acceleration at its start, jerk). Trapezoids have zero jerk."""

    def __init__(self, segments: list[tuple[float, float, float]]):
        segments = [(float(d), float(a), float(j)) for d, a, j in segments if d > 0]
        self.durations = np.array([d for d, _, _ in segments])
        self.starts = np.concatenate(([0.0], np.cumsum(self.durations)))[:-1]
        self.duration = float(self.durations.sum()) if segments else 0.0
        self.accelerations = np.array([a for _, a, _ in segments])
        self.jerks = np.array([j for _, _, j in segments])
        positions, velocities = [0.0], [0.0]
        for d, a, j in segments:
            positions.append(positions[-1] + velocities[-1] * d + a * d * d / 2 + j * d**3 / 6)
            velocities.append(velocities[-1] + a * d + j * d * d / 2)
        self.positions = np.array(positions[:-1])
        self.velocities = np.array(velocities[:-1])
        self.final = positions[-1]
        #: per segment its start (s), s, ds/dt, acceleration and jerk at its start: one
        #: gather per evaluation instead of five
        self._table = np.array([self.starts, self.positions, self.velocities, self.accelerations, self.jerks])

    def evaluate(self, times: np.ndarray, derivative: int = 0) -> np.ndarray:
        """s, ds/dt or d²s/dt² at times already clamped to [0, duration]."""
        if self.duration == 0:
            return np.zeros_like(times)
        # starts[0] is 0 and the times are clamped: every index is a segment's
        start, position, velocity, a, j = self._table[:, self.starts.searchsorted(times, side="right") - 1]
        tau = times - start
        if derivative == 0:
            return position + velocity * tau + a * tau**2 / 2 + j * tau**3 / 6
        if derivative == 1:
            return velocity + a * tau + j * tau**2 / 2
        return a + j * tau


class ProfileTrajectory(Trajectory):
    """pose(t) = origin + direction * s(t): every axis moves in step along one straight line in
    pose space, so all axes start, reverse and finish together."""

    def __init__(self, origin, direction, profile: Profile, source: str = "trajectory"):
        self.origin = np.asarray(origin, dtype=float).copy()
        self.direction = np.asarray(direction, dtype=float).copy()
        self.profile = profile
        self.duration = profile.duration
        self.source = source

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        s = self.profile.evaluate(times, derivative)[:, None] * self.direction
        return s + self.origin if derivative == 0 else s


class Hold(Trajectory):
    """Stay at one pose for `duration` seconds."""

    def __init__(self, pose, duration: float, source: str = "trajectory"):
        self.pose = _pose(pose, "hold pose")
        if not duration >= 0:
            raise InputError(f"{source}: hold: duration must be >= 0 s, got {duration}")
        self.duration = float(duration)
        self.source = source

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        value = self.pose if derivative == 0 else np.zeros(6)
        return np.tile(value, (len(times), 1))


class Waypoints(Trajectory):
    """Through timed waypoints by a shape-preserving cubic (PCHIP slopes): it never overshoots
    past neighbouring waypoints on any axis (so it stays where the waypoints say), velocity is
    continuous and acceleration finite. It starts and ends at rest (end slopes set to zero,
    which keeps the shape-preserving property)."""

    def __init__(self, times, poses, source: str = "trajectory"):
        times = np.asarray(times, dtype=float)
        poses = np.asarray(poses, dtype=float)
        self.source = source
        self.offset = float(times[0])
        self.duration = float(times[-1] - times[0])
        self.times, self.poses = times - self.offset, poses
        # imported here: scipy.interpolate (and the scipy.optimize it loads) takes 0.2-0.4 s,
        # which runs of the other trajectories (stewart-host sim) need not wait for
        from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

        slopes = PchipInterpolator(times, poses, axis=0).derivative()(times)
        slopes[0] = slopes[-1] = 0.0
        self.spline = CubicHermiteSpline(times - self.offset, poses, slopes, axis=0)

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        return self.spline(times, derivative)

    def targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Every waypoint."""
        return self.times, self.poses


class Sequence(Trajectory):
    """Trajectories one after another; each piece starts where the previous one ended."""

    def __init__(self, pieces: list[Trajectory], source: str = "trajectory"):
        self.pieces = pieces
        self.starts = np.concatenate(([0.0], np.cumsum([p.duration for p in pieces])))[:-1]
        self.duration = float(sum(p.duration for p in pieces))
        self.source = source

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        k = self.starts.searchsorted(times, side="right") - 1  # clamped times: each a piece's
        if len(times) == 1:  # the control loop's case: no masks
            return self._local(int(k[0]), times, derivative)
        out = np.empty((len(times), 6))
        for index in np.unique(k):
            chosen = k == index
            out[chosen] = self._local(index, times[chosen], derivative)
        return out

    def _local(self, index: int, times: np.ndarray, derivative: int) -> np.ndarray:
        """Piece `index` at sequence times (s) within it."""
        piece = self.pieces[index]
        return piece._evaluate(_clamped(times - self.starts[index], piece.duration), derivative)

    def targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Every piece's targets, in order."""
        parts = [piece.targets() for piece in self.pieces]
        times = np.concatenate([start + t for start, (t, _) in zip(self.starts, parts)])
        return times, np.concatenate([poses for _, poses in parts])


class Converted(Trajectory):
    """A trajectory given in other coordinates (a named frame's), seen through `convert`, a
    function of one pose (6,) -> (6,) (to the home convention, host.frames.ToHome; it must
    pickle for the trajectory to reach serve's control process): poses converted one by one,
    their rates by central differences over 2 * RATE_STEP s (what a setpoint's velocity needs)."""

    RATE_STEP = 1e-4  # s

    def __init__(self, inner: Trajectory, convert) -> None:
        self.inner, self.convert = inner, convert
        self.duration, self.source = inner.duration, inner.source

    def _converted(self, times: np.ndarray) -> np.ndarray:
        return np.array([self.convert(pose) for pose in self.inner.sample_many(times)]).reshape(-1, 6)

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        if derivative == 0:
            return self._converted(times)
        step = self.RATE_STEP
        return (self._converted(times + step) - self._converted(times - step)) / (2 * step)

    def targets(self) -> tuple[np.ndarray, np.ndarray]:
        times, poses = self.inner.targets()
        return times, np.array([self.convert(pose) for pose in poses]).reshape(-1, 6)


def paper_trajectory(duration: float = 20.0, limits=PAPER_LIMITS, blend: float = 0.5) -> Trajectory:
    """The paper's experiment (§4): "6-axis closed loop control ... at uniform velocities within
    20 seconds", to the limits x, y 150 mm, z 50 mm, alpha, beta 5°, theta 10°.

    Reading chosen: all six axes move together along one triangle wave, home -> +limits ->
    -limits -> home, at a uniform speed (each axis at |limit| * 4 / (duration - 1.5 * blend) per
    second: 31 mm/s for x with the defaults), every axis reaching its limit at the same instant.
    "Uniform velocities" says constant speed and "within 20 seconds" the whole run; moving all
    six at once is the hardest case for the legs (the paper's Fig. 9 shows every axis moving)
    and visits both ends of every axis. A pure triangle wave has infinite acceleration at its
    corners, so the start, the two reversals and the stop are constant-acceleration parabolic
    blends lasting `blend` seconds (half that at the start and stop), shaped so the blends
    touch the limits exactly; the acceleration is 2 * speed / blend (0.125 m/s² for x).
    """
    limits = _pose(limits, "limits")
    duration = float(duration)
    blend = float(blend)
    if not (blend > 0 and duration > 1.5 * blend):
        raise InputError(
            f"paper trajectory: need blend > 0 and duration > 1.5 * blend, got {duration} s, {blend} s"
        )
    speed = 4.0 / (duration - 1.5 * blend)  # of the unit profile (limits per second)
    accel = 2.0 * speed / blend
    half = blend / 2
    profile = Profile(
        [
            (half, accel, 0.0),
            (1.0 / speed - half, 0.0, 0.0),
            (blend, -accel, 0.0),
            (2.0 / speed - half, 0.0, 0.0),
            (blend, accel, 0.0),
            (1.0 / speed - half, 0.0, 0.0),
            (half, -accel, 0.0),
        ]
    )
    return ProfileTrajectory(np.zeros(6), limits, profile, source="paper trajectory")


def point_to_point(
    start,
    goal,
    max_velocity=DEFAULT_MAX_VELOCITY,
    max_acceleration=DEFAULT_MAX_ACCELERATION,
    profile: str = "trapezoid",
    max_jerk=None,
) -> Trajectory:
    """Rest-to-rest move from `start` (wherever the platform is) to `goal` along a straight
    line in pose space, all axes synchronised to finish together: the time is that of the
    slowest axis under its own limits (m/s, rad/s; m/s², rad/s² per axis).

    profile "trapezoid": constant acceleration, cruise, constant deceleration (a triangle when
    the cruise speed is not reached). "scurve": jerk-limited (seven phases, the double-S of
    Biagiotti & Melchiorri §3.4) so acceleration is continuous; `max_jerk` (6,) m/s³, rad/s³
    defaults to reaching max_acceleration in a quarter of the time it takes to reach
    max_velocity (jerk = 4 a² / v).
    """
    start, goal = _pose(start, "start"), _pose(goal, "goal")
    vmax = _positive(max_velocity, "max_velocity")
    amax = _positive(max_acceleration, "max_acceleration")
    delta = goal - start
    moving = np.abs(delta) > _MIN_MOVE
    if not np.any(moving):
        return Hold(goal, 0.0, source="move")
    # the unit profile s: 0 -> 1 must respect every moving axis's limit divided by its distance
    v = float(np.min(vmax[moving] / np.abs(delta[moving])))
    a = float(np.min(amax[moving] / np.abs(delta[moving])))
    if profile == "trapezoid":
        segments = _trapezoid(v, a)
    elif profile == "scurve":
        jerk = 4 * amax**2 / vmax if max_jerk is None else _positive(max_jerk, "max_jerk")
        segments = _double_s(v, a, float(np.min(jerk[moving] / np.abs(delta[moving]))))
    else:
        raise InputError(f"move: profile: expected 'trapezoid' or 'scurve', got {profile!r}")
    return ProfileTrajectory(start, delta, Profile(segments), source="move")


def _trapezoid(v: float, a: float) -> list[tuple[float, float, float]]:
    """Unit-distance rest-to-rest trapezoid under speed v and acceleration a."""
    ramp = v / a
    if ramp * v >= 1.0:  # the cruise speed is never reached: a triangle
        ramp = math.sqrt(1.0 / a)
        return [(ramp, a, 0.0), (ramp, -a, 0.0)]
    return [(ramp, a, 0.0), (1.0 / v - ramp, 0.0, 0.0), (ramp, -a, 0.0)]


def _double_s(v: float, a: float, j: float) -> list[tuple[float, float, float]]:
    """Unit-distance rest-to-rest jerk-limited profile under speed v, acceleration a, jerk j."""
    if v * j >= a * a:
        tj, ta = a / j, a / j + v / a
    else:
        tj = math.sqrt(v / j)
        ta = 2 * tj
    cruise = 1.0 / v - ta
    if cruise < 0:  # v is not reached
        cruise = 0.0
        tj = a / j
        ta = (a * a / j + math.sqrt(a**4 / j**2 + 4 * a)) / (2 * a)
        if ta < 2 * tj:  # nor is a
            tj = (1.0 / (2 * j)) ** (1 / 3)
            ta = 2 * tj
    peak = j * tj  # the acceleration actually reached
    flat = ta - 2 * tj
    return [
        (tj, 0.0, j),
        (flat, peak, 0.0),
        (tj, peak, -j),
        (cruise, 0.0, 0.0),
        (tj, 0.0, -j),
        (flat, -peak, 0.0),
        (tj, -peak, j),
    ]


def hold(pose, duration: float) -> Trajectory:
    """Stay at `pose` (6,) for `duration` seconds."""
    return Hold(pose, duration)


def concatenate(*trajectories: Trajectory) -> Trajectory:
    """One trajectory after another. Each must start where the previous one ends (within
    1e-9 m / rad), else InputError naming the piece."""
    if not trajectories:
        raise InputError("concatenate: no trajectories given")
    for index in range(1, len(trajectories)):
        jump = np.abs(trajectories[index].start - trajectories[index - 1].end)
        if np.max(jump) > _JOIN_TOLERANCE:
            axis = int(np.argmax(jump))
            raise InputError(
                f"{trajectories[index].source}: piece {index + 1} starts {_amount(axis, jump[axis])} away on "
                f"{POSE_AXES[axis]} from where piece {index} ends"
            )
    return Sequence(list(trajectories), source=trajectories[0].source)


def lead_in(
    start,
    trajectory: Trajectory,
    max_velocity=DEFAULT_MAX_VELOCITY,
    max_acceleration=DEFAULT_MAX_ACCELERATION,
    profile: str = "trapezoid",
) -> Trajectory:
    """A point-to-point move from `start` (where the platform is now) to the trajectory's first
    pose, then the trajectory. Its `lead_time` attribute (s) says when the trajectory proper begins."""
    approach = point_to_point(start, trajectory.start, max_velocity, max_acceleration, profile)
    whole = concatenate(approach, trajectory)
    whole.source = trajectory.source
    whole.lead_time = approach.duration
    return whole


# ---------------------------------------------------------------- files


def load_trajectory(path: str | os.PathLike) -> Trajectory:
    """A trajectory file (SI units):

    - CSV ``t,x,y,z,alpha,beta,theta`` with a header row: timed waypoints;
    - YAML ``waypoints: [{t: s, pose: [6]}, ...]``: timed waypoints;
    - YAML ``moves: [{pose: [6], hold: s}, ...]`` with ``max_velocity: [6]``,
      ``max_acceleration: [6]``, optional ``profile: trapezoid|scurve`` and ``start: [6]``
      (default home): point-to-point moves one after another, each followed by its hold.

    Waypoints are joined smoothly (see `Waypoints`: shape-preserving cubic, no overshoot, at
    rest at both ends); times are taken relative to the first waypoint's t.
    """
    _format(str(path))  # an unknown suffix is named before the file is read
    return parse_trajectory(read_text(path), str(path))


def parse_trajectory(text: str, source: str) -> Trajectory:
    """The text of a trajectory file named `source` (its suffix says the format, as for
    load_trajectory): what a client of serve sends, the server never opening its paths."""
    if _format(source) == "csv":
        table = parse_csv_table(text, source, ("t", *POSE_AXES))
        return waypoints(table[:, 0], table[:, 1:], source, "line {}: t", first=2)
    return _parse_yaml(parse_yaml_mapping(text, source), source)


def _format(source: str) -> str:
    """'csv' or 'yaml' from a trajectory file's name; InputError for another suffix."""
    suffix = Path(source).suffix.lower()
    if suffix in (".csv", ".yaml", ".yml"):
        return "csv" if suffix == ".csv" else "yaml"
    raise InputError(
        f"{source}: unknown trajectory format {suffix or '(no suffix)'}; expected .csv, .yaml or .yml"
    )


def _parse_yaml(data: dict, source: str) -> Trajectory:
    if ("waypoints" in data) == ("moves" in data):
        raise InputError(f"{source}: expected exactly one of 'waypoints' or 'moves'")
    if "waypoints" in data:
        check_keys(data, ("waypoints",), source)
        rows = _list(data["waypoints"], "waypoints", source)
        times, poses = [], []
        for index, row in enumerate(rows):
            field = f"waypoints[{index}]"
            if not isinstance(row, dict):
                raise InputError(f"{source}: {field}: expected a mapping with t and pose")
            check_keys(row, ("t", "pose"), source, f"{field}.")
            times.append(as_float(require(row, "t", f"{source}: {field}"), f"{field}.t", source))
            poses.append(as_array(require(row, "pose", f"{source}: {field}"), f"{field}.pose", source, (6,)))
        return waypoints(times, poses, source, "waypoints[{}].t")
    check_keys(data, ("moves", "max_velocity", "max_acceleration", "profile", "start"), source)
    vmax = as_array(require(data, "max_velocity", source), "max_velocity", source, (6,))
    amax = as_array(require(data, "max_acceleration", source), "max_acceleration", source, (6,))
    for name, values in (("max_velocity", vmax), ("max_acceleration", amax)):
        if np.any(values <= 0):
            raise InputError(f"{source}: {name}: every value must be > 0")
    profile = data.get("profile", "trapezoid")
    if profile not in ("trapezoid", "scurve"):
        raise InputError(f"{source}: profile: expected 'trapezoid' or 'scurve', got {profile!r}")
    here = as_array(data["start"], "start", source, (6,)) if data.get("start") is not None else np.zeros(6)
    pieces: list[Trajectory] = []
    for index, move in enumerate(_list(data["moves"], "moves", source)):
        field = f"moves[{index}]"
        if not isinstance(move, dict):
            raise InputError(f"{source}: {field}: expected a mapping with pose and optional hold")
        check_keys(move, ("pose", "hold"), source, f"{field}.")
        goal = as_array(require(move, "pose", f"{source}: {field}"), f"{field}.pose", source, (6,))
        pieces.append(point_to_point(here, goal, vmax, amax, profile))
        if move.get("hold") is not None:
            pieces.append(Hold(goal, as_float(move["hold"], f"{field}.hold", source, positive=True)))
        here = goal
    whole = concatenate(*pieces)
    whole.source = source
    return whole


def waypoints(times, poses, source: str, field: str = "t[{}]", first: int = 0) -> Trajectory:
    """Waypoints through timed poses, at least two, times increasing (InputError naming
    `field` formatted with the index + `first`)."""
    if len(times) < 2:
        raise InputError(f"{source}: need at least 2 waypoints, got {len(times)}")
    for index in range(1, len(times)):
        if not times[index] > times[index - 1]:
            raise InputError(
                f"{source}: {field.format(index + first)}: times must increase, got {times[index]} after {times[index - 1]}"
            )
    return Waypoints(times, poses, source=source)


def _list(value, field: str, source: str) -> list:
    if not isinstance(value, list) or not value:
        raise InputError(f"{source}: {field}: expected a non-empty list")
    return value


# ---------------------------------------------------------------- checks


def check_motion(
    geometry: Geometry,
    trajectory: Trajectory,
    rate: float = SYNC_RATE,
    max_leg_velocity=DEFAULT_MAX_LEG_VELOCITY,
    max_leg_acceleration=DEFAULT_MAX_LEG_ACCELERATION,
    limits: WorkspaceLimits = WorkspaceLimits(),
    max_velocity=None,
    max_acceleration=None,
    cameras=None,
) -> None:
    """Raise InputError naming the time (s), the leg or axis and the limit when the trajectory,
    sampled at `rate` (Hz, the SYNC rate) as the legs will receive it, leaves what is reachable
    (host.reach.Reachability of the geometry, `limits` and, when given, the `cameras`' views;
    the message says first how far the first target out of reach is, see
    Trajectory.targets) or breaks a limit: leg speed (m/s) and acceleration (m/s²), scalars or
    (6,), and, when given, pose-space speed and acceleration (6,) per axis. Speeds are the
    change between consecutive setpoints per period and accelerations the change of that, so a
    move planned exactly at its limits passes. At most MAX_DURATION s long. Run before the
    first frame; the limit broken first in time is the one named. The closed loop checks every
    point it sends, corrected, against the same limits (host.loop.closed_loop)."""
    for _ in motion_checks(
        Reachability(geometry, limits, cameras),
        trajectory,
        rate,
        max_leg_velocity,
        max_leg_acceleration,
        max_velocity,
        max_acceleration,
    ):
        pass


def motion_checks(
    model: Reachability,
    trajectory: Trajectory,
    rate: float = SYNC_RATE,
    max_leg_velocity=DEFAULT_MAX_LEG_VELOCITY,
    max_leg_acceleration=DEFAULT_MAX_LEG_ACCELERATION,
    max_velocity=None,
    max_acceleration=None,
    chunk: int = CHECK_BLOCK,
):
    """check_motion against a reachability model, in steps for a caller that must not stop
    for long (the serving control loop): a generator that checks `chunk` setpoints each time
    it is advanced, in time order, and raises check_motion's InputError at the first limit
    broken (whatever `chunk`, the same one)."""
    if not rate > 0:
        raise InputError(f"{trajectory.source}: rate: must be > 0 Hz, got {rate}")
    if not trajectory.duration <= MAX_DURATION:
        raise InputError(
            f"{trajectory.source}: lasts {trajectory.duration:g} s, more than {MAX_DURATION:g} s; split it"
        )
    period = 1.0 / rate
    count = int(math.floor(trajectory.duration * rate + 1e-9)) + 1
    # setpoint k is at t = (k - 1) period, k = 0 .. count + 1: one before the start and one
    # after the end, where the platform rests, are checked for speed and acceleration only
    geometry = model.geometry
    checks = [("leg", max_leg_velocity, max_leg_acceleration)]
    if max_velocity is not None or max_acceleration is not None:
        checks.append(("axis", max_velocity, max_acceleration))
    for first in range(0, count + 2, chunk):
        low, high = max(first - 2, 0), min(first + chunk, count + 2)  # two before: the rates across
        times = (np.arange(low, high) - 1) * period
        poses = trajectory.sample_many(times)
        if not np.all(np.isfinite(poses)):
            raise InputError(f"{trajectory.source}: trajectory has NaN or infinite poses")
        inner = slice(max(first, 1) - low, min(high, count + 1) - low)
        broken = []  # (time s, message) of the first limit each check finds in this block
        found = model.check_path(poses[inner])
        if found is not None:
            index, reach = found
            leaves = f"t={times[inner][index]:.3f} s: {reach}"
            broken.append((times[inner][index], f"{_target_out_of_reach(model, trajectory)}{leaves}"))
        new_speeds, new_accelerations = max(first - low - 1, 0), max(first - low - 2, 0)
        for kind, vmax, amax in checks:
            values = leg_lengths_batch(geometry, poses) if kind == "leg" else poses
            velocity = np.diff(values, axis=0) / period  # between setpoints k and k+1
            acceleration = np.diff(velocity, axis=0) / period  # at setpoint k+1
            broken.append(
                _rate_broken(kind, "velocity", velocity[new_speeds:], vmax, times[:-1][new_speeds:])
            )
            broken.append(
                _rate_broken(
                    kind,
                    "acceleration",
                    acceleration[new_accelerations:],
                    amax,
                    times[1:-1][new_accelerations:],
                )
            )
        broken = [found for found in broken if found is not None]
        if broken:
            raise InputError(f"{trajectory.source}: {min(broken, key=lambda found: found[0])[1]}")
        yield


def check_move(model: Reachability, trajectory: Trajectory) -> None:
    """check_motion against one reachability model (its geometry, workspace limits and
    cameras' views) at the SYNC rate and the default leg limits: a move is a trajectory
    checked whole. What serve's web process runs on every move before it is sent on; the
    control process runs the same in steps (motion_checks)."""
    for _ in motion_checks(model, trajectory):
        pass


def within(value, bound):
    """value <= bound with check_motion's relative slack, so a motion planned exactly at a
    limit passes (elementwise on arrays)."""
    return value <= bound * (1 + _TOLERANCE)


def _target_out_of_reach(model: Reachability, trajectory: Trajectory) -> str:
    """For the first of the trajectory's targets out of reach: how far, its worst limit
    first, as the head of check_motion's message; '' when every target is reachable."""
    for time, pose in zip(*trajectory.targets()):
        found = model.check(pose).violations
        if found:
            worst = max(found, key=lambda v: v.excess if math.isfinite(v.excess) else 0.0)
            more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
            return (
                f"the target at t={time:.3f} s ({format_pose(pose)}) is out of reach: {worst}{more}; "
                f"the motion leaves the workspace first at "
            )
    return ""


def _rate_broken(kind: str, what: str, values: np.ndarray, bound, times: np.ndarray):
    """(time s, message) of the first of `values` (rows at `times`) beyond `bound`, or None."""
    if bound is None:
        return None
    bound = np.broadcast_to(np.asarray(bound, dtype=float), (6,))
    excess = ~within(np.abs(values), bound)
    if not np.any(excess):
        return None
    row, column = (int(i) for i in np.argwhere(excess)[0])
    value = abs(values[row, column])
    if kind == "leg":
        unit = "m/s" if what == "velocity" else "m/s²"
        who, shown, limit = f"leg {column + 1}", f"{value:.4g} {unit}", f"{bound[column]:.4g} {unit}"
    else:
        unit = (
            ("m/s" if column < 3 else "rad/s") if what == "velocity" else ("m/s²" if column < 3 else "rad/s²")
        )
        who, shown, limit = POSE_AXES[column], f"{value:.4g} {unit}", f"{bound[column]:.4g} {unit}"
    prefix = "leg_" if kind == "leg" else ""
    return times[
        row
    ], f"t={max(times[row], 0.0):.3f} s: {who} {what} {shown} beyond max_{prefix}{what} {limit}"


def _clamped(times: np.ndarray, duration: float) -> np.ndarray:
    """Times (s) clamped to [0, duration]: np.clip's result at a fraction of its cost on the
    one-element arrays of the control loop."""
    return np.minimum(np.maximum(times, 0.0), duration)


def _pose(value, name: str) -> np.ndarray:
    pose = np.asarray(value, dtype=float)
    if pose.shape != (6,) or not np.all(np.isfinite(pose)):
        raise InputError(f"trajectory: {name}: expected six finite numbers {','.join(POSE_AXES)}")
    return pose


def _positive(value, name: str) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=float), (6,)).copy()
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise InputError(f"trajectory: {name}: every value must be finite and > 0")
    return array


def _amount(axis: int, value: float) -> str:
    return f"{value * 1e3:.3g} mm" if axis < 3 else f"{value * 1e3:.3g} mrad"
