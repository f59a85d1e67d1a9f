"""The study file (SPEC.yaml, docs/study.md): the world, the trajectory's duration, the number
of samples, the master seed and the parameters of a rig to vary with their distributions.
Read and checked like every other file of the project: unknown keys named with the nearest
known one, every fault one InputError '<file>: <field>: ...'. SI units (m, rad, s, Hz)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from host.sim.world import MAX_MANUFACTURING_ERROR, MAX_RATE, PRESETS, World, load_world
from stewart_common.errors import InputError
from stewart_common.files import as_float, check_keys, read_yaml_mapping

KEYS = ("description", "world", "duration", "samples", "seed", "parameters", "calibration")
#: The commissioning steps a sample may run before its closed loop (docs/study.md).
COMMISSIONING = ("none", "board", "board+bundle")
#: Longest trajectory (s) and most samples a study may ask for.
MAX_DURATION = 3600.0
MAX_SAMPLES = 1_000_000


@dataclass(frozen=True)
class Parameter:
    """A property of a simulated rig a study may vary: its unit (for people) and the range
    (SI) its values must lie in, or, for a categorical one, `files` (the values are file
    names) or its allowed `choices`."""

    unit: str
    low: float = 0.0
    high: float = math.inf
    choices: tuple[str, ...] = ()
    files: bool = False

    @property
    def categorical(self) -> bool:
        return self.files or bool(self.choices)


#: Every parameter, in the order a sample draws them (docs/study.md says what each does).
PARAMETERS = {
    "joint_tolerance": Parameter("m", high=MAX_MANUFACTURING_ERROR),
    "leg_zero_tolerance": Parameter("m", high=MAX_MANUFACTURING_ERROR),
    "principal_point": Parameter("px", high=20.0),
    "camera_rotation": Parameter("rad", high=0.01),
    "focal": Parameter("relative", high=0.05),
    "baseline": Parameter("m", high=0.05),
    "rate": Parameter("Hz", low=0.5, high=MAX_RATE),
    "latency": Parameter("s", high=0.5),
    "skew": Parameter("s", high=0.05),
    "exposure": Parameter("s", high=0.05),
    "noise": Parameter("grey levels", high=50.0),
    "blur": Parameter("px", high=5.0),
    "marker_layout": Parameter("geometry file", files=True),
    "commissioning": Parameter("step", choices=COMMISSIONING),
}
#: The parameters that are a board calibration's errors on the host's cameras.
CAMERA_ERRORS = ("principal_point", "camera_rotation", "focal", "baseline")
#: The parameters that are how the cameras behave (host.sim.world.CameraBehaviour fields).
BEHAVIOUR = ("rate", "latency", "skew", "exposure", "noise", "blur")
#: The calibration chain's settings (calibration.selfcal.ChainSettings) and their ranges.
CALIBRATION_KEYS = {"views": (3, 100), "poses": (30, 200), "settle": (0.0, 60.0), "measure": (0.05, 60.0)}


@dataclass(frozen=True)
class Distribution:
    """How a parameter's value is drawn: `fixed` (values: (v,)), `uniform` (values: (low,
    high)) or `choice` (values: the choices, equally likely)."""

    kind: str
    values: tuple

    @property
    def varied(self) -> bool:
        return self.kind != "fixed"

    def draw(self, rng):
        """One value from the numpy Generator `rng` (a fixed value draws nothing)."""
        if self.kind == "uniform":
            return float(rng.uniform(*self.values))
        if self.kind == "choice":
            return self.values[int(rng.integers(len(self.values)))]
        return self.values[0]

    def to_json(self):
        return self.values[0] if self.kind == "fixed" else {self.kind: list(self.values)}


@dataclass(frozen=True)
class StudySpec:
    """A study as its file says it, checked: `world` a preset name or a world file's path;
    `duration` (s) of the paper's trajectory; `samples`; the master `seed`; `parameters`, name
    -> Distribution, in PARAMETERS order; `calibration`, the chain's settings (views, poses,
    settle s, measure s) for samples that commission their rig."""

    source: str
    description: str
    world: str
    duration: float
    samples: int
    seed: int
    parameters: dict[str, Distribution]
    calibration: dict[str, float] = field(default_factory=dict)

    @property
    def varied(self) -> tuple[str, ...]:
        """The names of the parameters drawn per sample, in PARAMETERS order."""
        return tuple(name for name, dist in self.parameters.items() if dist.varied)

    def with_overrides(self, samples: int | None = None, duration: float | None = None) -> StudySpec:
        """The spec with --samples and --duration in place of its values where given
        (InputError naming the option when out of range)."""
        spec = self
        if samples is not None:
            spec = replace(spec, samples=_whole(samples, "--samples", 1, MAX_SAMPLES))
        if duration is not None:
            spec = replace(spec, duration=_duration(duration, "--duration"))
        return spec

    def to_json(self) -> dict:
        """What defines the samples (all but their number): compared on --resume."""
        return {
            "world": self.world,
            "duration": self.duration,
            "seed": self.seed,
            "parameters": {name: dist.to_json() for name, dist in self.parameters.items()},
            "calibration": self.calibration,
        }


def load_spec(path: str | Path) -> StudySpec:
    """The study file at `path`, checked (InputError '<file>: <field>: ...' on any fault);
    file names in it (a world, marker layouts) are relative to its folder."""
    path = Path(path)
    source = str(path)
    data = read_yaml_mapping(path)
    check_keys(data, KEYS, source)
    for key in ("world", "samples", "seed", "parameters"):
        if data.get(key) is None:
            raise InputError(f"{source}: {key}: missing")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(f"{source}: description: expected a string, got {description!r}")
    world_name = data["world"]
    if not isinstance(world_name, str) or not world_name:
        raise InputError(f"{source}: world: expected a preset ({', '.join(PRESETS)}) or a world file")
    world_text = world_name if world_name in PRESETS else str(relative_to_spec(world_name, path))
    world = load_world(world_text)
    parameters = data["parameters"]
    if not isinstance(parameters, dict):
        raise InputError(f"{source}: parameters: expected a mapping of parameter names to distributions")
    check_keys(parameters, tuple(PARAMETERS), source, "parameters.")
    distributions = {
        name: _distribution(parameters[name], name, path)
        for name in PARAMETERS
        if parameters.get(name) is not None
    }
    _check_behaviour(world, distributions, source)
    spec = StudySpec(
        source,
        description,
        world_text,
        _duration(data.get("duration", 20.0), f"{source}: duration"),
        _whole(data["samples"], f"{source}: samples", 1, MAX_SAMPLES),
        _whole(data["seed"], f"{source}: seed", 0, 2**63 - 1),
        distributions,
        _calibration(data.get("calibration") or {}, source),
    )
    return spec


def relative_to_spec(name: str, spec_path: Path) -> Path:
    """A file named in the spec: absolute, or relative to the spec's folder."""
    named = Path(name)
    return named if named.is_absolute() else (spec_path.parent / named).resolve()


