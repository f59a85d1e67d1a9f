"""Actuator models, encoder and motion profiles: the physics the firmware runs on."""

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.actuator import BallScrewLeg, Encoder, HydraulicLeg
from firmware_sim.config import default_config
from firmware_sim.profile import approach, brake

CFG = default_config()
DT = CFG.timing.control_period


def _hydraulic(position=0.0, **changes):
    params = CFG.with_changes(hydraulic=changes).hydraulic
    return HydraulicLeg(params, CFG.stroke, DT, position)


def _run(leg, u, steps):
    for _ in range(steps):
        leg.step(u)
    return leg


def test_hydraulic_closed_valve_holds_and_open_valve_saturates():
    leg = _run(_hydraulic(0.01), 0.0, 500)
    assert leg.position == 0.01 and leg.velocity == 0.0
    leg = _run(_hydraulic(), 1.0, 100)
    assert 0.0 < leg.velocity <= CFG.hydraulic.velocity_saturation + 1e-12


def test_hydraulic_spool_is_first_order():
    leg = _hydraulic()
    steps = round(CFG.hydraulic.valve_time_constant / DT)
    _run(leg, 0.5, steps)
    assert abs(leg.spool - 0.5 * (1 - 2.718281828**-1)) < 1e-6


def test_load_slows_extension_and_speeds_retraction():
    up = _run(_hydraulic(), 0.3, 200).velocity
    down = _run(_hydraulic(), -0.3, 200).velocity
    assert 0.0 < up < -down
    no_load = _run(_hydraulic(load_force=0.0, coulomb_friction=0.0, viscous_friction=0.0), 0.3, 200).velocity
    assert abs(no_load - 0.3 * CFG.hydraulic.rated_velocity) < 1e-9
    assert up < no_load


def test_end_stops_clamp_both_legs():
    leg = _run(_hydraulic(CFG.stroke.maximum - 0.001), 1.0, 200)
    assert leg.position == CFG.stroke.maximum and leg.velocity == 0.0
    screw = BallScrewLeg(CFG.ballscrew, CFG.stroke, DT, CFG.stroke.minimum + 0.001)
    _run(screw, -1.0, 200)
    assert screw.position == CFG.stroke.minimum and screw.velocity == 0.0


def test_ballscrew_acceleration_is_force_limited_and_brake_holds():
    screw = BallScrewLeg(CFG.ballscrew, CFG.stroke, DT, 0.0)
    screw.step(1.0)
    p = CFG.ballscrew
    assert screw.velocity <= (p.max_force - p.load_force) / p.moving_mass * DT + 1e-12
    _run(screw, 1.0, 100)
    screw.hold()
    position = screw.position
    screw.hold()
    assert screw.velocity == 0.0 and screw.position == position


def test_encoder_quantises_to_one_micrometre_and_freezes_when_lost():
    exact = Encoder(1e-6, 0.0, random.Random(0))
    assert abs(exact.read(0.0123454) - 0.012345) < 1e-12
    assert abs(exact.read(-0.0000006) + 0.000001) < 1e-12
    noisy = Encoder(1e-6, 3e-7, random.Random(0))
    readings = {round(noisy.read(0.0100004) * 1e6) for _ in range(200)}
    assert readings <= {9999, 10000, 10001} and len(readings) >= 2
    noisy.ok = False
    frozen = noisy.read(0.5)
    assert noisy.read(0.7) == frozen != 0.5


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    start=st.floats(-0.3, 0.3),
    target=st.floats(-0.3, 0.3),
    speed=st.floats(0.01, 0.2),
    accel=st.floats(0.1, 10.0),
)
def test_approach_arrives_within_speed_and_acceleration(start, target, speed, accel):
    position, velocity, arrived = start, 0.0, start == target
    for _ in range(100000):
        if arrived:
            break
        last = velocity
        position, velocity, arrived = approach(position, velocity, target, speed, accel, DT)
        assert abs(velocity) <= speed + 1e-12
        assert arrived or abs(velocity - last) <= accel * DT + 1e-12
    assert arrived and position == target


@settings(max_examples=40, deadline=None, derandomize=True)
@given(velocity=st.floats(-0.2, 0.2), decel=st.floats(0.5, 10.0))
def test_brake_stops_in_the_kinematic_distance(velocity, decel):
    position, v, steps = 0.0, velocity, 0
    while v != 0.0:
        position, v = brake(position, v, decel, DT)
        steps += 1
    assert steps <= abs(velocity) / (decel * DT) + 1
    assert abs(position) <= velocity * velocity / (2 * decel) + abs(velocity) * DT + 1e-12
