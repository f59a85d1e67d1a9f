"""The wave generator's maths: a periodic motion of one pose axis (sine, or a triangle with
rounded corners), faded in and out so it starts and ends at rest, and the response read
from what was measured: amplitude ratio and phase lag of the fundamental, and the RMS
tracking error. Pure functions; SI units (m or rad, s, Hz; phases in rad)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.kinematics import POSE_AXES
from host.trajectory import Trajectory
from stewart_common.errors import InputError

SHAPES = ("sine", "triangle")
#: Seconds the amplitude takes to fade in, and to fade out (a raised cosine): the wave starts
#: and ends at rest with no step of speed or acceleration.
FADE = 1.0
#: Share of a period each corner of the triangle is rounded over (constant acceleration), so
#: its acceleration stays finite.
TRIANGLE_BLEND = 0.1
#: The fastest wave (Hz): ten setpoints a period at the 200 Hz the legs receive them.
MAX_FREQUENCY = 20.0
#: The most cycles at full amplitude one wave may have.
MAX_CYCLES = 100_000


def _sine(phase: np.ndarray, derivative: int) -> np.ndarray:
    """sin(2 pi phase), or its derivative with respect to the phase (cycles)."""
    return np.sin(2 * math.pi * phase) if derivative == 0 else 2 * math.pi * np.cos(2 * math.pi * phase)


def _triangle(phase: np.ndarray, derivative: int) -> np.ndarray:
    """A unit triangle wave in step with the sine (0 at phase 0, rising, peaks +-1 at a quarter
    and three quarters), its corners rounded by parabolas over TRIANGLE_BLEND of a period, or
    its derivative with respect to the phase."""
    h = TRIANGLE_BLEND / 2  # half a corner's width, in cycles
    u = np.mod(phase + 0.25, 1.0)  # 0: the trough, 0.5: the peak
    to_peak, to_trough = u - 0.5, np.where(u < 0.5, u, u - 1.0)
    at_peak, at_trough = np.abs(to_peak) < h, np.abs(to_trough) < h
    if derivative == 0:
        value = np.where(u <= 0.5, 4 * u - 1, 3 - 4 * u)
        value = np.where(at_peak, 1 - 2 * h - 2 / h * to_peak**2, value)
        value = np.where(at_trough, -1 + 2 * h + 2 / h * to_trough**2, value)
    else:
        value = np.where(u <= 0.5, 4.0, -4.0)
        value = np.where(at_peak, -4 / h * to_peak, value)
        value = np.where(at_trough, 4 / h * to_trough, value)
    return value / (1 - 2 * h)


class Wave(Trajectory):
    """`axis` (index 0..5) of `centre` (6,) moves by amplitude * envelope(t) * shape(f t): the
    envelope rises over `fade` s, holds for `cycles` periods (the steady part, `steady`),
    falls over `fade` s. Starts and ends at `centre`, at rest."""

    def __init__(
        self, centre, axis: int, amplitude: float, frequency: float, cycles: int, shape: str = "sine"
    ):
        self.centre = np.asarray(centre, dtype=float).copy()
        self.axis, self.amplitude, self.frequency, self.cycles = axis, amplitude, frequency, cycles
        self.shape, self.fade = shape, FADE
        self.duration = 2 * FADE + cycles / frequency
        self.steady = (FADE, FADE + cycles / frequency)
        self.source = "wave"
        self._shape = _sine if shape == "sine" else _triangle

    def _envelope(self, times: np.ndarray, derivative: int) -> np.ndarray:
        """The amplitude's share (0..1) at times (s), or its rate (1/s): a raised cosine in each fade."""
        into = np.minimum(times, self.duration - times)  # s from the nearer end
        sign = np.where(times <= self.duration / 2, 1.0, -1.0)
        fading = into < self.fade
        angle = math.pi * np.clip(into, 0.0, self.fade) / self.fade
        if derivative == 0:
            return np.where(fading, 0.5 * (1 - np.cos(angle)), 1.0)
        return np.where(fading, sign * 0.5 * math.pi / self.fade * np.sin(angle), 0.0)

    def offset(self, times: np.ndarray, derivative: int = 0) -> np.ndarray:
        """The axis's displacement from the centre (m or rad) at times (s), or its rate."""
        phase = self.frequency * times
        if derivative == 0:
            return self.amplitude * self._envelope(times, 0) * self._shape(phase, 0)
        return self.amplitude * (
            self._envelope(times, 1) * self._shape(phase, 0)
            + self._envelope(times, 0) * self.frequency * self._shape(phase, 1)
        )

    def _evaluate(self, times: np.ndarray, derivative: int) -> np.ndarray:
        out = np.tile(self.centre if derivative == 0 else np.zeros(6), (len(times), 1))
        out[:, self.axis] += self.offset(times, derivative)
        return out


