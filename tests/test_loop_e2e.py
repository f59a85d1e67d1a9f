"""The closed loop end to end, in-process and in lockstep: six firmware_sim nodes on a
virtual bus, a rig with 2 mm manufacturing errors, simulated cameras, the real host loop."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.processes import REPO
from host.geometry import load_geometry
from host.loop.closed_loop import ClosedLoop, LoopSettings, VisionLost, correction_warning
from host.loop.correction import pose_error
from host.loop.link import BusFault
from host.packaged import paper_cameras, paper_rig
from host.sim.cameras import SimulatedCameras
from host.sim.experiment import ExperimentSettings, run_experiment
from host.sim.rig import SimulatedRig, perturbed_geometry
from host.sim.world import CameraBehaviour, Truth
from host.telemetry.csvlog import TelemetryCsv, read_telemetry
from host.telemetry.plots import error_series, measured_errors
from host.trajectory import concatenate, hold, lead_in, paper_trajectory, point_to_point
from host.vision.cameras import load_cameras
from host.vision.feed import LockstepVision
from host.vision.meter import PoseMeter
from protocol import NodeState
from stewart_common.errors import JobError

NOMINAL = load_geometry(paper_rig())
CAMERAS = load_cameras(paper_cameras())
TRUE = perturbed_geometry(NOMINAL, seed=3)


@pytest.mark.slow
def test_closed_loop_error_below_a_tenth_of_open_loop(tmp_path):
    settings = ExperimentSettings(duration=8.0, preroll=0.5, plots=False)
    result = run_experiment(NOMINAL, Truth(TRUE, CAMERAS), CAMERAS, tmp_path, seed=3, settings=settings)
    table = result.table
    assert np.all(table.closed_errors < 0.1 * table.open_errors), table.to_json()
    assert table.closed_translation_3d < 0.1e-3  # m: the goal is 0.1 mm per axis
    assert (tmp_path / "open_loop.csv").stat().st_size > 0 and (tmp_path / "summary.json").exists()
    assert (tmp_path / "can.log").read_text().count("\n") > 10 * 800  # 13+ frames per cycle, both runs
    # the error plot's legend means are Table 1's (the settling hold left out of both)
    for label, table_errors in (("open_loop", table.open_errors), ("closed_loop", table.closed_errors)):
        _, series, _ = error_series(tmp_path / f"{label}.csv", since=settings.preroll)
        np.testing.assert_allclose(series.mean(axis=0), table_errors, rtol=1e-6)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["wall_time_s"] == result.wall_time  # what `stewart-host sim` prints


@pytest.mark.slow
def test_a_symmetric_marker_layout_closes_the_loop_as_well(tmp_path):
    """Three markers 120 degrees apart, named from the prior pose all along the trajectory."""
    symmetric = load_geometry(REPO / "examples" / "symmetric-rig.yaml")
    settings = ExperimentSettings(duration=8.0, preroll=0.5, plots=False)
    result = run_experiment(
        symmetric,
        Truth(perturbed_geometry(symmetric, seed=3), CAMERAS),
        CAMERAS,
        tmp_path,
        seed=3,
        settings=settings,
    )
    assert result.vision_failures["closed_loop"] == 0 and result.table.closed_translation_3d < 0.1e-3


class Blinded:
    """A camera source that shows nothing (a covered lens) while `dark` is set."""

    def __init__(self, source):
        self.source, self.dark = source, False

    def poll(self, now):
        frames = self.source.poll(now)
        if self.dark:
            return [
                type(frame)(frame.timestamp, np.zeros_like(frame.left), np.zeros_like(frame.right))
                for frame in frames
            ]
        return frames

    def close(self):
        self.source.close()


@pytest.fixture
def rig():
    with SimulatedRig(TRUE, seed=1) as rig:
        manager = rig.link()
        manager.bring_up()
        manager.enable()
        source = Blinded(SimulatedCameras(TRUE, CAMERAS, rig.true_extensions, manager.clock.now, seed=1))
        rig.manager, rig.source = manager, source
        yield rig
        manager.close()


def make_loop(rig, **settings):
    vision = LockstepVision(rig.source, PoseMeter(NOMINAL, CAMERAS), every=4, clock=rig.manager.clock.now)
    return ClosedLoop(rig.manager, NOMINAL, vision, truth=rig.true_pose, settings=LoopSettings(**settings))


def stopped(rig) -> bool:
    """Every leg at a standstill in a non-moving state."""
    states = {node.state for node in rig.firmware.nodes.values()}
    before = rig.true_extensions()
    rig.manager.idle_cycle()
    moved = max(abs(a - b) for a, b in zip(before, rig.true_extensions()))
    return states <= {NodeState.DISABLED, NodeState.FAULT, NodeState.STOPPING} and moved < 1e-6


def test_vision_dropout_holds_the_correction_then_stops(rig):
    loop = make_loop(rig, vision_timeout=0.3)
    loop.run(hold(np.zeros(6), 0.5))
    learned = loop.corrector.correction.copy()
    rig.source.dark = True
    loop.run(
        hold(np.zeros(6), 0.15)
    )  # with the lead, 0.25 s: shorter than the timeout, keeps going on the last correction
    np.testing.assert_array_equal(loop.corrector.correction, learned)
    with pytest.raises(VisionLost, match="no valid vision measurement"):
        loop.run(hold(np.zeros(6), 1.0))
    for _ in range(100):
        if stopped(rig):
            break
    assert stopped(rig)


class OtherClock(Blinded):
    """A camera source whose timestamps are on another clock, 100 s ahead."""

    def poll(self, now):
        return [
            type(frame)(frame.timestamp + 100.0, frame.left, frame.right) for frame in self.source.poll(now)
        ]


def test_measurements_the_loop_cannot_use_are_named_when_vision_times_out(rig):
    rig.source = OtherClock(rig.source)
    with pytest.raises(
        VisionLost, match=r"measurement\(s\) not used: exposed at bus time 10\d\.\d+ s, outside"
    ):
        make_loop(rig, vision_timeout=0.3).run(hold(np.zeros(6), 1.0))


def test_a_run_that_ends_before_the_correction_has_caught_up_says_so(rig):
    loop = make_loop(rig)
    result = loop.run(hold(np.zeros(6), 0.3))
    assert result.correction.converging and not result.correction.limited
    warning = correction_warning(loop, result)
    assert warning.startswith("the correction was still converging at the end: ") and "run --hold" in warning
    assert correction_warning(loop, loop.run(hold(np.zeros(6), 2.0))) == ""  # caught up


def test_node_fault_mid_run_stops_every_leg(rig):
    loop = make_loop(rig)
    trajectory = concatenate(hold(np.zeros(6), 0.2), paper_trajectory(8.0))
    cycles = {"n": 0}
    original = rig.manager.cycle

    def cycle_then_fault(at=None):
        cycles["n"] += 1
        if cycles["n"] == 200:  # 1 s into the move, at speed
            rig.firmware.nodes[4].inject_encoder_fault()
        return original(at)

    rig.manager.cycle = cycle_then_fault
    with pytest.raises(BusFault, match="node 4: fault ENCODER"):
        loop.run(trajectory)
    rig.manager.cycle = original
    for _ in range(100):
        if stopped(rig):
            break
    assert stopped(rig)
    assert rig.firmware.nodes[4].state == NodeState.FAULT


def test_telemetry_has_the_fine_following_error_and_each_measurement_s_exposure(rig, tmp_path):
    """The following error is the setpoint in effect at the SYNC a STATUS answered minus its
    1 um position (in lockstep: the row before's commanded extension minus this row's
    reported one), not STATUS's own 10 um field; measured_t_s is when the images were exposed."""
    path = tmp_path / "telemetry.csv"
    with TelemetryCsv(path, has_truth=True) as telemetry:
        loop = make_loop(rig)
        loop.telemetry = telemetry
        loop.run(
            concatenate(hold(np.zeros(6), 0.2), point_to_point(np.zeros(6), [0.01, 0, 0.005, 0, 0, 0.01]))
        )
    data = read_telemetry(path)
    following, expected = data["following_error_s"][1:], data["commanded_s"][:-1] - data["reported_s"][1:]
    moving = np.abs(np.diff(data["commanded_s"], axis=0)).max(axis=1) > 1e-7
    np.testing.assert_allclose(following, expected, atol=1e-12)
    assert np.abs(following[moving]).max() > 10e-6  # a leg at speed lags its setpoint
    assert np.abs(following).max() < 1e-3
    fine = np.abs(following[np.isfinite(following)])
    assert np.any((fine > 0.5e-6) & (fine < 9.5e-6))  # finer than STATUS's 10 um steps
    measured = np.isfinite(data["measured_x_m"])
    assert np.array_equal(measured, np.isfinite(data["measured_t_s"])) and measured.sum() > 20
    age = data["t_s"][measured] - data["measured_t_s"][measured]
    assert np.all((age >= 0) & (age < 0.1))


