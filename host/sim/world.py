"""The simulated world: what only the simulated rig knows. Its true geometry (a file, or the
nominal one the host plans with plus seeded manufacturing errors), its true cameras (a cameras
file: intrinsics, distortion, placement in the base frame), the cameras file the host is given
(what the usual board calibration of them leaves), how the cameras really behave (frame rate,
exposure, latency, trigger skew, timestamp jitter, dropped pairs, mount drift, lighting, image
noise and blur) and the legs' thermal growth. docs/world.md describes the file and the presets.

Pure dataclasses and one reader, `load_world(name or path)`: a preset name (`ideal`, `lab`,
`paper`, shipped in host/data/worlds/) or a world YAML file; every fault is one InputError
naming the file and the field. Paths inside a world file are relative to that file. SI units:
s, Hz, m, rad, rad/s, K/s, 1/K. Only the simulation reads worlds: the host side is given
cameras files, never a world (tests/test_architecture.py checks it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from host.geometry import Geometry
from host.vision.cameras import StereoCameras
from stewart_common.errors import InputError
from stewart_common.files import as_array, as_float, check_keys, read_yaml_mapping

PRESETS = ("ideal", "lab", "paper")
#: The keys of a world file, of its sections, and of cameras.lighting.
SECTIONS = {
    "description": None,
    "truth": ("geometry", "manufacturing_error", "cameras"),
    "host": ("cameras",),
    "cameras": (
        "rate",
        "exposure",
        "latency",
        "skew",
        "stamp_each_view",
        "jitter",
        "drop",
        "mount_drift",
        "noise",
        "blur",
        "lighting",
    ),
    "legs": ("expansion", "warming"),
    "since_calibration": None,
}
LIGHTING_KEYS = ("amplitude", "period")
#: Largest frame rate (Hz): one pair per SYNC period at most.
MAX_RATE = 200.0
#: Largest manufacturing error a world may ask for (m): beyond it the legs leave their range.
MAX_MANUFACTURING_ERROR = 0.02


@dataclass(frozen=True)
class Lighting:
    """The scene's brightness varying slowly: exposure gain 1 + amplitude·sin(2π t / period + phase)."""

    amplitude: float = 0.0  # relative, [0, 1)
    period: float = 600.0  # s

    def gain(self, t: float, phase: float = 0.0) -> float:
        """The exposure gain at time t (s)."""
        return 1.0 + self.amplitude * math.sin(2.0 * math.pi * t / self.period + phase)


@dataclass(frozen=True)
class CameraBehaviour:
    """How the simulated cameras really behave. Exposures are centred on k / rate (s on the
    rig's clock); the right camera's is `skew` later than the left's; a pair is delivered
    `latency` after the middle of the left exposure and stamped with that middle plus a
    Gaussian error of `jitter` (with `stamp_each_view`, the right image also with its own
    middle, so the host can compensate the skew); a share `drop` of the pairs never arrives;
    each camera's mount turns at `mount_drift` (rad/s, about an axis of its own)."""

    rate: float = 50.0  # Hz
    exposure: float = 0.0  # s, 0: instantaneous
    latency: float = 0.0  # s, middle of the left exposure -> the pair's delivery
    skew: float = 0.0  # s, right exposure after the left
    stamp_each_view: bool = True  # False: one timestamp per pair (the left's)
    jitter: float = 0.0  # s, standard deviation of the timestamp error
    drop: float = 0.0  # share of the pairs lost, [0, 1)
    mount_drift: tuple[float, float] = (0.0, 0.0)  # rad/s, left and right
    noise: float = 2.0  # sensor noise sigma, grey levels
    blur: float = 0.8  # Gaussian sigma of the optics, px
    lighting: Lighting = field(default_factory=Lighting)

    @property
    def period(self) -> float:
        """Time between exposures (s)."""
        return 1.0 / self.rate

    def problem(self) -> tuple[str, str] | None:
        """(field, what is wrong) for an inconsistent behaviour, else None."""
        if not 0 < self.rate <= MAX_RATE:
            return "rate", f"must be in (0, {MAX_RATE:g}] Hz, got {self.rate:g}"
        if self.exposure + self.skew >= self.period:
            return "exposure", (
                f"exposure {self.exposure:g} s plus skew {self.skew:g} s must be shorter than the "
                f"frame period {self.period:g} s"
            )
        if self.latency < self.exposure / 2 + self.skew - 1e-12:
            return "latency", (
                f"must be >= exposure/2 + skew = {self.exposure / 2 + self.skew:g} s (a pair is "
                f"delivered after both exposures end), got {self.latency:g}"
            )
        if self.jitter > self.period / 8:
            return "jitter", f"must be <= a frame period / 8 = {self.period / 8:g} s, got {self.jitter:g}"
        return None


