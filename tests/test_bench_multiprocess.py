"""The multi-process bench as a user runs it (docs/closed-loop.md, "A bench"): a
python-can-remote server on 127.0.0.1, firmware_sim and `stewart-host run`, each its own
process (harness/bench.py starts them and stops every one of them, also on a failure), the
nodes' logic in firmware_sim's Python engine and in its C one (--engine c), with one verdict.

Outcomes only: every timing goal (how fast the host exits, how far a leg strays during a
freeze) is measured by `python -m benchmarks realtime` and `reliability`, never asserted here.
Robust on a loaded 2-core machine: generous timeouts; the relay server runs with real-time
scheduling where the system allows it, below the host's and firmware_sim's own, so that other
jobs cannot hold up the stand-in for the CAN bus, which a real bus never is;
what a plain server does under load is the realtime benchmark's row a. The stray device, the
killed firmware and the runs back to back run in lockstep, where nothing depends on the
machine's load. A real-time
run can still lose its setpoint lead to the host's own stalls on a loaded machine (the
realtime benchmark's row b measures them): a real-time run that stops with such a reason is
run again on a fresh bench, twice at most; every attempt's reason is in the failure, and each
retry is a RealTimeRetry warning in pytest's summary even when a later attempt passes, so a
shrinking margin shows before all three attempts fail.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
import warnings
from types import SimpleNamespace

import pytest

from harness.bench import Bench
from harness.runlog import CanLog
from host.kinematics import POSE_AXES
from host.telemetry.csvlog import read_telemetry

POSE = "0.05,0,0,0,0,0"
RUN_TIMEOUT = 90.0  # s of wall time for a short run, however loaded the machine


#: How a real-time run ends when the machine, not the code under test, held it up.
LOAD_SYMPTOMS = (
    "SETPOINT_TIMEOUT",
    "no status for",
    "no STATUS from any node",
    "no valid vision measurement",
    "no heartbeat for",
)
ATTEMPTS = 3


class RealTimeRetry(UserWarning):
    """A real-time run stopped for a load symptom and was run again."""


@pytest.fixture
def bench(tmp_path):
    with Bench(tmp_path / "bench") as bench:
        bench.start_bus()
        yield bench


def real_time(tmp_path, body):
    """`body(bench)` -> (run, extra) on a fresh bench until the run succeeds or stops for a
    reason that is not a load symptom, ATTEMPTS times at most; the last (run, extra) and the
    reasons of the attempts before it."""
    reasons = []
    for attempt in range(ATTEMPTS):
        with Bench(tmp_path / f"attempt{attempt}") as bench:
            bench.start_bus()
            run, extra = body(bench)
        if run.status == 0 or not any(symptom in run.last_line for symptom in LOAD_SYMPTOMS):
            return run, extra, reasons
        reasons.append(run.last_line)
        warnings.warn(f"attempt {attempt + 1} of {ATTEMPTS}: {run.last_line}", RealTimeRetry, stacklevel=2)
    return run, extra, reasons


def test_a_real_time_retry_warns_with_the_reason_even_when_a_later_attempt_passes(tmp_path, monkeypatch):
    class NoBench:  # the retry rule alone: no processes
        def __init__(self, directory):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def start_bus(self):
            pass

    stopped = SimpleNamespace(status=1, last_line="stewart-host run: error: node 3: SETPOINT_TIMEOUT")
    outcomes = iter([(stopped, None), (SimpleNamespace(status=0, last_line=""), None)])
    monkeypatch.setattr(sys.modules[__name__], "Bench", NoBench)
    with pytest.warns(RealTimeRetry, match="attempt 1 of 3: .*node 3: SETPOINT_TIMEOUT"):
        run, _, reasons = real_time(tmp_path, lambda bench: next(outcomes))
    assert run.status == 0 and reasons == [stopped.last_line]


def logs_complete(run) -> dict:
    """The run directory's summary (parsed), its CAN log and telemetry read back."""
    assert run.run_directory is not None, run.stderr
    summary = json.loads((run.run_directory / "summary.json").read_text())
    log = CanLog(run.run_directory / "can.log")
    telemetry = read_telemetry(run.run_directory / "telemetry.csv")
    assert len(log) > 100 and len(log.sync_times()) > 10
    assert len(telemetry["t_s"]) > 10
    return summary


@pytest.mark.slow
@pytest.mark.realtime
def test_the_readme_recipe_succeeds(tmp_path, engine):
    def recipe(bench):
        bench.start_firmware("--engine", engine)
        return bench.finish_host(bench.start_host("--pose", POSE, "--hold", "1"), timeout=RUN_TIMEOUT), None

    run, _, reasons = real_time(tmp_path, recipe)
    assert run.status == 0, (reasons, run.stderr)
    assert "Traceback" not in run.stderr
    summary = logs_complete(run)
    assert summary["faults"] == []
    assert summary["pose_desired"]["x"] == pytest.approx(0.05)
    assert abs(summary["pose_measured"]["x"] - 0.05) < 1e-3