class StatusRecorder:
    """A status line that records the pose error it is shown for each closed-loop update."""

    def __init__(self):
        self.closed, self.errors = False, []
        self.stream = self

    def write(self, text: str) -> None:  # run_experiment announces each run on the stream
        self.closed = self.closed or text.startswith("closed loop")

    def due(self) -> bool:
        return True

    def update(self, states, translation_error, rotation_error, counts, t, force=False, note="") -> None:
        if self.closed:
            self.errors.append(translation_error)

    def finish(self) -> None:
        pass


@pytest.mark.slow
def test_the_status_line_error_is_against_the_pose_desired_at_the_exposure(tmp_path):
    """With 80 ms of camera latency on a 53 mm/s trajectory, a measurement set against the pose
    desired now would show about 4 mm of error the platform does not have."""
    status = StatusRecorder()
    settings = ExperimentSettings(duration=8.0, preroll=0.5, plots=False)
    truth = Truth(TRUE, CAMERAS, CameraBehaviour(latency=0.08))
    result = run_experiment(NOMINAL, truth, CAMERAS, tmp_path, seed=3, settings=settings, status_line=status)
    shown = np.array([e for e in status.errors if np.isfinite(e)])
    true_3d = np.linalg.norm(result.true_errors["closed_loop"][:, :3], axis=1)
    assert len(shown) > 500 and np.median(shown) < 0.5e-3, (np.median(shown), np.median(true_3d))
    assert np.median(true_3d) < 0.2e-3
    # the tracking plot's measured - desired too (issue 25): at the exposure, not at the row
    when, _, errors = measured_errors(read_telemetry(tmp_path / "closed_loop.csv"))
    plotted = np.linalg.norm(errors[when > settings.preroll, :3], axis=1)
    assert len(plotted) > 350 and np.median(plotted) < 0.5e-3, np.median(plotted)  # 8 s at 50 Hz