def make_wave(
    centre, axis, amplitude, frequency, cycles, shape="sine", offset=0.0, names: dict | None = None
) -> Wave:
    """A Wave of one named axis about `centre` + `offset` on that axis, every argument checked:
    InputError naming it (`names` maps argument names to what the caller calls them, e.g.
    {"axis": "--axis"})."""
    name = {key: key for key in ("axis", "amplitude", "frequency", "cycles", "shape", "offset")}
    name.update(names or {})
    if axis not in POSE_AXES:
        raise InputError(f"{name['axis']}: expected one of {', '.join(POSE_AXES)}, got {axis!r}")
    for field, value in (("amplitude", amplitude), ("frequency", frequency), ("offset", offset)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError(f"{name[field]}: expected a finite number, got {value!r}")
    if not amplitude > 0:
        raise InputError(f"{name['amplitude']}: must be > 0 (m or rad), got {amplitude}")
    if not 0 < frequency <= MAX_FREQUENCY:
        raise InputError(
            f"{name['frequency']}: expected (0, {MAX_FREQUENCY:g}] Hz (ten setpoints a period at least), "
            f"got {frequency}"
        )
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= MAX_CYCLES:
        raise InputError(
            f"{name['cycles']}: expected a whole number of cycles 1..{MAX_CYCLES}, got {cycles!r}"
        )
    if shape not in SHAPES:
        raise InputError(f"{name['shape']}: expected one of {', '.join(SHAPES)}, got {shape!r}")
    index = POSE_AXES.index(axis)
    moved = np.asarray(centre, dtype=float).copy()
    moved[index] += offset
    return Wave(moved, index, float(amplitude), float(frequency), cycles, shape)


@dataclass(frozen=True)
class Response:
    """How a signal followed the wave over its steady part: `ratio` of the fundamentals'
    amplitudes, `lag` (rad, positive when it follows late), `rms` of the difference (m or
    rad), from `samples` samples."""

    ratio: float
    lag: float
    rms: float
    samples: int


#: Harmonics fitted beside the fundamental (odd: a triangle's), so that theirs does not leak into it.
HARMONICS = (3, 5, 7)
#: Samples a response needs at least: twice the terms fitted.
MIN_SAMPLES = 2 * (4 + 2 * len(HARMONICS))


def phasor(times: np.ndarray, values: np.ndarray, frequency: float) -> complex:
    """The complex amplitude X of the fundamental, values ~ Re(X exp(i 2 pi f t)) + harmonics
    + a + b t (least squares; the constant and the drift absorb a bias and a slow creep)."""
    omega = 2 * math.pi * frequency
    columns = [np.cos(omega * times), np.sin(omega * times), np.ones_like(times), times]
    for k in HARMONICS:
        columns += [np.cos(k * omega * times), np.sin(k * omega * times)]
    (c, s, *_), *_ = np.linalg.lstsq(np.column_stack(columns), values, rcond=None)
    return complex(c, -s)


def response(times, desired, actual, frequency: float) -> Response:
    """The response of `actual` to `desired`, both sampled at `times` (s); NaN samples are left
    out. InputError when fewer than MIN_SAMPLES remain (too few to fit)."""
    times, desired, actual = (np.asarray(a, dtype=float) for a in (times, desired, actual))
    kept = np.isfinite(times) & np.isfinite(desired) & np.isfinite(actual)
    if kept.sum() < MIN_SAMPLES:
        raise InputError(f"wave: {int(kept.sum())} samples in the steady part, too few to fit a response")
    times, desired, actual = times[kept], desired[kept], actual[kept]
    gain = phasor(times, actual, frequency) / phasor(times, desired, frequency)
    return Response(
        ratio=abs(gain),
        lag=-math.atan2(gain.imag, gain.real),
        rms=float(np.sqrt(np.mean((actual - desired) ** 2))),
        samples=int(kept.sum()),
    )
