"""Trajectories: the paper's experiment, synchronised moves, holds, sequences, the motion check."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry
from host.reach import Reachability
from host.trajectory import (
    PAPER_LIMITS,
    Waypoints,
    check_motion,
    concatenate,
    hold,
    lead_in,
    motion_checks,
    paper_trajectory,
    point_to_point,
)
from stewart_common.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry(ROOT / "examples" / "paper-rig.yaml")
LIMITS = np.array(PAPER_LIMITS)


def fine_times(trajectory, count=20001):
    return np.linspace(0.0, trajectory.duration, count)


def numeric_derivative(trajectory, times, step=1e-6):
    return (trajectory.sample_many(times + step) - trajectory.sample_many(times - step)) / (2 * step)


def test_paper_trajectory_reaches_every_limit_together_at_uniform_speed():
    path = paper_trajectory()
    assert path.duration == pytest.approx(20.0)
    np.testing.assert_allclose(path.sample(0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(path.end, 0.0, atol=1e-12)
    # the apexes: +limits at the first reversal, -limits at the second, all six axes at once
    speed = 4.0 / (20.0 - 1.5 * 0.5)
    first_apex = 0.25 + (1.0 / speed - 0.25) + 0.25
    second_apex = first_apex + 0.5 + (2.0 / speed - 0.25)
    np.testing.assert_allclose(path.sample(first_apex), LIMITS, rtol=1e-12)
    np.testing.assert_allclose(path.sample(second_apex), -LIMITS, rtol=1e-12)
    poses = path.sample_many(fine_times(path))
    assert np.all(np.abs(poses) <= LIMITS * (1 + 1e-12))
    # uniform speed: the speed in cruise is the same everywhere, 4 limits / (T - 1.5 blend)
    velocity = path.velocity_many(fine_times(path))
    cruising = np.isclose(np.abs(velocity[:, 0]), speed * LIMITS[0], rtol=1e-9)
    assert cruising.mean() > 0.9
    np.testing.assert_allclose(
        np.abs(velocity[cruising]), speed * LIMITS * np.ones((cruising.sum(), 1)), rtol=1e-9
    )
    # x moves at 31 mm/s, and the velocity is the derivative of the position
    assert speed * LIMITS[0] == pytest.approx(0.0311688, rel=1e-5)
    inner = fine_times(path, 997)[1:-1]
    np.testing.assert_allclose(path.velocity_many(inner), numeric_derivative(path, inner), atol=1e-7)


def test_paper_trajectory_passes_the_motion_check_on_the_paper_rig():
    check_motion(GEOMETRY, paper_trajectory())


def test_clamped_outside_the_duration():
    path = paper_trajectory(duration=10.0, blend=1.0)
    np.testing.assert_array_equal(path.sample_many([-5.0, 0.0]), np.zeros((2, 6)))
    np.testing.assert_allclose(path.sample(99.0), path.end)
    np.testing.assert_array_equal(path.velocity_many([-1.0, 11.0]), np.zeros((2, 6)))


def test_paper_trajectory_rejects_impossible_blend():
    with pytest.raises(InputError, match="blend"):
        paper_trajectory(duration=1.0, blend=1.0)


@pytest.mark.parametrize("profile", ["trapezoid", "scurve"])
@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    start=st.lists(st.floats(-0.1, 0.1), min_size=6, max_size=6),
    goal=st.lists(st.floats(-0.1, 0.1), min_size=6, max_size=6),
    scale=st.floats(0.1, 10.0),
)
def test_point_to_point_is_synchronised_and_within_limits(profile, start, goal, scale):
    vmax = np.array([0.05, 0.04, 0.03, 0.06, 0.06, 0.1]) * scale
    amax = np.array([0.2, 0.1, 0.1, 0.3, 0.3, 0.4])
    move = point_to_point(start, goal, vmax, amax, profile=profile)
    np.testing.assert_allclose(move.sample(0.0), start, atol=1e-15)
    np.testing.assert_allclose(move.end, goal, atol=1e-12)
    times = fine_times(move, 4001)
    velocity = move.velocity_many(times)
    assert np.all(np.abs(velocity) <= vmax * (1 + 1e-9))
    np.testing.assert_allclose(velocity[[0, -1]], 0.0, atol=1e-12)
    dt = times[1] - times[0] if move.duration > 0 else 1.0
    acceleration = np.diff(velocity, axis=0) / dt
    assert np.all(np.abs(acceleration) <= amax * (1 + 1e-6))
    delta = np.asarray(goal) - np.asarray(start)
    if np.any(np.abs(delta) > 1e-9):
        # synchronised: every axis is the same fraction of the way at every instant
        progress = (move.sample_many(times) - start)[:, np.argmax(np.abs(delta))] / delta[
            np.argmax(np.abs(delta))
        ]
        np.testing.assert_allclose(move.sample_many(times), start + progress[:, None] * delta, atol=1e-12)
    if profile == "trapezoid" and np.any(np.abs(delta) > 1e-9):
        # time-optimal for the limiting axis: some axis hits its velocity or acceleration limit
        assert np.max(np.abs(velocity) / vmax) > 0.999 or np.max(np.abs(acceleration) / amax) > 0.99


def test_trapezoid_timing_matches_the_textbook():
    # 0.1 m at 0.05 m/s and 0.2 m/s²: ramp 0.25 s, cruise 1.75 s -> 2.25 s
    move = point_to_point(np.zeros(6), [0.1, 0, 0, 0, 0, 0], [0.05] * 6, [0.2] * 6)
    assert move.duration == pytest.approx(2.25)
    # a short move never reaches the cruise speed: a triangle, 2 * sqrt(d / a)
    short = point_to_point(np.zeros(6), [0.001, 0, 0, 0, 0, 0], [0.05] * 6, [0.2] * 6)
    assert short.duration == pytest.approx(2 * math.sqrt(0.001 / 0.2))


def test_scurve_has_continuous_acceleration():
    move = point_to_point(np.zeros(6), [0.1, 0.05, 0, 0, 0, 0.1], [0.05] * 6, [0.2] * 6, profile="scurve")
    times = fine_times(move, 20001)
    acceleration = np.diff(move.velocity_many(times)[:, 0]) / (times[1] - times[0])
    assert np.max(np.abs(np.diff(acceleration))) < 0.2 * 1e-2  # no jump anywhere
    trapezoid = point_to_point(np.zeros(6), [0.1, 0.05, 0, 0, 0, 0.1], [0.05] * 6, [0.2] * 6)
    assert move.duration > trapezoid.duration


def test_zero_move_and_bad_profile():
    pose = [0.01, 0, 0, 0, 0, 0]
    assert point_to_point(pose, pose).duration == 0.0
    with pytest.raises(InputError, match="profile"):
        point_to_point(np.zeros(6), pose, profile="sine")
    with pytest.raises(InputError, match="max_velocity"):
        point_to_point(np.zeros(6), pose, max_velocity=[0, 1, 1, 1, 1, 1])


def test_concatenate_and_lead_in():
    out = point_to_point(np.zeros(6), [0.05, 0, 0, 0, 0, 0])
    back = point_to_point(out.end, np.zeros(6))
    whole = concatenate(out, hold(out.end, 1.5), back)
    assert whole.duration == pytest.approx(out.duration + 1.5 + back.duration)
    np.testing.assert_allclose(whole.sample(out.duration + 0.7), out.end)
    np.testing.assert_allclose(
        whole.sample_many([out.duration + 1.5 + back.duration / 2]), back.sample_many([back.duration / 2])
    )
    with pytest.raises(InputError, match="piece 2 starts 50 mm away on x"):
        concatenate(out, out)
    here = np.array([0.02, -0.01, 0.005, 0.01, 0, 0])
    started = lead_in(here, paper_trajectory())
    np.testing.assert_allclose(started.sample(0.0), here)
    np.testing.assert_allclose(
        started.sample(started.lead_time + 3.0), paper_trajectory().sample(3.0), atol=1e-12
    )


def test_check_motion_names_time_leg_and_limit():
    path = paper_trajectory()
    with pytest.raises(
        InputError,
        match=r"paper trajectory: t=\d+\.\d{3} s: leg \d velocity .* m/s beyond max_leg_velocity 0.02 m/s",
    ):
        check_motion(GEOMETRY, path, max_leg_velocity=0.02)
    with pytest.raises(InputError, match=r"t=0.000 s: leg \d acceleration .* beyond max_leg_acceleration"):
        check_motion(GEOMETRY, path, max_leg_acceleration=0.01)
    with pytest.raises(
        InputError, match=r"t=\d+\.\d{3} s: x velocity 0.03\d* m/s beyond max_velocity 0.03 m/s"
    ):
        check_motion(GEOMETRY, path, max_velocity=[0.03, 1, 1, 1, 1, 1])
    with pytest.raises(InputError, match=r"theta acceleration .* rad/s²"):
        check_motion(GEOMETRY, path, max_acceleration=[1, 1, 1, 1, 1, 0.1])
    too_far = paper_trajectory(limits=(0, 0, 0.5, 0, 0, 0))
    with pytest.raises(InputError, match=r"t=\d+\.\d{3} s: leg \d leg_length_"):
        check_motion(GEOMETRY, too_far)


def test_check_motion_catches_a_jump_between_setpoints():
    # a move with absurd limits jumps 50 mm in one 5 ms period
    jump = point_to_point(np.zeros(6), [0.05, 0, 0, 0, 0, 0], [100.0] * 6, [1e5] * 6)
    with pytest.raises(InputError, match="velocity"):
        check_motion(GEOMETRY, jump)


def test_check_motion_passes_a_move_planned_at_the_leg_limits():
    move = point_to_point(np.zeros(6), [0.05, 0, 0, 0, 0, 0], [0.03] * 6, [0.1] * 6)
    check_motion(GEOMETRY, move, max_leg_velocity=0.05, max_leg_acceleration=0.2)


def _refusal(check) -> str | None:
    try:
        check()
    except InputError as exc:
        return str(exc)
    return None


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=6, max_size=6),
    st.floats(0.01, 0.2),
    st.floats(0.05, 2.0),
    st.integers(1, 300),
)
def test_the_check_in_steps_refuses_what_the_whole_check_refuses(goal, leg_speed, leg_acceleration, chunk):
    """motion_checks in steps of any size (the control process re-checks a move a few
    setpoints a cycle) names the same first limit as check_motion at once."""
    there = np.array(goal) * [0.3, 0.3, 0.3, 0.3, 0.3, 0.5]
    move = concatenate(
        point_to_point(np.zeros(6), there, [0.1] * 6, [0.5] * 6), point_to_point(there, np.zeros(6))
    )
    limits = {"max_leg_velocity": leg_speed, "max_leg_acceleration": leg_acceleration}
    whole = _refusal(lambda: check_motion(GEOMETRY, move, **limits))

    def in_steps():
        for _ in motion_checks(Reachability(GEOMETRY), move, chunk=chunk, **limits):
            pass

    assert _refusal(in_steps) == whole


def _height_over_reach(excess: float) -> float:
    """The z (m) at which the longest leg of the paper rig is `excess` m beyond leg_length_max."""
    horizontal = np.linalg.norm((GEOMETRY.platform_joints - GEOMETRY.base_joints)[:, :2], axis=1)
    return math.sqrt((GEOMETRY.leg_length_max + excess) ** 2 - np.min(horizontal) ** 2) - GEOMETRY.home_height


def test_a_refused_move_says_first_how_far_its_target_is_out():
    move = point_to_point(np.zeros(6), [0, 0, _height_over_reach(0.048), 0, 0, 0])
    with pytest.raises(InputError) as refused:
        check_motion(GEOMETRY, move)
    message = str(refused.value)
    assert re.match(
        rf"move: the target at t={move.duration:.3f} s \(x +\+0\.0000 mm .*\) is out of reach: "
        r"leg \d leg_length_max: [\d.]+ m is 48\.000 mm beyond 1\.350000 m \(and 5 more\); "
        r"the motion leaves the workspace first at t=\d+\.\d{3} s: leg \d leg_length_max: [\d.]+ m is 0\.\d{3} mm beyond",
        message,
    ), message
    assert "\n" not in message


def test_a_refused_sequence_names_the_first_target_out_of_reach():
    reachable_goal = np.array([0.02, 0, 0, 0, 0, 0])
    far = np.array([0, 0, _height_over_reach(0.010), 0, 0, 0])
    path = concatenate(
        point_to_point(np.zeros(6), reachable_goal),
        hold(reachable_goal, 0.5),
        point_to_point(reachable_goal, far),
        hold(far, 0.5),
    )
    with pytest.raises(
        InputError, match=r"the target at t=(\d+\.\d{3}) s .* is 10\.000 mm beyond"
    ) as refused:
        check_motion(GEOMETRY, path)
    target_time = float(re.search(r"target at t=(\d+\.\d{3}) s", str(refused.value)).group(1))
    assert target_time == pytest.approx(
        path.duration - 0.5, abs=1e-3
    )  # the third piece's end, not the last hold's


def test_a_path_that_leaves_between_reachable_targets_names_only_the_sample():
    # the paper's triangle wave to z 0.5 m and back ends at home, which is reachable
    too_far = paper_trajectory(limits=(0, 0, 0.5, 0, 0, 0))  # ends at home: reachable
    with pytest.raises(InputError) as refused:
        check_motion(GEOMETRY, too_far)
    assert "target" not in str(refused.value) and re.match(
        r"paper trajectory: t=\d+\.\d{3} s: leg \d", str(refused.value)
    )


def test_waypoint_targets_are_the_waypoints():
    times, poses = Waypoints([1.0, 2.0, 4.0], [[0] * 6, [0.01] + [0] * 5, [0.02] + [0] * 5]).targets()
    np.testing.assert_allclose(times, [0, 1, 3])
    np.testing.assert_allclose(poses[:, 0], [0, 0.01, 0.02])