class FaultingStatus(StatusRecorder):
    """A status line that raises a fault after `after` closed-loop updates."""

    def __init__(self, after: int):
        super().__init__()
        self.after = after

    def update(self, *args, **kwargs) -> None:
        super().update(*args, **kwargs)
        if len(self.errors) > self.after:
            raise JobError("node 3: OVERCURRENT")


@pytest.mark.slow
def test_a_fault_still_writes_the_summary_with_what_was_measured(tmp_path):
    settings = ExperimentSettings(duration=8.0, preroll=0.5, plots=False)
    with pytest.raises(JobError, match="OVERCURRENT"):
        run_experiment(
            NOMINAL,
            Truth(TRUE, CAMERAS),
            CAMERAS,
            tmp_path,
            seed=3,
            settings=settings,
            status_line=FaultingStatus(after=200),
        )
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["ended"] == "node 3: OVERCURRENT"
    assert summary["samples"]["open_loop"] > 1000 and 0 < summary["samples"]["closed_loop"] < 1000
    assert summary["open_loop"]["x"] > 0 and summary["closed_loop"]["x"] > 0
    assert summary["vision_measurements"]["closed_loop"] > 0


#: Issue 25's pose and its rig with 5 mm errors: it needs 17.6 mm / 29.9 mrad there.
ISSUE_POSE = np.array([0.06, -0.04, 0.02, *np.radians([2.0, -3.0, 4.0])])
FIVE_MM = perturbed_geometry(NOMINAL, seed=4, error=0.005, normal=True)


