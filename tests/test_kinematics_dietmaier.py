"""FK on a general 6-6 platform: Dietmaier's (1998) example with 40 real assembly modes.

From near each mode (1 mm and 1 mrad away on every axis) Newton-Raphson must converge to that mode, not to
another one and not to a wrong pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from host.geometry import Geometry
from host.kinematics import forward_kinematics, leg_lengths

BASE = np.array(
    [
        [0.0, 0.0, 0.0],
        [1.107915, 0.0, 0.0],
        [0.549094, 0.756063, 0.0],
        [0.735077, -0.223935, 0.525991],
        [0.514188, -0.526063, -0.368418],
        [0.590473, 0.094733, -0.205018],
    ]
)
PLATFORM = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.542805, 0.0, 0.0],
        [0.956919, -0.528915, 0.0],
        [0.665885, -0.353482, 1.402538],
        [0.478359, 1.158742, 0.107672],
        [-0.137087, -0.235121, 0.353913],
    ]
)
LENGTHS = np.array([1.0, 0.645275, 1.086284, 1.503439, 1.281933, 0.771071])
POSTURES = np.array(
    yaml.safe_load((Path(__file__).parent / "data" / "dietmaier_postures.yaml").read_text())["postures"]
)

# Frames coincide (home_height 0) and markers do not matter for FK.
DIETMAIER = Geometry(BASE, PLATFORM, 0.0, 0.01, 10.0, np.eye(3), 0.1, LENGTHS.copy(), "dietmaier")


def test_forty_distinct_real_postures():
    assert len(POSTURES) == 40
    separation = min(np.max(np.abs(POSTURES[i] - POSTURES[j])) for i in range(40) for j in range(i))
    assert separation > 0.1
    for pose in POSTURES:
        np.testing.assert_allclose(leg_lengths(DIETMAIER, pose), LENGTHS, atol=1e-9)


@pytest.mark.parametrize("index", range(40))
def test_newton_converges_to_the_nearby_mode(index):
    rng = np.random.default_rng(index)
    guess = POSTURES[index] + rng.choice([-1.0, 1.0], 6) * 0.001
    solution = forward_kinematics(DIETMAIER, LENGTHS, guess)
    assert solution.residual <= 1e-12
    np.testing.assert_allclose(solution.pose, POSTURES[index], atol=1e-8)
    assert solution.iterations <= 8
