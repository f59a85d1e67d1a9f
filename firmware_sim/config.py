"""The firmware's configuration: actuator model, encoder, position loop, protections, timing.

The defaults live in one place, the packaged `firmware_sim/defaults.yaml` (commented, SI
units). `load_firmware_config(path)` reads a YAML file that overrides any subset of its keys
and validates everything: unknown keys, wrong types, non-finite or out-of-range numbers and
inconsistent limits each give one `InputError` naming the file and the field. The fields a
host may write over CAN (`PARAMETERS`) are held to the same bounds as such a write
(`protocol.params.WRITE_BOUNDS`), so a config file cannot switch a protection off either.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass
from importlib import resources

import yaml

from firmware_sim.actuator import BallScrewParams, HydraulicParams, StrokeParams
from firmware_sim.control import ControlParams
from protocol.enums import Param
from protocol.params import WRITE_BOUNDS
from stewart_common.errors import InputError
from stewart_common.files import as_float, check_keys, read_yaml_mapping

ACTUATORS = ("hydraulic", "ballscrew")
INTERPOLATIONS = ("cubic", "linear")


@dataclass(frozen=True)
class EncoderParams:
    """Linear encoder of the leg."""

    resolution: float  # m per count
    noise: float  # m, standard deviation ahead of the quantiser


@dataclass(frozen=True)
class LimitsParams:
    """Protections and motion limits (SI)."""

    stroke_min: float  # m, soft stroke limit
    stroke_max: float  # m
    overtravel: float  # m, measured position beyond a soft limit that trips
    velocity: float  # m/s, measured speed that trips
    following_error: float  # m
    encoder_jump: float  # m per control period, implausible reading
    deceleration: float  # m/s^2, controlled stop and homing acceleration
    homing_speed: float  # m/s
    setpoint_acceleration: float  # m/s^2, largest plausible velocity change between two setpoints
    setpoint_jump: float  # m, slack on the distance between two setpoints
    e2e_error_limit: int  # bad frames per window (with too few valid setpoints) that trip E2E_ERRORS
    e2e_window: float  # s


@dataclass(frozen=True)
class TimingParams:
    """Clock and watchdog periods (s)."""

    control_period: float
    sync_period: float
    heartbeat_period: float
    heartbeat_stagger: float
    diagnostic_period: float
    boot_time: float
    host_heartbeat_timeout: float
    setpoint_timeout: float
    max_lead: float
    buffer_points: int
    stop_settle: float
    interpolation: str  # cubic | linear


@dataclass(frozen=True)
class FirmwareConfig:
    """Everything a node needs; sections as in defaults.yaml."""

    actuator: str
    hydraulic: HydraulicParams
    ballscrew: BallScrewParams
    stroke: StrokeParams
    encoder: EncoderParams
    control: ControlParams
    limits: LimitsParams
    timing: TimingParams

    def with_changes(self, **sections) -> FirmwareConfig:
        """A copy with some sections or fields replaced: ``with_changes(limits={"velocity": 0.1})``."""
        updates = {}
        for name, value in sections.items():
            current = getattr(self, name)
            updates[name] = dataclasses.replace(current, **value) if isinstance(value, dict) else value
        return dataclasses.replace(self, **updates)

    @property
    def leg_rated_velocity(self) -> float:
        """Speed at full drive command of the selected actuator (m/s)."""
        return (self.hydraulic if self.actuator == "hydraulic" else self.ballscrew).rated_velocity


SECTIONS = {
    "hydraulic": HydraulicParams,
    "ballscrew": BallScrewParams,
    "stroke": StrokeParams,
    "encoder": EncoderParams,
    "control": ControlParams,
    "limits": LimitsParams,
    "timing": TimingParams,
}

# parameter number -> (config section, field)
PARAMETERS: dict[Param, tuple[str, str]] = {
    Param.POSITION_GAIN: ("control", "kp"),
    Param.VELOCITY_FEED_FORWARD: ("control", "kff"),
    Param.FOLLOWING_ERROR_LIMIT: ("limits", "following_error"),
    Param.VELOCITY_LIMIT: ("limits", "velocity"),
    Param.STROKE_MIN: ("limits", "stroke_min"),
    Param.STROKE_MAX: ("limits", "stroke_max"),
    Param.DECELERATION: ("limits", "deceleration"),
    Param.HOMING_SPEED: ("limits", "homing_speed"),
    Param.HOST_HEARTBEAT_TIMEOUT: ("timing", "host_heartbeat_timeout"),
    Param.SETPOINT_TIMEOUT: ("timing", "setpoint_timeout"),
    Param.E2E_ERROR_LIMIT: ("limits", "e2e_error_limit"),
}
# "section.field" -> (unit, lowest, highest): the CAN write bounds, applied to the file too
_BOUNDS = {f"{section}.{field}": WRITE_BOUNDS[param] for param, (section, field) in PARAMETERS.items()}

# fields that may be zero or negative (every other number must be > 0)
_SIGNED = {
    "stroke.minimum",
    "stroke.maximum",
    "limits.stroke_min",
    "limits.stroke_max",
    "hydraulic.load_force",
    "ballscrew.load_force",
}
_NON_NEGATIVE = {
    "encoder.noise",
    "control.ki",
    "control.kd",
    "control.kff",
    "limits.overtravel",
    "limits.setpoint_jump",
    "timing.heartbeat_stagger",
    "hydraulic.coulomb_friction",
    "hydraulic.viscous_friction",
    "ballscrew.coulomb_friction",
    "ballscrew.viscous_friction",
    "timing.stop_settle",
}


def _defaults_text() -> str:
    return resources.files("firmware_sim").joinpath("defaults.yaml").read_text(encoding="utf-8")


@functools.lru_cache(maxsize=1)
def _defaults_mapping() -> dict:
    return yaml.safe_load(_defaults_text())


def default_config() -> FirmwareConfig:
    """The packaged defaults (firmware_sim/defaults.yaml)."""
    return config_from_dict({}, "defaults.yaml")


def load_firmware_config(path: str | os.PathLike) -> FirmwareConfig:
    """Read a YAML file of overrides on top of the defaults; InputError on any bad field."""
    return config_from_dict(read_yaml_mapping(path), str(path))


def config_from_dict(data: dict, source: str) -> FirmwareConfig:
    """Merge `data` (a mapping shaped like defaults.yaml) over the defaults and validate it."""
    defaults = _defaults_mapping()
    check_keys(data, defaults, source)
    actuator = data.get("actuator", defaults["actuator"])
    if actuator not in ACTUATORS:
        raise InputError(f"{source}: actuator: expected one of {', '.join(ACTUATORS)}, got {actuator!r}")
    sections = {
        name: _section(name, cls, defaults[name], data.get(name, {}), source)
        for name, cls in SECTIONS.items()
    }
    config = FirmwareConfig(actuator=actuator, **sections)
    check_consistency(config, source)
    return config


def _section(name: str, cls, defaults: dict, data, source: str):
    """One validated section dataclass from its defaults and overrides."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: {name}: expected a mapping of keys, got {type(data).__name__}")
    check_keys(data, defaults, source, f"{name}.")
    values = {}
    for field in dataclasses.fields(cls):
        key = f"{name}.{field.name}"
        value = data.get(field.name, defaults[field.name])
        values[field.name] = field_value(key, field.type, value, source)
        if key in _BOUNDS:
            unit, low, high = _BOUNDS[key]
            if not low <= values[field.name] <= high:
                raise InputError(
                    f"{source}: {key}: must be within {low:g}..{high:g} {unit} (the bounds that "
                    f"keep its protection on), got {values[field.name]:g}"
                )
    return cls(**values)