def to_the_issue_pose(planning=NOMINAL, **settings):
    """From home to ISSUE_POSE and a 4 s hold on the 5 mm rig, planned with `planning`:
    (loop, result, the last TRUE error target ⊖ true pose (6,)); the loop's error is raised."""
    with SimulatedRig(FIVE_MM, seed=1) as rig:
        manager = rig.link()
        manager.bring_up()
        manager.enable()
        source = SimulatedCameras(FIVE_MM, CAMERAS, rig.true_extensions, manager.clock.now, seed=1)
        vision = LockstepVision(source, PoseMeter(planning, CAMERAS), every=4, clock=manager.clock.now)
        loop = ClosedLoop(manager, planning, vision, truth=rig.true_pose, settings=LoopSettings(**settings))
        try:
            result = loop.run(lead_in(np.zeros(6), hold(ISSUE_POSE, 4.0)))
        finally:
            manager.close()
    return loop, result, pose_error(ISSUE_POSE, ISSUE_POSE - result.true_errors[-1])


@pytest.mark.slow
def test_a_rig_with_5_mm_errors_gets_there_within_the_default_limits():
    loop, result, error = to_the_issue_pose()
    assert np.linalg.norm(error[:3]) < 0.3e-3 and np.linalg.norm(error[3:]) < 0.5e-3, error
    assert not result.correction.limited and correction_warning(loop, result) == ""


@pytest.mark.slow
def test_a_rig_further_off_than_its_file_says_ends_short_and_says_why():
    """The geometry claims ±1 mm: the correction stops at what that allows, 16 mm / 20 mrad."""
    loop, result, error = to_the_issue_pose(NOMINAL.with_changes(tolerance=0.001))
    state = result.correction
    assert state.limited_translation and state.limited_rotation
    np.testing.assert_allclose(state.residual, error, atol=0.2e-3)  # what it says is left is left
    warning = correction_warning(loop, result)
    assert (
        "the correction ended LIMITED, translation to 16" in warning
        and "the rig's tolerance ±1 mm" in warning
    )
    assert "calibrate the rig (stewart-calib geometry or bundle), or set --max-correction" in warning
    assert result.limited_time[1] > 4.0


@pytest.mark.slow
def test_a_rig_beyond_every_limit_rejects_its_measurements_and_the_stop_says_so():
    """2 mm / 2 mrad of limit plus the outlier gate (15 mm, 20 mrad): the rig's 29 mrad at home is
    refused from the first measurement on, and the vision timeout says why, not 'camera silent'."""
    with pytest.raises(
        VisionLost,
        match=r"measurement\(s\) rejected as outliers, the last 17.\d mm / 29.\d mrad from no correction",
    ):
        to_the_issue_pose(max_correction=(0.002, 0.002))


@pytest.mark.slow
def test_without_a_run_directory_nothing_is_written_and_the_result_is_the_same(tmp_path, monkeypatch):
    """A study's sample (run_directory None) measures what a run into a directory measures."""
    settings = ExperimentSettings(duration=8.0, preroll=0.5, plots=False)
    written = run_experiment(NOMINAL, Truth(TRUE, CAMERAS), CAMERAS, tmp_path, seed=5, settings=settings)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    silent = run_experiment(NOMINAL, Truth(TRUE, CAMERAS), CAMERAS, None, seed=5, settings=settings)
    assert silent.run_directory is None and list(elsewhere.iterdir()) == []
    assert silent.table.to_json() == written.table.to_json()
    assert silent.measurements == written.measurements
