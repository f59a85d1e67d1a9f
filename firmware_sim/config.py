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
import math
import os
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING, Any, TypeVar, cast

import yaml

from firmware_sim.actuator import BallScrewParams, HydraulicParams, StrokeParams
from firmware_sim.control import ControlParams
from protocol.enums import Param
from protocol.params import WRITE_BOUNDS
from stewart_common.errors import InputError
from stewart_common.files import as_float, check_keys, read_yaml_mapping

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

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

    def with_changes(self, **sections: object) -> FirmwareConfig:
        """A copy with some sections or fields replaced: ``with_changes(limits={"velocity": 0.1})``."""
        updates: dict[str, Any] = {}  # a section, or the actuator's name: one type per key
        for name, value in sections.items():
            current = getattr(self, name)
            updates[name] = dataclasses.replace(current, **value) if isinstance(value, dict) else value
        return dataclasses.replace(self, **updates)

    @property
    def leg_rated_velocity(self) -> float:
        """Speed at full drive command of the selected actuator (m/s)."""
        return (self.hydraulic if self.actuator == "hydraulic" else self.ballscrew).rated_velocity


# section name -> its dataclass (one table for seven types: a lookup is not typed per section)
SECTIONS: dict[str, type[Any]] = {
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


def sign_rule(key: str) -> str:
    """What a number field may be: "signed", "non_negative" or "positive" (the rest)."""
    return "signed" if key in _SIGNED else "non_negative" if key in _NON_NEGATIVE else "positive"


def _defaults_text() -> str:
    return resources.files("firmware_sim").joinpath("defaults.yaml").read_text(encoding="utf-8")


@functools.lru_cache(maxsize=1)
def _defaults_mapping() -> dict[str, Any]:
    # safe_load is typed Any; the packaged defaults.yaml is a mapping of sections
    return cast("dict[str, Any]", yaml.safe_load(_defaults_text()))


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


_Section = TypeVar("_Section", bound="DataclassInstance")


def _section(name: str, cls: type[_Section], defaults: dict, data: object, source: str) -> _Section:
    """One validated section dataclass from its defaults and overrides."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: {name}: expected a mapping of keys, got {type(data).__name__}")
    check_keys(data, defaults, source, f"{name}.")
    values: dict[str, Any] = {}  # str, int or float by field, as the section's dataclass takes them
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


def field_value(key: str, kind: type | str, value: object, source: str) -> str | int | float:
    """A validated field value: str choices, int counts, floats with their sign rule."""
    if kind in ("str", str):
        if value not in INTERPOLATIONS:
            raise InputError(f"{source}: {key}: expected one of {', '.join(INTERPOLATIONS)}, got {value!r}")
        return value
    if kind in ("int", int):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"{source}: {key}: expected a whole number >= 1, got {value!r}")
        return value
    rule = sign_rule(key)
    number = as_float(value, key, source, positive=rule == "positive")
    if rule == "non_negative" and number < 0:
        raise InputError(f"{source}: {key}: must be >= 0, got {number}")
    return number


@dataclass(frozen=True)
class Rule:
    """A cross-field rule: `scale` x `left` `relation` `right` (a field or a number) must hold,
    else the error names `field` with `message`. Relations: "<", "<=", and "whole multiple of"
    (within 1e-9, finite, and at least once)."""

    field: str
    left: str
    relation: str
    right: str | float
    message: str
    scale: float = 1.0

    def holds(self, config: FirmwareConfig) -> bool:
        left = self.scale * _value(config, self.left)
        right = _value(config, self.right) if isinstance(self.right, str) else self.right
        if self.relation == "<":
            return left < right
        if self.relation == "<=":
            return left <= right
        steps = left / right  # inf for a subnormal right: not a whole number either
        return math.isfinite(steps) and abs(steps - round(steps)) <= 1e-9 and round(steps) >= 1


def _value(config: FirmwareConfig, key: str) -> float:
    section, field = key.split(".")
    # getattr is typed Any; the rules name number fields only (float, or int counts)
    return cast(float, getattr(getattr(config, section), field))


#: The most setpoints a node buffers (the C firmware's fixed buffer).
BUFFER_POINTS_MAX = 256
#: The valid setpoints the C firmware remembers for the degraded-stream check (half a window's
#: worth must fit: limits.e2e_window at most 2 x this many SYNC periods).
STREAM_SLOTS = 64
_SOFT = "soft limits must satisfy stroke.minimum <= stroke_min < stroke_max <= stroke.maximum"
#: The cross-field rules in the order they are checked (firmware_sim.cgen writes them for the
#: C firmware too).
RULES = (
    Rule("stroke.minimum", "stroke.minimum", "<", "stroke.maximum", "must be below stroke.maximum"),
    Rule("limits.stroke_min", "stroke.minimum", "<=", "limits.stroke_min", _SOFT),
    Rule("limits.stroke_min", "limits.stroke_min", "<", "limits.stroke_max", _SOFT),
    Rule("limits.stroke_min", "limits.stroke_max", "<=", "stroke.maximum", _SOFT),
    Rule(
        "timing.sync_period",
        "timing.sync_period",
        "whole multiple of",
        "timing.control_period",
        "must be a whole number of control periods",
    ),
    *(
        Rule(
            f"timing.{name}",
            "timing.control_period",
            "<=",
            f"timing.{name}",
            "must be at least one control period",
        )
        for name in (
            "heartbeat_period",
            "diagnostic_period",
            "boot_time",
            "host_heartbeat_timeout",
            "setpoint_timeout",
            "max_lead",
        )
    ),
    Rule(
        "timing.heartbeat_stagger",
        "timing.heartbeat_stagger",
        "<",
        "timing.heartbeat_period",
        "six nodes' heartbeats must fit in one heartbeat period",
        scale=5.0,
    ),
    Rule("control.u_max", "control.u_max", "<=", 1.0, "must be <= 1 (the drive command is normalised)"),
    Rule(
        "timing.buffer_points",
        "timing.buffer_points",
        "<=",
        BUFFER_POINTS_MAX,
        f"at most {BUFFER_POINTS_MAX} (the firmware's buffer)",
    ),
    Rule(
        "limits.e2e_window",
        "limits.e2e_window",
        "<=",
        "timing.sync_period",
        f"at most {2 * STREAM_SLOTS} SYNC periods (the firmware counts the valid setpoints of half a "
        f"window in {STREAM_SLOTS} slots)",
        scale=1.0 / (2 * STREAM_SLOTS),
    ),
)


def check_consistency(config: FirmwareConfig, source: str) -> None:
    """Cross-field rules (RULES); InputError naming the first field that breaks one."""
    for rule in RULES:
        if not rule.holds(config):
            raise InputError(f"{source}: {rule.field}: {rule.message}")
