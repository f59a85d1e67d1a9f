"""The wave generator's maths (host.wave): the motion starts and ends at rest, stays within its
amplitude, its rates are its positions' derivatives; the response read from samples gives back
the gain, lag and error that made them."""

from __future__ import annotations

import math
import multiprocessing

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.frames import Frames, ToHome, frames_to_home
from host.trajectory import Converted
from host.wave import FADE, MAX_FREQUENCY, make_wave, phasor, response
from stewart_common.errors import InputError

frequencies = st.floats(0.05, MAX_FREQUENCY)
amplitudes = st.floats(1e-5, 0.02)
shapes = st.sampled_from(["sine", "triangle"])
CENTRE = np.array([0.001, -0.002, 0.003, 0.0, 0.01, -0.02])


@settings(deadline=None, max_examples=60)
@given(frequencies, amplitudes, st.integers(1, 5), shapes, st.sampled_from(["x", "z", "theta"]))
def test_a_wave_starts_and_ends_at_rest_at_its_centre_within_its_amplitude(f, a, cycles, shape, axis):
    wave = make_wave(CENTRE, axis, a, f, cycles, shape)
    ends = np.array([0.0, wave.duration])
    np.testing.assert_allclose(wave.sample_many(ends), [CENTRE, CENTRE], atol=1e-15)
    np.testing.assert_allclose(wave.velocity_many(ends), np.zeros((2, 6)), atol=1e-12)
    times = np.linspace(0, wave.duration, 4001)
    poses = wave.sample_many(times)
    moved = poses - CENTRE
    index = ["x", "y", "z", "alpha", "beta", "theta"].index(axis)
    assert np.all(np.delete(moved, index, axis=1) == 0)
    assert np.abs(moved[:, index]).max() <= a * (1 + 1e-12)
    assert wave.duration == pytest.approx(2 * FADE + cycles / f)


@settings(deadline=None, max_examples=60)
@given(frequencies, amplitudes, st.integers(1, 3), shapes)
def test_a_wave_s_rates_are_the_derivative_of_its_poses(f, a, cycles, shape):
    wave = make_wave(np.zeros(6), "y", a, f, cycles, shape)
    step = 1e-6
    times = np.random.default_rng(1).uniform(step, wave.duration - step, 200)
    numeric = (wave.sample_many(times + step) - wave.sample_many(times - step)) / (2 * step)
    # the triangle's corners change slope over TRIANGLE_BLEND of a period: a step that straddles a
    # joint of its pieces differs by at most its acceleration times the step
    tolerance = a * (2 * math.pi * f) ** 2 * 200 * step + a * 1e-6
    np.testing.assert_allclose(wave.velocity_many(times), numeric, atol=tolerance)


def test_the_steady_part_reaches_the_amplitude_and_the_triangle_is_linear_between_corners():
    sine = make_wave(np.zeros(6), "x", 1e-3, 2.0, 4, "sine")
    start, end = sine.steady
    times = np.linspace(start, end, 8001)
    assert np.abs(sine.sample_many(times)[:, 0]).max() == pytest.approx(1e-3, rel=1e-6)
    triangle = make_wave(np.zeros(6), "x", 1e-3, 2.0, 4, "triangle")
    values = triangle.sample_many(times)[:, 0]
    assert values.max() == pytest.approx(1e-3, rel=1e-9) and values.min() == pytest.approx(-1e-3, rel=1e-9)
    rates = triangle.velocity_many(times)[:, 0]
    cruise = np.abs(rates) > 0.999 * np.abs(rates).max()
    assert cruise.mean() > 0.8  # straight between its rounded corners


