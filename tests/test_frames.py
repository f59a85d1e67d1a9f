"""Frames (pivot, work, tool): conversions both ways, the pivot staying put, the file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.frames import (
    Frames,
    convert,
    frames_from_dict,
    frames_to_home,
    home_to_frames,
    load_frames,
    pivot_in_base,
)
from stewart_common.errors import InputError

HOME_HEIGHT = 0.9
unit = st.floats(-1.0, 1.0, allow_nan=False)
#: poses away from gimbal lock (|beta| < 1.2 rad), where Euler angles round-trip exactly
poses = st.lists(unit, min_size=6, max_size=6).map(lambda u: np.array(u) * [0.5, 0.5, 0.5, 3.0, 1.2, 3.0])
points = st.lists(unit, min_size=3, max_size=3).map(lambda u: np.array(u) * 0.5)


@st.composite
def frames(draw):
    return Frames(
        pivot=draw(points),
        work=draw(st.one_of(st.none(), poses)),
        tool=draw(poses),
    )


def test_default_frames_are_the_home_convention():
    pose = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3])
    np.testing.assert_allclose(home_to_frames(pose, Frames(), HOME_HEIGHT), pose, atol=1e-15)
    np.testing.assert_allclose(frames_to_home(pose, Frames(), HOME_HEIGHT), pose, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(poses, st.lists(frames(), min_size=1, max_size=4))
def test_a_chain_of_conversions_and_back_is_the_identity(pose, chain):
    home = Frames()
    current, frames_now = pose, home
    for target in chain + [home]:
        current = convert(current, frames_now, target, HOME_HEIGHT)
        frames_now = target
    np.testing.assert_allclose(current, pose, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(poses, frames(), st.lists(unit, min_size=3, max_size=3))
def test_a_rotation_about_the_pivot_leaves_the_pivot_in_place(pose, chosen, turn):
    in_frames = home_to_frames(pose, chosen, HOME_HEIGHT)
    turned = in_frames.copy()
    turned[3:] += np.array(turn) * 0.5
    before = pivot_in_base(pose, chosen, HOME_HEIGHT)
    after = pivot_in_base(frames_to_home(turned, chosen, HOME_HEIGHT), chosen, HOME_HEIGHT)
    np.testing.assert_allclose(after, before, atol=1e-12)


def test_pivot_above_the_platform_makes_a_tilt_move_the_origin():
    # tilting by beta about a pivot 0.1 m above the platform origin swings the origin sideways
    frames = Frames(pivot=(0.0, 0.0, 0.1))
    beta = math.radians(10)
    home = frames_to_home([0, 0, 0, 0, beta, 0], frames, HOME_HEIGHT)
    # origin = pivot - R c: x = -0.1 sin(beta), z = 0.1 (1 - cos(beta))
    np.testing.assert_allclose(
        home, [-0.1 * math.sin(beta), 0, 0.1 * (1 - math.cos(beta)), 0, beta, 0], atol=1e-15
    )


def test_tool_and_work_frames_by_hand():
    # tool 0.2 m above the platform origin; work frame = base frame: a zero pose in the frames
    # puts the tool frame on the base frame, so the platform origin is 0.2 m below the base
    frames = Frames(work=(0, 0, 0, 0, 0, 0), tool=(0, 0, 0.2, 0, 0, 0))
    np.testing.assert_allclose(
        frames_to_home(np.zeros(6), frames, HOME_HEIGHT), [0, 0, -0.2 - HOME_HEIGHT, 0, 0, 0], atol=1e-15
    )
    # work frame turned by 90 deg about Z: +x in the work frame is +y in the base frame
    turned = Frames(work=(0, 0, HOME_HEIGHT, 0, 0, math.pi / 2))
    np.testing.assert_allclose(
        frames_to_home([0.1, 0, 0, 0, 0, 0], turned, HOME_HEIGHT), [0, 0.1, 0, 0, 0, math.pi / 2], atol=1e-15
    )


def test_frames_file_round_trip_and_json(tmp_path):
    path = tmp_path / "frames.yaml"
    path.write_text("pivot: [0, 0, 0.1]\ntool: [0, 0, 0.2, 0, 0, 0]\nwork: [0.1, 0, 0.9, 0, 0, 0.5]\n")
    frames = load_frames(path)
    np.testing.assert_array_equal(frames.pivot, [0, 0, 0.1])
    data = json.loads(json.dumps(frames.to_dict()))
    again = frames_from_dict(data)
    for name in ("pivot", "work", "tool"):
        np.testing.assert_array_equal(getattr(again, name), getattr(frames, name))
    assert "work" not in Frames().to_dict()


@pytest.mark.parametrize(
    "text, message",
    [
        ("pivot: [0, 0]\n", r"frames.yaml: pivot: expected shape 3, got 2"),
        ("tool: [0, 0, 0, 0, 0, .nan]\n", r"frames.yaml: tool: contains NaN"),
        ("work: fast\n", r"frames.yaml: work: expected"),
        (
            "pivott: [0, 0, 0]\n",
            r"frames.yaml: pivott: unknown key \(did you mean 'pivot'\? expected one of pivot, work, tool\)",
        ),
        ("[1, 2]\n", r"frames.yaml: expected a mapping"),
    ],
)
def test_frames_file_errors_name_file_and_field(tmp_path, text, message):
    path = tmp_path / "frames.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as caught:
        load_frames(path)
    assert "\n" not in str(caught.value)