def _distribution(value, name: str, spec_path: Path) -> Distribution:
    """parameters.NAME: a fixed value, {uniform: [low, high]} or {choice: [a, b, ...]}."""
    source, where = str(spec_path), f"parameters.{name}"
    parameter = PARAMETERS[name]
    if isinstance(value, dict):
        check_keys(value, ("uniform", "choice"), source, f"{where}.")
        if len(value) != 1:
            raise InputError(f"{source}: {where}: give one of uniform or choice, not both")
        kind, values = next(iter(value.items()))
        if not isinstance(values, list) or not values:
            raise InputError(f"{source}: {where}.{kind}: expected a list of values")
        if kind == "uniform":
            if parameter.categorical:
                raise InputError(f"{source}: {where}.uniform: {name} takes a value or a choice of values")
            if len(values) != 2:
                raise InputError(f"{source}: {where}.uniform: expected [low, high], got {values!r}")
            low, high = (_value(v, parameter, f"{where}.uniform", spec_path) for v in values)
            if not low < high:
                raise InputError(f"{source}: {where}.uniform: expected low < high, got {values!r}")
            return Distribution("uniform", (low, high))
        choices = tuple(_value(v, parameter, f"{where}.choice", spec_path) for v in values)
        return Distribution("choice", choices)
    return Distribution("fixed", (_value(value, parameter, where, spec_path),))