@pytest.mark.slow
def test_a_killed_lockstep_firmware_ends_the_run_with_a_reason_and_complete_logs(bench, engine):
    firmware = bench.start_firmware("--engine", engine, lockstep=True)
    host = bench.start_host("--pose", POSE, "--hold", "20", lockstep=True)
    assert bench.wait_for_text(host, "moving from", RUN_TIMEOUT) is not None, host.stderr_text()
    time.sleep(0.5)
    assert host.alive(), host.stderr_text()
    firmware.send(signal.SIGKILL)
    run = bench.finish_host(host, timeout=30.0)  # the 3 s goal is the reliability benchmark's row g
    assert run.status == 1, run.stderr
    assert "Traceback" not in run.stderr
    assert run.last_line.startswith("stewart-host run: error: ") and "node" in run.last_line
    summary = logs_complete(run)
    assert any(run.last_line.split("error: ", 1)[1] in fault for fault in summary["faults"])


#: Issue 25's poses (m, rad): open and closed loop alternating, each move from where the run
#: before left the platform (rotated, and corrected after a closed-loop run).
POSE_A = f"0.06,-0.04,0.02,{math.radians(2)},{math.radians(-3)},{math.radians(4)}"
POSE_B = f"-0.05,0.03,-0.01,{math.radians(-3)},{math.radians(2)},{math.radians(-5)}"
BACK_TO_BACK = [(POSE_A, "open"), (POSE_A, "closed"), (POSE_B, "open"), (POSE_B, "closed")] * 2


@pytest.mark.slow
def test_lockstep_runs_back_to_back_on_one_firmware_process_never_fault(bench, engine):
    """Every run's lockstep clock starts again at 0 while the nodes' clocks run on: each new
    host is a new time base, which a node must follow from its first SYNC (the third run used
    to end in SETPOINT_TIMEOUT, every setpoint refused as late). Nothing a run leaves behind
    may trip the next."""
    bench.start_firmware("--engine", engine, lockstep=True)
    # the C node's clock is the Python one's, frame for frame (test_firmware_differential):
    # on it one cycle of four, whose third run used to fault, shows the fix holds there too
    for k, (pose, loop) in enumerate(BACK_TO_BACK if engine == "python" else BACK_TO_BACK[:4]):
        extra = ("--open-loop",) if loop == "open" else ()
        run = bench.finish_host(
            bench.start_host("--pose", pose, "--hold", "4", "--json", *extra, lockstep=True),
            timeout=RUN_TIMEOUT,
        )
        assert run.status == 0, f"run {k} ({loop} loop): {run.last_line}"
        result = json.loads(run.stdout)
        assert result["faults"] == [] and logs_complete(run)["faults"] == []
        error = [result["pose_measured"][axis] - result["pose_desired"][axis] for axis in POSE_AXES]
        if loop == "closed":  # the correction, learnt afresh each run, still brings it there
            assert math.hypot(*error[:3]) < 1e-3 and math.hypot(*error[3:]) < 2e-3, (k, error)


@pytest.mark.slow
def test_a_stray_device_at_1000_frames_per_second_does_not_keep_the_rig_from_running(bench, engine):
    """Frames that fail their checks only ever count. The stray sends only such frames
    (harness.stray --refusable leaves out the 1 in ~4000 whose CRC matches by chance, which a
    node then obeys 1 time in 5: the reliability benchmark's row h measures those)."""
    bench.start_firmware("--engine", engine, lockstep=True)
    stray = bench.start_stray(1000, seed=1, refusable=True)
    run = bench.finish_host(
        bench.start_host("--pose", POSE, "--hold", "1", lockstep=True), timeout=RUN_TIMEOUT
    )
    stray.stop()
    assert run.status == 0, run.stderr
    logs_complete(run)
    diagnostics = CanLog(run.run_directory / "can.log").diagnostics()
    assert all(d.refused_total > 0 for d in diagnostics.values()), diagnostics
    assert json.loads(stray.summary.read_text())["sent"] > 1000


@pytest.mark.slow
@pytest.mark.realtime
def test_the_host_frozen_for_50_ms_mid_run_does_not_stop_it(tmp_path, engine):
    def frozen(bench):
        bench.start_firmware("--engine", engine)
        host = bench.start_host("--pose", POSE, "--hold", "2")
        seen = bench.wait_for_text(host, "moving from", RUN_TIMEOUT)
        assert seen is not None, host.stderr_text()
        freeze = bench.freeze(host, after=1.0, duration=0.050, start=seen)  # in the move to the pose
        run = bench.finish_host(host, timeout=RUN_TIMEOUT)
        freeze.done.wait(5.0)
        return run, freeze

    run, freeze, reasons = real_time(tmp_path, frozen)
    assert run.status == 0, (reasons, run.stderr)
    assert freeze.stopped_at is not None and freeze.continued_at is not None
    assert logs_complete(run)["faults"] == []
