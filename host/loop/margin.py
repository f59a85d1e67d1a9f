"""The vision correction's stability from its discrete-time model, pure (docs/world.md).

One update per camera frame; g is the weight of each measurement (--gain), b the rig's error,
c_k the correction after update k. The correction in effect when frame k was exposed is
c_(k-1-d): the d frames before it were exposed before the updates they caused took effect
(the camera's latency and the setpoint lead, `delay_samples`).

- The plain integral of the measured error e_k = -(b + c_(k-1-d)):
  c_k = c_(k-1) + g e_k, characteristic polynomial z^(d+1) - z^d + g,
  stable for 0 < g < 2 sin(pi / (2 (2d + 1))) (2 without delay, 1 for d = 1, ...).
- The delay-aware correction (host.loop.correction) sets each measurement against the command
  in effect at its exposure, so its sample is -b whatever c was: c_k = (1 - g) c_(k-1) - g b,
  characteristic polynomial z - (1 - g), stable for 0 < g < 2 at any delay.
"""

from __future__ import annotations

import math

import numpy as np


def characteristic_polynomial(gain: float, delay: int, delay_aware: bool) -> np.ndarray:
    """Coefficients (highest power first) of the loop's characteristic polynomial for a gain
    per update and a delay of `delay` frames."""
    if delay_aware:
        return np.array([1.0, gain - 1.0])
    coefficients = np.zeros(delay + 2)
    coefficients[:2] = 1.0, -1.0
    coefficients[-1] += gain
    return coefficients


def spectral_radius(gain: float, delay: int, delay_aware: bool) -> float:
    """The largest |root|: below 1 the loop is stable, and the error shrinks by it per frame."""
    return float(np.max(np.abs(np.roots(characteristic_polynomial(gain, delay, delay_aware)))))


def gain_margin(delay: int, delay_aware: bool, tolerance: float = 1e-9) -> float:
    """The largest gain the loop is stable for (bisection on the roots; stable just above 0)."""
    low, high = 0.0, 4.0
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if spectral_radius(middle, delay, delay_aware) < 1.0 else (low, middle)
    return low


def delay_samples(rate: float, delay: float) -> int:
    """d: how many frames are exposed (at `rate`, Hz) between one update and the first frame
    that sees it, for an update taking effect `delay` (s) after its frame's exposure."""
    if not rate > 0 or not delay >= 0:
        raise ValueError(f"rate must be > 0 Hz and delay >= 0 s, got {rate} Hz, {delay} s")
    return max(0, math.ceil(delay * rate - 1e-9) - 1)