def _value(value, parameter: Parameter, where: str, spec_path: Path):
    """One value of a parameter: a number in its range, one of its choices, or a geometry file
    (its markers are the layout; the path kept as written, read relative to the spec)."""
    source = str(spec_path)
    if parameter.files:
        from host.geometry import load_geometry

        if not isinstance(value, str) or not value:
            raise InputError(f"{source}: {where}: expected a geometry file name, got {value!r}")
        load_geometry(relative_to_spec(value, spec_path))  # its markers checked now, not in a sample
        return value
    if parameter.choices:
        if value not in parameter.choices:
            raise InputError(
                f"{source}: {where}: expected one of {', '.join(parameter.choices)}, got {value!r}"
            )
        return value
    number = as_float(value, where, source)
    if not parameter.low <= number <= parameter.high:
        raise InputError(
            f"{source}: {where}: must be in [{parameter.low:g}, {parameter.high:g}] {parameter.unit}, "
            f"got {number:g}"
        )
    return number


def _check_behaviour(world: World, distributions: dict[str, Distribution], source: str) -> None:
    """Every draw must give cameras that can behave so: checked at the ranges' worst corner
    (the fastest rate, the longest exposure and skew, the shortest latency)."""
    corner = {}
    for name, pick in (("rate", max), ("exposure", max), ("skew", max), ("latency", min)):
        if name in distributions:
            corner[name] = pick(distributions[name].values)
    problem = replace(world.cameras, **corner).problem()
    if problem is not None:
        what = problem[0] if problem[0] in distributions else f"{problem[0]} (the world's)"
        raise InputError(f"{source}: parameters.{what}: {problem[1]}, at the ranges' worst corner")


def _calibration(data, source: str) -> dict[str, float]:
    """calibration: {views, poses, settle, measure}, the chain's defaults where left out."""
    from calibration.selfcal import ChainSettings

    if not isinstance(data, dict):
        raise InputError(f"{source}: calibration: expected a mapping ({', '.join(CALIBRATION_KEYS)})")
    check_keys(data, tuple(CALIBRATION_KEYS), source, "calibration.")
    defaults = ChainSettings()
    settings: dict[str, float] = {}
    for key, (low, high) in CALIBRATION_KEYS.items():
        where = f"calibration.{key}"
        if key in ("views", "poses"):
            settings[key] = _whole(
                data.get(key, getattr(defaults, key)), f"{source}: {where}", int(low), int(high)
            )
            continue
        value = as_float(data.get(key, getattr(defaults, key)), where, source)
        if not low <= value <= high:
            raise InputError(f"{source}: {where}: must be in [{low:g}, {high:g}] s, got {value:g}")
        settings[key] = value
    return settings


def _whole(value, where: str, low: int, high: int) -> int:
    """A whole number in [low, high], or InputError '<where>: ...'."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise InputError(f"{where}: expected a whole number in [{low}, {high}], got {value!r}")
    return value


def _duration(value, where: str) -> float:
    """The trajectory's duration (s), finite and in (0, MAX_DURATION]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: expected a number of seconds, got {value!r}")
    if not 0 < value <= MAX_DURATION:
        raise InputError(f"{where}: must be in (0, {MAX_DURATION:g}] s, got {value:g}")
    return float(value)