def field_value(key: str, kind, value, source: str):
    """A validated field value: str choices, int counts, floats with their sign rule."""
    if kind in ("str", str):
        if value not in INTERPOLATIONS:
            raise InputError(f"{source}: {key}: expected one of {', '.join(INTERPOLATIONS)}, got {value!r}")
        return value
    if kind in ("int", int):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"{source}: {key}: expected a whole number >= 1, got {value!r}")
        return value
    number = as_float(value, key, source, positive=key not in _SIGNED | _NON_NEGATIVE)
    if key in _NON_NEGATIVE and number < 0:
        raise InputError(f"{source}: {key}: must be >= 0, got {number}")
    return number


def check_consistency(config: FirmwareConfig, source: str) -> None:
    """Cross-field rules; InputError naming the first field that breaks one."""
    lim, stroke, t = config.limits, config.stroke, config.timing
    if not stroke.minimum < stroke.maximum:
        raise InputError(f"{source}: stroke.minimum: must be below stroke.maximum")
    if not stroke.minimum <= lim.stroke_min < lim.stroke_max <= stroke.maximum:
        raise InputError(
            f"{source}: limits.stroke_min: soft limits must satisfy "
            f"stroke.minimum <= stroke_min < stroke_max <= stroke.maximum"
        )
    steps = t.sync_period / t.control_period
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise InputError(f"{source}: timing.sync_period: must be a whole number of control periods")
    for name in (
        "heartbeat_period",
        "diagnostic_period",
        "boot_time",
        "host_heartbeat_timeout",
        "setpoint_timeout",
        "max_lead",
    ):
        if getattr(t, name) < t.control_period:
            raise InputError(f"{source}: timing.{name}: must be at least one control period")
    if t.heartbeat_stagger * 5 >= t.heartbeat_period:
        raise InputError(
            f"{source}: timing.heartbeat_stagger: six nodes' heartbeats must fit in one heartbeat period"
        )
    if config.control.u_max > 1.0:
        raise InputError(f"{source}: control.u_max: must be <= 1 (the drive command is normalised)")
