"""Every point the closed loop sends meets the limits the planned motion was checked against
(check_motion): the vision correction cannot take a leg past its stroke, a joint past its
cone, the platform nearer a singularity or a marker out of a camera's view, nor a leg faster
or harder than its speed and acceleration limits (issue 25). Pure: no bus, no frames."""

from __future__ import annotations

import numpy as np
import pytest

from host.geometry import load_geometry
from host.kinematics import condition_number
from host.loop.closed_loop import ClosedLoop, LoopSettings
from host.loop.correction import CorrectorSettings, apply_correction
from host.loop.link import CONTROL_PERIOD
from host.packaged import paper_cameras, paper_rig
from host.reach import limits
from host.trajectory import check_motion, hold, point_to_point
from host.vision.cameras import load_cameras
from host.workspace import WorkspaceLimits, cone_angles
from stewart_common.errors import InputError, JobError

NOMINAL = load_geometry(paper_rig())
CAMERAS = load_cameras(paper_cameras())
CORRECTED = "corrected by vision by"


def corrected_loop(correction, workspace=WorkspaceLimits(), cameras=None) -> ClosedLoop:
    """A loop whose correction has learnt `correction` (6,) and fully applied it."""
    settings = LoopSettings(
        corrector=CorrectorSettings(gain=1.0, model="constant"),
        max_correction=(0.05, 0.05),
        workspace=workspace,
    )
    loop = ClosedLoop(None, NOMINAL, None, settings=settings, cameras=cameras)
    home = np.zeros(6)
    assert loop.corrector.update(home, apply_correction(home, -np.asarray(correction, float)))
    for _ in range(600):  # 3 s: at the rate limits the correction is all applied
        loop.corrector.command(home, CONTROL_PERIOD)
    np.testing.assert_allclose(loop.corrector.applied, correction, atol=1e-9)
    return loop


def test_a_correction_that_takes_a_leg_past_its_stroke_is_refused():
    top = limits(NOMINAL, "z", np.zeros(6)).high
    desired = np.array([0, 0, top - 0.001, 0, 0, 0])
    loop = corrected_loop([0, 0, 0.003, 0, 0, 0])
    with pytest.raises(
        JobError, match=rf"setpoint refused: leg \d extension .* outside .*{CORRECTED} 3.000 mm"
    ):
        loop.setpoints_for(desired, np.zeros(6))
    corrected_loop([0, 0, -0.003, 0, 0, 0]).setpoints_for(desired, np.zeros(6))  # away from it: sent


def test_a_correction_that_takes_a_joint_past_its_cone_is_refused():
    cone = float(cone_angles(NOMINAL, np.zeros((1, 6)))[0].max()) + 0.0005
    loop = corrected_loop([0.005, 0, 0, 0, 0, 0], WorkspaceLimits(base_cone=cone))
    with pytest.raises(JobError, match=rf"setpoint refused: leg \d base_cone: .*{CORRECTED} 5.000 mm"):
        loop.setpoints_for(np.zeros(6), np.zeros(6))


def test_a_correction_that_takes_the_platform_nearer_a_singularity_is_refused():
    tilt = np.array([0, 0, 0, 0.01, 0, 0])
    desired = np.zeros(6)
    worse = max((tilt, -tilt), key=lambda c: condition_number(NOMINAL, apply_correction(desired, c)))
    bound = condition_number(NOMINAL, desired) * 1.000001
    assert condition_number(NOMINAL, apply_correction(desired, worse)) > bound
    loop = corrected_loop(worse, WorkspaceLimits(max_condition=bound))
    with pytest.raises(
        JobError, match=rf"setpoint refused: condition number .* {CORRECTED} 0.000 mm / 10.000 mrad"
    ):
        loop.setpoints_for(desired, np.zeros(6))


def test_a_correction_that_takes_a_marker_out_of_view_is_refused_and_so_is_a_plan():
    edge = limits(NOMINAL, "x", np.zeros(6), cameras=CAMERAS).low  # where a marker leaves an image
    desired = np.array([edge + 0.002, 0, 0, 0, 0, 0])
    loop = corrected_loop([-0.005, 0, 0, 0, 0, 0], cameras=CAMERAS)
    with pytest.raises(JobError, match=rf"setpoint refused: marker \d in camera \w+: .*{CORRECTED} 5.000 mm"):
        loop.setpoints_for(desired, np.zeros(6))
    check_motion(NOMINAL, hold(desired, 0.1), cameras=CAMERAS)  # the plan itself is in view
    beyond = point_to_point(np.zeros(6), [edge - 0.002, 0, 0, 0, 0, 0])
    with pytest.raises(
        InputError,
        match=r"move: .* out of reach: .*leaves the workspace first at t=\d+\.\d+ s: marker \d in camera \w+: ",
    ):
        check_motion(NOMINAL, beyond, cameras=CAMERAS)


def test_legs_faster_or_harder_than_their_limits_are_refused():
    loop = ClosedLoop(None, NOMINAL, None, settings=LoopSettings(closed_loop=False))
    loop.setpoints_for(np.zeros(6), np.zeros(6))
    with pytest.raises(JobError, match=r"setpoint refused: leg \d speed 0.1\d+ m/s beyond 0.15 m/s$"):
        loop.setpoints_for(np.array([0, 0, 0.001, 0, 0, 0]), np.zeros(6))  # 0.8 mm in 5 ms
    loop.setpoints_for(np.zeros(6), np.zeros(6))
    with pytest.raises(
        JobError, match=r"setpoint refused: leg \d acceleration \d+\.?\d* m/s² beyond 1 m/s²$"
    ):
        loop.setpoints_for(np.array([0, 0, 0.0001, 0, 0, 0]), np.zeros(6))  # from rest to 16 mm/s
    loop.forget_setpoints()  # after a stop: the next point is checked against the stroke only
    loop.setpoints_for(np.array([0, 0, 0.001, 0, 0, 0]), np.zeros(6))


def test_a_motion_planned_near_the_leg_limits_is_sent_in_open_loop():
    """The same sampling as check_motion's: what it passes, the loop sends (here legs at 0.149
    m/s and 0.97 m/s² of 0.15 and 1)."""
    move = point_to_point(np.zeros(6), [0, 0, 0.05, 0, 0, 0], np.full(6, 0.17), np.full(6, 1.1))
    check_motion(NOMINAL, move)
    loop = ClosedLoop(None, NOMINAL, None, settings=LoopSettings(closed_loop=False))
    times = np.arange(int(move.duration / CONTROL_PERIOD) + 2) * CONTROL_PERIOD
    speeds = []
    for pose, velocity in zip(move.sample_many(times), move.velocity_many(times)):
        loop.setpoints_for(pose, velocity)
        speeds.append(np.abs(loop._previous_speed).max() if loop._previous_speed is not None else 0.0)
    assert max(speeds) > 0.99 * 0.15