@dataclass(frozen=True)
class LegWarming:
    """The legs' thermal growth: each grows by expansion · length · warming · t (m) at time t
    (s since the geometry was calibrated), the whole leg at the same temperature."""

    expansion: float = 1.2e-5  # 1/K (steel)
    warming: float = 0.0  # K/s

    def growth(self, lengths: np.ndarray, t: float) -> np.ndarray:
        """(6,) m each leg has grown by at time t (s), for legs of `lengths` (m)."""
        return np.asarray(lengths, float) * (self.expansion * self.warming * t)


@dataclass(frozen=True)
class World:
    """A world as its file says it: `true_geometry` (a file) or, when None, the nominal plus
    seeded errors up to `manufacturing_error` (m); the true cameras and the host's cameras
    (files); how the cameras behave; the legs' warming; `since_calibration` (s): how long ago
    cameras and geometry were calibrated when the simulation starts (drift and growth so far)."""

    name: str
    description: str
    true_geometry: Path | None
    manufacturing_error: float
    true_cameras: Path
    host_cameras: Path
    cameras: CameraBehaviour
    legs: LegWarming
    since_calibration: float


@dataclass(frozen=True)
class Truth:
    """The simulated rig as it really is: geometry, cameras (base frame), how they behave,
    the legs' warming and the time since calibration (s) at the simulation's clock zero."""

    geometry: Geometry
    cameras: StereoCameras
    behaviour: CameraBehaviour = field(default_factory=CameraBehaviour)
    legs: LegWarming = field(default_factory=LegWarming)
    since_calibration: float = 0.0

    def leg_growth(self, t: float) -> np.ndarray:
        """(6,) m the legs have grown by at clock time t (s)."""
        return self.legs.growth(self.geometry.leg_length_at_zero, self.since_calibration + t)


def preset_path(name: str) -> Path:
    """The file of a preset world (host/data/worlds/NAME.yaml)."""
    return Path(str(resources.files("host") / "data" / "worlds" / f"{name}.yaml"))


def world_path(text: str) -> Path:
    """A preset's file, or `text` as a path."""
    return preset_path(text) if text in PRESETS else Path(text)


def is_world(text: str) -> bool:
    """True for a preset name or a YAML file with a `truth` section (a geometry file has none)."""
    if text in PRESETS:
        return True
    path = Path(text)
    return path.is_file() and "truth" in read_yaml_mapping(path)


def load_world(text: str) -> World:
    """The world of a preset name or file; InputError '<file>: <field>: ...' on any fault."""
    path = world_path(text)
    if not path.exists():
        if path.suffix or len(path.parts) > 1:  # meant as a file
            raise InputError(f"{text}: file not found (nor is it a world preset: {', '.join(PRESETS)})")
        raise InputError(f"{text}: neither a world preset ({', '.join(PRESETS)}) nor a world file")
    source = str(path)
    data = read_yaml_mapping(path)
    check_keys(data, tuple(SECTIONS), source)
    truth, host = (
        _section(data, "truth", source, required=True),
        _section(data, "host", source, required=True),
    )
    behaviour_data, legs_data = _section(data, "cameras", source), _section(data, "legs", source)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(f"{source}: description: expected a string, got {description!r}")
    true_geometry = _file(truth, "geometry", "truth", path) if truth.get("geometry") is not None else None
    error = _number(truth, "manufacturing_error", "truth", source, 0.0, low=0.0, high=MAX_MANUFACTURING_ERROR)
    if true_geometry is not None and "manufacturing_error" in truth:
        raise InputError(
            f"{source}: truth.manufacturing_error: give either truth.geometry (a file) or "
            "truth.manufacturing_error (errors added to the nominal geometry), not both"
        )
    behaviour = _behaviour(behaviour_data, source)
    legs = LegWarming(
        _number(legs_data, "expansion", "legs", source, LegWarming.expansion, low=0.0, high=1e-3),
        _number(legs_data, "warming", "legs", source, 0.0, low=-0.1, high=0.1),
    )
    since = _number(data, "since_calibration", "", source, 0.0, low=0.0)
    return World(
        text if text in PRESETS else source,
        description,
        true_geometry,
        error,
        _file(truth, "cameras", "truth", path, required=True),
        _file(host, "cameras", "host", path, required=True),
        behaviour,
        legs,
        since,
    )


def with_camera_overrides(world: World, rate: float | None = None, latency: float | None = None) -> World:
    """`world` with its cameras' frame rate (Hz, --camera-rate) and latency (s,
    --vision-latency) replaced where given; InputError naming the option if the result is
    inconsistent (e.g. a latency shorter than the exposure needs)."""
    behaviour = world.cameras
    if rate is not None:
        behaviour = _consistent(replace(behaviour, rate=rate), "--camera-rate", world.name)
    if latency is not None:
        behaviour = _consistent(replace(behaviour, latency=latency), "--vision-latency", world.name)
    return replace(world, cameras=behaviour)