def test_offset_moves_the_centre_and_bad_arguments_are_named():
    wave = make_wave(CENTRE, "z", 1e-3, 1.0, 2, offset=0.002)
    np.testing.assert_allclose(wave.start, CENTRE + [0, 0, 0.002, 0, 0, 0])
    names = {"axis": "--axis", "frequency": "--frequency", "cycles": "--cycles", "shape": "--shape"}
    for kwargs, match in (
        ({"axis": "w"}, "--axis: expected one of x, y, z"),
        ({"frequency": 50.0}, r"--frequency: expected \(0, 20\] Hz"),
        ({"frequency": math.nan}, "--frequency: expected a finite number"),
        ({"amplitude": -1e-3}, "amplitude: must be > 0"),
        ({"cycles": 0}, "--cycles: expected a whole number"),
        ({"shape": "square"}, "--shape: expected one of sine, triangle"),
    ):
        arguments = {"axis": "x", "amplitude": 1e-3, "frequency": 1.0, "cycles": 2, **kwargs}
        with pytest.raises(InputError, match=match):
            make_wave(np.zeros(6), names=names, **arguments)


@settings(deadline=None, max_examples=80)
@given(
    st.floats(0.1, 10.0),
    st.floats(0.3, 1.5),
    st.floats(-1.2, 1.2),
    st.floats(-1e-3, 1e-3),
    shapes,
)
def test_the_response_gives_back_the_gain_and_lag_that_made_the_samples(f, ratio, lag, bias, shape):
    wave = make_wave(np.zeros(6), "x", 1e-3, f, 6, shape)
    delay = lag / (2 * math.pi * f)
    start, end = wave.steady
    times = np.sort(np.random.default_rng(3).uniform(start + abs(delay), end - abs(delay), 400))
    desired = wave.offset(times)
    # scaled and delayed (a delay keeps even the triangle's shape): that gain and that lag
    actual = ratio * wave.offset(times - delay) + bias
    found = response(times, desired, actual, f)
    # the triangle's harmonics above the seventh, not fitted, leak into the fundamental a little
    tolerance = 1e-6 if shape == "sine" else 1e-3
    assert found.ratio == pytest.approx(ratio, rel=tolerance)
    assert found.lag == pytest.approx(lag, abs=tolerance)
    assert found.samples == 400


def test_the_response_leaves_out_missing_samples_and_needs_enough_of_them():
    times = np.linspace(0, 2, 60)
    desired = np.sin(2 * math.pi * times)
    actual = 0.5 * desired + 1e-4
    actual[::3] = np.nan  # rows without a measurement
    found = response(times, desired, actual, 1.0)
    assert found.ratio == pytest.approx(0.5) and found.samples == 40
    assert found.rms == pytest.approx(np.sqrt(np.nanmean((actual - desired) ** 2)))
    with pytest.raises(InputError, match="too few to fit"):
        response(times[:25], desired[:25], actual[:25], 1.0)  # 16 measured
    assert abs(phasor(times, np.cos(2 * math.pi * times), 1.0) - 1) < 1e-12


def test_a_wave_in_a_frame_turns_about_its_pivot():
    frames = Frames(pivot=np.array([0.0, 0.0, 0.2]))
    wave = make_wave(np.zeros(6), "beta", 0.01, 1.0, 2)
    seen = Converted(wave, ToHome(frames, 0.9))
    times = np.linspace(0, wave.duration, 300)
    homes = seen.sample_many(times)
    np.testing.assert_allclose(homes, [frames_to_home(p, frames, 0.9) for p in wave.sample_many(times)])
    # handed to serve's control process through a queue, as serve's channel does
    channel = multiprocessing.get_context("spawn").Queue()
    channel.put(seen)
    np.testing.assert_array_equal(channel.get(timeout=10).sample_many(times), homes)
    assert np.abs(homes[:, 0]).max() > 1e-3  # turning about a pivot 0.2 m up moves the origin sideways
    step = 1e-6
    numeric = (seen.sample_many(times[1:-1] + step) - seen.sample_many(times[1:-1] - step)) / (2 * step)
    np.testing.assert_allclose(seen.velocity_many(times[1:-1]), numeric, atol=1e-6)
