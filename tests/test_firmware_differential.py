"""The C firmware against firmware_sim, event for event (harness/differential.py): the same
frames, arrival times and encoder readings fed to both, every frame each sends and every
actuator command compared.

- double build: every frame to the bit and every command exactly, over hypothesis-drawn and
  seeded streams of valid and hostile traffic that visit every state and every fault;
- float32 build (the target's arithmetic): every frame's signals exactly but the four scaled
  measurements (within one count: FLOAT32_FRAMES), every command within FLOAT32_DRIVE.

`python -m benchmarks firmware` plays 100 000 frames and more (benchmarks/bench_firmware.py).
"""

from __future__ import annotations

import logging

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_sim.cengine import CEngine
from harness.differential import (
    FLOAT32_DRIVE,
    FLOAT32_FRAMES,
    HypothesisChoices,
    RandomChoices,
    Stream,
    compare,
    frames_within,
)
from protocol import Fault, NodeState


@pytest.fixture(autouse=True)
def _quiet():
    """The reference logs every fault it trips; thousands of them here."""
    logging.getLogger("firmware_sim").setLevel(logging.ERROR)
    yield
    logging.getLogger("firmware_sim").setLevel(logging.NOTSET)


@pytest.fixture(scope="module")
def double(c_library):
    return CEngine(c_library)


@pytest.fixture(scope="module")
def float32(c_library):
    return CEngine(c_library.with_name("libstewart_link_f32.so"))


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.large_base_example,
        HealthCheck.function_scoped_fixture,
    ],
)
@given(st.data())
def test_drawn_streams_give_the_same_frames_and_commands(double, data):
    result = compare(Stream(HypothesisChoices(data), periods=60), double)
    assert not result.mismatches, result.mismatches[0]


def test_seeded_streams_reach_every_state_and_fault_and_agree_to_the_bit(double):
    frames, states, faults = 0, set(), 0
    for seed in range(12):
        stream = Stream(RandomChoices(seed), periods=300)
        result = compare(stream, double)
        assert not result.mismatches, (seed, result.mismatches[0])
        assert result.drive_error == 0.0
        frames, states, faults = frames + result.frames, states | result.states, faults | result.faults
    assert states == set(NodeState)
    assert faults == int(Fault.FOLLOWING_ERROR | Fault.STROKE_LIMIT | Fault.VELOCITY_LIMIT) | int(
        Fault.HOST_HEARTBEAT_TIMEOUT | Fault.SETPOINT_TIMEOUT | Fault.ENCODER | Fault.ESTOP | Fault.E2E_ERRORS
    ) | int(Fault.INTERNAL)
    assert frames > 5000


def test_the_float32_build_agrees_within_its_tolerances(float32):
    for seed in range(8):
        result = compare(
            Stream(RandomChoices(1000 + seed), periods=300),
            float32,
            drive_tolerance=FLOAT32_DRIVE,
            frames_equal=frames_within(FLOAT32_FRAMES),
        )
        assert not result.mismatches, (seed, result.mismatches[0])
