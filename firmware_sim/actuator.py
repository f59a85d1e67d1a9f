"""Models of one leg's actuator and its encoder, stepped at the firmware's control rate.

Every actuator takes a normalised drive command ``u`` in [-1, 1] once per step of ``dt``
seconds and integrates its own physics; positions are extensions in metres (0 = the leg at
its zero length), velocities in m/s, forces in N, pressures in Pa.

- `HydraulicLeg` — the paper's electro-hydraulic leg: a servo valve whose spool follows ``u``
  with first-order dynamics, feeding a cylinder through the valve's orifice law (flow ~ spool
  opening x sqrt(pressure drop)), so the load force and friction reduce the speed in one
  direction and raise it in the other; the oil column and moving mass add a first-order lag;
  the pump flow caps the speed (velocity saturation). Disabled, a load-holding valve locks
  the cylinder: the leg holds.
- `BallScrewLeg` — the electric alternative: a servo amplifier in velocity mode (``u`` = speed
  demand) with a first-order velocity loop, torque-limited acceleration that the load force
  and friction eat into, and a holding brake when disabled.
- `Encoder` — the leg's linear encoder: 1 um quantisation, Gaussian noise ahead of the
  quantiser (from a seeded table), and an injectable signal-loss fault.

Both legs stop hard at the stroke end stops. Only plain floats on the hot path (no numpy):
`step()` runs 6000 times per simulated second.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

NOISE_BITS = 12  # encoder noise table of 4096 Gaussian samples


@dataclass(frozen=True)
class HydraulicParams:
    """Electro-hydraulic leg (SI units)."""

    supply_pressure: float  # Pa, pump pressure at the valve
    piston_area: float  # m^2, effective cylinder area
    rated_velocity: float  # m/s, no-load speed at full spool opening
    valve_time_constant: float  # s, spool's first-order lag
    mechanical_time_constant: float  # s, oil column + moving mass as a first-order lag
    velocity_saturation: float  # m/s, pump flow limit
    coulomb_friction: float  # N, seal friction
    viscous_friction: float  # N s/m
    load_force: float  # N, gravity share of the platform, pushing the leg shorter


@dataclass(frozen=True)
class BallScrewParams:
    """Electric ball-screw leg (SI units)."""

    rated_velocity: float  # m/s, linear speed at u = 1 (motor top speed x lead)
    velocity_time_constant: float  # s, servo amplifier's velocity loop
    max_force: float  # N, motor peak torque as thrust
    moving_mass: float  # kg, rotor inertia reflected + screw + leg share
    coulomb_friction: float  # N
    viscous_friction: float  # N s/m
    load_force: float  # N, pushing the leg shorter


@dataclass(frozen=True)
class StrokeParams:
    """Hard end stops of the actuator (m, extension)."""

    minimum: float  # m, shortest extension
    maximum: float  # m, longest extension


def _end_stops(x: float, v: float, low: float, high: float) -> tuple[float, float]:
    """Position and velocity after the hard stops: at a stop, no speed into it."""
    if x >= high:
        return high, (0.0 if v > 0.0 else v)
    if x <= low:
        return low, (0.0 if v < 0.0 else v)
    return x, v


def _lag_factor(time_constant: float, dt: float) -> float:
    """Exact discrete first-order lag gain: y += (x - y) * factor each step of dt."""
    return 1.0 - math.exp(-dt / time_constant)


class _Leg:
    """What both legs share: `position` (m) within the end stops, `velocity` (m/s), step dt (s)."""

    __slots__ = ("_dt", "_smax", "_smin", "position", "velocity")

    def __init__(self, stroke: StrokeParams, dt: float, position: float):
        self._dt = dt
        self._smin = stroke.minimum
        self._smax = stroke.maximum
        self.position = min(max(position, stroke.minimum), stroke.maximum)
        self.velocity = 0.0


class HydraulicLeg(_Leg):
    """Servo valve + cylinder; `step(u)` advances dt seconds, `position` in m, `velocity` m/s."""

    __slots__ = ("_am", "_av", "_coulomb", "_inv_force", "_load", "_viscous", "_vr", "_vsat", "spool")

    def __init__(self, params: HydraulicParams, stroke: StrokeParams, dt: float, position: float = 0.0):
        super().__init__(stroke, dt, position)
        self._av = _lag_factor(params.valve_time_constant, dt)
        self._am = _lag_factor(params.mechanical_time_constant, dt)
        self._vr = params.rated_velocity
        self._vsat = params.velocity_saturation
        self._load = params.load_force
        self._coulomb = params.coulomb_friction
        self._viscous = params.viscous_friction
        self._inv_force = 1.0 / (params.supply_pressure * params.piston_area)
        self.spool = 0.0

    def step(self, u: float) -> None:
        """Advance one step with valve command u in [-1, 1] (clipped)."""
        u = 1.0 if u > 1.0 else -1.0 if u < -1.0 else u
        spool = self.spool + (u - self.spool) * self._av
        self.spool = spool
        v = self.velocity
        if spool != 0.0:
            friction = self._viscous * v + (self._coulomb if v > 0.0 else -self._coulomb if v < 0.0 else 0.0)
            load_ratio = (self._load + friction) * self._inv_force
            drop = 1.0 - load_ratio if spool > 0.0 else 1.0 + load_ratio
            if drop < 0.0:
                drop = 0.0
            elif drop > 2.0:
                drop = 2.0
            target = self._vr * spool * math.sqrt(drop)
            if target > self._vsat:
                target = self._vsat
            elif target < -self._vsat:
                target = -self._vsat
        else:
            target = 0.0
        v += (target - v) * self._am
        self.position, self.velocity = _end_stops(self.position + v * self._dt, v, self._smin, self._smax)

    def hold(self) -> None:
        """Disabled drive: the load-holding (blocking) valve locks the cylinder, the leg stops at
        once, and the servo spool returns to centre."""
        self.spool -= self.spool * self._av
        self.velocity = 0.0


class BallScrewLeg(_Leg):
    """Servo motor + ball screw; `step(u)` with u = speed demand / rated speed, brake when held."""

    __slots__ = ("_amax", "_av", "_coulomb", "_inv_mass", "_load", "_viscous", "_vr")

    def __init__(self, params: BallScrewParams, stroke: StrokeParams, dt: float, position: float = 0.0):
        super().__init__(stroke, dt, position)
        self._av = _lag_factor(params.velocity_time_constant, dt)
        self._vr = params.rated_velocity
        self._inv_mass = 1.0 / params.moving_mass
        self._load = params.load_force
        self._coulomb = params.coulomb_friction
        self._viscous = params.viscous_friction
        self._amax = params.max_force * self._inv_mass

    def step(self, u: float) -> None:
        """Advance one step with speed demand u in [-1, 1] (clipped)."""
        u = 1.0 if u > 1.0 else -1.0 if u < -1.0 else u
        v = self.velocity
        # the amplifier asks for this acceleration; the motor's thrust, minus load and friction, caps it
        wanted = (u * self._vr - v) * self._av / self._dt
        resist = (
            self._load
            + self._viscous * v
            + (self._coulomb if v > 0.0 else -self._coulomb if v < 0.0 else 0.0)
        ) * self._inv_mass
        ceiling = self._amax - resist
        floor = -self._amax - resist
        if wanted > ceiling:
            wanted = ceiling
        elif wanted < floor:
            wanted = floor
        v += wanted * self._dt
        self.position, self.velocity = _end_stops(self.position + v * self._dt, v, self._smin, self._smax)

    def hold(self) -> None:
        """Brake on: the screw stops at once and holds against the load."""
        self.velocity = 0.0


class Encoder:
    """Linear encoder: `count(x)` -> counts, `read(x)` -> counts x resolution (m); `ok` False
    after signal loss.

    The noise ahead of the quantiser is Gaussian, drawn from a table of 2**NOISE_BITS samples
    made from the seeded generator at power-on and indexed by random bits each read (one C
    call instead of random.gauss's Python code on the 1 kHz path).
    """

    __slots__ = ("_bits", "_inv_res", "_last", "_table", "noise", "ok", "resolution")

    def __init__(self, resolution: float, noise: float, rng: random.Random):
        self.resolution = resolution
        self.noise = noise
        self.ok = True
        self._inv_res = 1.0 / resolution
        self._bits = rng.getrandbits
        self._table = [rng.gauss(0.0, noise) for _ in range(1 << NOISE_BITS)] if noise > 0.0 else None
        self._last = 0

    def count(self, position: float) -> int:
        """Quantised, noisy reading of the true position (m) in counts; frozen at the last
        value when lost."""
        if not self.ok:
            return self._last
        if self._table is not None:
            position += self._table[self._bits(NOISE_BITS)]
        value = math.floor(position * self._inv_res + 0.5)
        self._last = value
        return value

    def read(self, position: float) -> float:
        """`count(position)` in metres."""
        return self.count(position) * self.resolution


def make_leg(
    kind: str,
    hydraulic: HydraulicParams,
    ballscrew: BallScrewParams,
    stroke: StrokeParams,
    dt: float,
    position: float,
) -> HydraulicLeg | BallScrewLeg:
    """The actuator model named by kind ("hydraulic" or "ballscrew") at the given extension (m)."""
    if kind == "hydraulic":
        return HydraulicLeg(hydraulic, stroke, dt, position)
    if kind == "ballscrew":
        return BallScrewLeg(ballscrew, stroke, dt, position)
    raise ValueError(f"unknown actuator kind {kind!r} (expected hydraulic or ballscrew)")
