"""The correction loop's discrete-time stability model against the known closed forms."""

import math

import numpy as np
import pytest

from host.loop.margin import characteristic_polynomial, delay_samples, gain_margin, spectral_radius


@pytest.mark.parametrize("delay", range(0, 13))
def test_the_plain_integral_with_delay_has_the_classic_margin(delay):
    assert gain_margin(delay, delay_aware=False) == pytest.approx(
        2 * math.sin(math.pi / (2 * (2 * delay + 1))), abs=1e-6
    )


@pytest.mark.parametrize("delay", [0, 1, 5, 20])
def test_the_delay_drops_out_of_the_delay_aware_correction(delay):
    assert gain_margin(delay, delay_aware=True) == pytest.approx(2.0, abs=1e-6)
    assert spectral_radius(0.02, delay, delay_aware=True) == pytest.approx(0.98)


def test_the_polynomials():
    assert np.array_equal(characteristic_polynomial(0.5, 0, delay_aware=False), [1.0, -0.5])
    assert np.array_equal(characteristic_polynomial(0.5, 2, delay_aware=False), [1.0, -1.0, 0.0, 0.5])
    assert np.array_equal(characteristic_polynomial(0.5, 2, delay_aware=True), [1.0, -0.5])


@pytest.mark.parametrize(
    "rate, delay, samples",
    [(50, 0.0, 0), (50, 0.02, 0), (50, 0.021, 1), (50, 0.105, 5), (12.5, 0.185, 2), (1, 0.25, 0)],
)
def test_delay_in_frames(rate, delay, samples):
    assert delay_samples(rate, delay) == samples


def test_bad_delay_is_refused():
    with pytest.raises(ValueError, match="rate must be > 0 Hz"):
        delay_samples(0.0, 0.1)
