"""The inner position loop through the firmware's own frame handler, sampled at 1 kHz in
simulated time (harness/innerloop.py): bounds on the step response and the ramp figures that
`python -m benchmarks firmware` measures (docs/benchmarks.md)."""

import pytest

from firmware_sim.config import default_config
from harness.innerloop import ACTUATORS, GOAL, drive, ramp_errors, step_response


@pytest.mark.parametrize("actuator", ACTUATORS)
def test_step_response_rise_overshoot_steady_state(actuator):
    response = step_response(actuator)
    assert response.rise <= 0.040
    assert response.t10 <= 0.005  # the points apply at their time (the step is smoothed over one)
    assert response.overshoot <= 0.05
    assert response.steady <= 2e-6  # m: quantisation 1 um, noise 0.3 um


@pytest.mark.parametrize("actuator", ACTUATORS)
def test_ramp_following_error_within_goal(actuator):
    errors = ramp_errors(actuator)
    assert errors.from_50ms <= GOAL  # from 50 ms after the speed step 0 -> 30 mm/s
    assert errors.smooth_start <= GOAL  # throughout a start at 0.5 m/s²
    assert errors.above_goal <= 0.050


def test_interpolation_modes_all_track_a_ramp():
    for mode in ("cubic", "linear"):
        config = default_config().with_changes(timing={"interpolation": mode})
        positions, _ = drive(config, lambda t: (t * 0.01, 0.01), 0.5)
        assert positions[-1] == pytest.approx(0.005, abs=1e-4), mode