def _consistent(behaviour: CameraBehaviour, option: str, world: str) -> CameraBehaviour:
    """`behaviour` if it is consistent; InputError naming the option that made it otherwise."""
    problem = behaviour.problem()
    if problem is not None:
        raise InputError(f"{option}: {problem[1]} (world {world}: {problem[0]})")
    return behaviour


def truth_of(
    world: World,
    nominal: Geometry,
    seed: int,
    true_geometry: Geometry | None = None,
    true_cameras: StereoCameras | None = None,
) -> Truth:
    """The rig a world describes: its true geometry (`true_geometry` if given, else the
    world's file, else `nominal` plus seeded manufacturing errors) and true cameras
    (`true_cameras` if given, else the world's)."""
    from host.geometry import load_geometry
    from host.sim.rig import perturbed_geometry
    from host.vision.cameras import load_cameras

    if true_geometry is None:
        true_geometry = (
            load_geometry(world.true_geometry)
            if world.true_geometry is not None
            else perturbed_geometry(nominal, seed, world.manufacturing_error)
        )
    cameras = true_cameras if true_cameras is not None else load_cameras(world.true_cameras)
    return Truth(true_geometry, cameras, world.cameras, world.legs, world.since_calibration)


def _behaviour(data: dict, source: str) -> CameraBehaviour:
    default = CameraBehaviour()
    values = {
        key: _number(data, key, "cameras", source, getattr(default, key), low=0.0)
        for key in ("rate", "exposure", "latency", "skew", "jitter", "drop", "noise", "blur")
    }
    if not values["rate"] > 0:
        raise InputError(f"{source}: cameras.rate: must be > 0 Hz, got {values['rate']:g}")
    if values["drop"] >= 1.0:
        raise InputError(f"{source}: cameras.drop: must be a share in [0, 1), got {values['drop']:g}")
    drift = data.get("mount_drift", [0.0, 0.0])
    drift = as_array(drift, "cameras.mount_drift", source, (2,))
    if np.any(drift < 0) or np.any(drift > 1e-3):
        raise InputError(
            f"{source}: cameras.mount_drift: expected two rates in [0, 1e-3] rad/s, got {drift.tolist()}"
        )
    lighting = _section(data, "lighting", source, where="cameras.", keys=LIGHTING_KEYS)
    light = Lighting(
        _number(lighting, "amplitude", "cameras.lighting", source, 0.0, low=0.0),
        _number(lighting, "period", "cameras.lighting", source, Lighting.period, low=0.0),
    )
    if light.amplitude >= 1.0:
        raise InputError(f"{source}: cameras.lighting.amplitude: must be in [0, 1), got {light.amplitude:g}")
    if not light.period > 0:
        raise InputError(f"{source}: cameras.lighting.period: must be > 0 s, got {light.period:g}")
    stamp = data.get("stamp_each_view", default.stamp_each_view)
    if not isinstance(stamp, bool):
        raise InputError(f"{source}: cameras.stamp_each_view: expected true or false, got {stamp!r}")
    behaviour = CameraBehaviour(
        **values, stamp_each_view=stamp, mount_drift=(float(drift[0]), float(drift[1])), lighting=light
    )
    problem = behaviour.problem()
    if problem is not None:
        raise InputError(f"{source}: cameras.{problem[0]}: {problem[1]}")
    return behaviour


def _section(
    data: dict,
    key: str,
    source: str,
    required: bool = False,
    where: str = "",
    keys: tuple[str, ...] | None = None,
) -> dict:
    """data[key] as a checked mapping ({} when absent and not required)."""
    if data.get(key) is None:
        if required:
            raise InputError(f"{source}: {where}{key}: missing")
        return {}
    section = data[key]
    if not isinstance(section, dict):
        raise InputError(f"{source}: {where}{key}: expected a mapping, got {type(section).__name__}")
    check_keys(section, keys if keys is not None else SECTIONS[key], source, f"{where}{key}.")
    return section


def _number(
    data: dict,
    key: str,
    where: str,
    source: str,
    default: float,
    low: float = -math.inf,
    high: float = math.inf,
) -> float:
    """data[key] as a finite float in [low, high], or `default` when absent."""
    name = f"{where}.{key}" if where else key
    if data.get(key) is None:
        return float(default)
    value = as_float(data[key], name, source)
    if not low <= value <= high:
        raise InputError(f"{source}: {name}: must be in [{low:g}, {high:g}], got {value:g}")
    return value


def _file(data: dict, key: str, where: str, world: Path, required: bool = False) -> Path:
    """data[key] as an existing file, relative to the world file's folder."""
    value = data.get(key)
    if value is None and required:
        raise InputError(f"{world}: {where}.{key}: missing")
    if not isinstance(value, str) or not value:
        raise InputError(f"{world}: {where}.{key}: expected a file name, got {value!r}")
    path = (world.parent / value).resolve() if not Path(value).is_absolute() else Path(value)
    if not path.is_file():
        raise InputError(f"{world}: {where}.{key}: file not found: {value}")
    return path
