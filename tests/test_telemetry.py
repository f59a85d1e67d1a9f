"""Run telemetry: directory, CSV, CAN log, summary, plots and status line."""

import io
import json
import math
import signal
import threading
import time

import can
import cantools.logreader
import numpy as np
import pytest

from host.telemetry.canlog import open_can_log
from host.telemetry.csvlog import TelemetryCsv, read_telemetry, telemetry_columns
from host.telemetry.plots import measured_errors, plot_error_comparison, plot_pose_tracking
from host.telemetry.rundir import make_run_directory
from host.telemetry.status import StatusLine, format_status
from host.telemetry.summary import write_summary
from host.trajectory import paper_trajectory
from stewart_common.errors import InputError

STATES = ["OP"] * 6


def synthetic_run(path, bias, noise, has_truth=True, duration=4.0, rate=200.0, vision_every=6):
    """A run whose true pose is desired + bias (+ a slow wobble), measured every few rows."""
    rng = np.random.default_rng(7)
    trajectory = paper_trajectory(duration=duration, blend=0.4)
    times = np.arange(int(duration * rate) + 1) / rate
    desired = trajectory.sample_many(times)
    with TelemetryCsv(path, has_truth=has_truth) as log:
        for k, t in enumerate(times):
            true = desired[k] + bias * (1 + 0.3 * math.sin(t))
            measured = true + rng.normal(size=6) * noise if k % vision_every == 0 else None
            log.write(
                t,
                desired[k],
                measured,
                desired[k] - bias,
                -bias,
                np.full(6, 0.01),
                np.full(6, 0.0099),
                STATES,
                true=true if has_truth else None,
            )
    return desired


def test_run_directories_never_overwrite(tmp_path):
    first = make_run_directory(tmp_path / "runs", "sim run/1")
    second = make_run_directory(tmp_path / "runs", "sim run/1")
    assert first != second and first.is_dir() and second.is_dir()
    assert first.name.endswith("-sim-run-1") and second.name.endswith("-sim-run-1-2")


def test_csv_header_units_and_round_trip(tmp_path):
    path = tmp_path / "telemetry.csv"
    desired = synthetic_run(path, bias=np.full(6, 1e-3), noise=1e-5)
    columns = telemetry_columns(True)
    assert columns[:3] == ["t_s", "desired_x_m", "desired_y_m"]
    assert "true_theta_rad" in columns and "reported_s6_m" in columns and columns[-1] == "state6"
    assert "true_x_m" not in telemetry_columns(False)
    data = read_telemetry(path)
    np.testing.assert_array_equal(data["desired"], desired)  # repr() keeps every bit
    measured_rows = np.all(np.isfinite(data["measured"]), axis=1)
    assert measured_rows.sum() == len(desired[::6]) and not measured_rows[1]
    assert data["state3"][0] == "OP"
    assert data["reported_s"].shape == (len(desired), 6)


def test_csv_flushes_every_second_of_data_and_close_is_idempotent(tmp_path):
    path = tmp_path / "t.csv"
    log = TelemetryCsv(path, has_truth=False)
    pose = np.zeros(6)
    for k in range(250):  # 1.245 s at 200 Hz: at least one flush after the first second
        log.write(k / 200, pose, None, pose, pose, pose, None, STATES)
    on_disk = path.read_text().count("\n")
    assert on_disk >= 201  # header + the first second, without a close
    log.close()
    log.close()
    assert path.read_text().count("\n") == 251
    log.write(2.0, pose, None, pose, pose, pose, None, STATES)
    assert log.dropped == 1 and log.closed


def test_csv_close_from_a_signal_handler_keeps_every_row(tmp_path):
    path = tmp_path / "t.csv"
    log = TelemetryCsv(path, has_truth=False)
    previous = signal.signal(signal.SIGUSR1, lambda *_: log.close())
    try:
        pose = np.zeros(6)
        for k in range(100):
            log.write(k / 200, pose, None, pose, pose, pose, None, STATES)
            if k == 50:
                signal.raise_signal(signal.SIGUSR1)
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert log.closed
    assert log.rows + log.dropped == 100
    assert path.read_text().count("\n") == 1 + log.rows


def test_csv_from_several_threads(tmp_path):
    path = tmp_path / "t.csv"
    pose = np.zeros(6)
    with TelemetryCsv(path, has_truth=False) as log:

        def writer(offset):
            for k in range(200):
                log.write(offset + k / 1000, pose, pose, pose, pose, pose, pose, STATES)

        threads = [threading.Thread(target=writer, args=(i,)) for i in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert len(read_telemetry(path)["t_s"]) == 800


def test_csv_rejects_wrong_lengths(tmp_path):
    with TelemetryCsv(tmp_path / "t.csv", has_truth=False) as log:
        with pytest.raises(ValueError, match="expected 6 values"):
            log.write(0.0, np.zeros(5), None, np.zeros(6), np.zeros(6), np.zeros(6), None, STATES)


@pytest.mark.parametrize("name", ["can.log", "can", "can.blf"])
def test_can_log_through_a_notifier_reads_back(tmp_path, name):
    frames = [
        can.Message(arbitration_id=0x080, data=[1, 0], is_extended_id=False, timestamp=100.0 + i * 0.005)
        for i in range(3)
    ] + [
        can.Message(
            arbitration_id=0x181,
            data=bytes(range(8)),
            is_extended_id=False,
            timestamp=100.02,
            channel="ws://127.0.0.1:5/",
        )
    ]
    log = open_can_log(tmp_path / name)
    with can.Bus(interface="virtual", channel="telemetry-test", receive_own_messages=True) as bus:
        notifier = can.Notifier(bus, [log], timeout=0.02)
        for frame in frames:
            bus.send(frame)
        deadline = threading.Event()
        for _ in range(200):
            if log.frames == len(frames):
                break
            deadline.wait(0.01)
        notifier.stop()
    log.stop()
    log.stop()
    read = list(can.LogReader(str(log.path)))
    assert [m.arbitration_id for m in read] == [0x080, 0x080, 0x080, 0x181]
    assert bytes(read[-1].data) == bytes(range(8))
    assert frames[-1].channel == "ws://127.0.0.1:5/"  # the caller's frame is left alone
    if log.path.suffix == ".log":
        # the parser behind `python -m cantools decode` reads every line
        with log.path.open() as handle:
            parsed = [entry for entry in cantools.logreader.Parser(handle) if entry is not None]
        assert [(e.channel, e.frame_id) for e in parsed] == [("can0", 0x080)] * 3 + [("can0", 0x181)]
        assert parsed[-1].data == bytes(range(8))


def test_can_log_rejects_unknown_format_and_channel(tmp_path):
    with pytest.raises(InputError, match=r"bad\.xyz"):
        open_can_log(tmp_path / "bad.xyz")
    with pytest.raises(InputError, match="channel"):
        open_can_log(tmp_path / "ok.log", channel="vcan 0")


def test_summary_is_atomic_json_with_null_for_nan(tmp_path):
    path = tmp_path / "summary.json"
    write_summary(path, {"error": np.float64(0.5), "pose": np.arange(3.0), "missing": math.nan})
    assert json.loads(path.read_text()) == {"error": 0.5, "pose": [0.0, 1.0, 2.0], "missing": None}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


@pytest.mark.slow
def test_plot_warns_of_a_telemetry_csv_cut_mid_row(tmp_path):
    from harness.processes import run_module

    path = tmp_path / "telemetry.csv"
    synthetic_run(path, bias=np.full(6, 1e-3), noise=2e-5, has_truth=False)
    text = path.read_text()
    lines = text.count("\n")
    path.write_text(text[: text.rindex("\n", 0, len(text) - 1) + 40])  # the last row cut after 40 characters
    result = run_module("host", "plot", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert result.stderr.splitlines()[0] == (
        f"stewart-host plot: warning: {path}: line {lines}: incomplete row left out (the file was cut off?)"
    )
    assert (tmp_path / "tracking.png").exists()


def test_measured_poses_are_set_against_the_pose_desired_at_their_exposure(tmp_path):
    """Issue 25: 80 ms of latency at the paper trajectory's speed is 2.5 mm of apparent error
    against the pose desired at the measurement's row; against the pose desired when its
    images were exposed, a platform exactly on its path shows none."""
    trajectory, latency, path = paper_trajectory(duration=4.0, blend=0.4), 0.08, tmp_path / "t.csv"
    times = np.arange(801) / 200.0
    with TelemetryCsv(path, has_truth=False) as log:
        for k, t in enumerate(times):
            exposed = t - latency if k % 4 == 0 and t >= latency else None
            measured = trajectory.sample(exposed) if exposed is not None else None
            desired = trajectory.sample(t)
            log.write(
                t, desired, measured, desired, np.zeros(6), np.zeros(6), None, STATES, measured_at=exposed
            )
    data = read_telemetry(path)
    when, measured, errors = measured_errors(data)
    assert len(when) == 197 and np.abs(errors).max() < 1e-6  # every 4th row from 0.08 s on
    seen = np.all(np.isfinite(data["measured"]), axis=1)
    assert np.abs(data["measured"][seen] - data["desired"][seen]).max() > 1e-3  # the row's time: latency


@pytest.mark.slow
def test_plots_are_written(tmp_path):
    bias = np.array([3e-3, -1e-3, 1e-3, 1.4e-3, -5e-3, 5e-3])
    synthetic_run(tmp_path / "open.csv", bias=bias, noise=2e-5)
    synthetic_run(tmp_path / "closed.csv", bias=bias * 0.02, noise=2e-5)
    synthetic_run(tmp_path / "rig.csv", bias=bias, noise=2e-5, has_truth=False)
    plot_pose_tracking(tmp_path / "open.csv", tmp_path / "tracking.png")
    plot_pose_tracking(tmp_path / "rig.csv", tmp_path / "rig.png")
    plot_error_comparison(tmp_path / "open.csv", tmp_path / "closed.csv", tmp_path / "errors.png")
    for name in ("tracking.png", "rig.png", "errors.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


class FakeTty(io.StringIO):
    def isatty(self):
        return True


def test_status_line_rewrites_in_place_at_most_five_times_a_second():
    clock = iter(np.arange(0, 2, 0.05))  # 20 updates a second for 2 s
    stream = FakeTty()
    status = StatusLine(stream, clock=lambda: next(clock))
    shown = sum(
        status.update(STATES, 84e-6, 1.2e-4, {"sync": 10 * k, "vision": round(1.5 * k)}, t=0.05 * k)
        for k in range(40)
    )
    status.finish()
    status.finish()
    assert shown == 10
    text = stream.getvalue()
    assert text.count("\r") == 10 and text.endswith("\n") and text.count("\n") == 1
    assert "nodes OP OP OP OP OP OP | error 0.084 mm 0.120 mrad | sync 200 Hz vision 30 Hz" in text


def test_status_line_shows_no_rate_before_there_is_a_period_to_measure_it_over():
    stream = io.StringIO()
    status = StatusLine(stream, clock=iter([0.0, 10.0]).__next__)
    status.update(STATES, 1e-4, 1e-4, {"sync": 0, "vision": 1}, t=0.0)
    status.update(STATES, 1e-4, 1e-4, {"sync": 2000, "vision": 501}, t=10.0)
    first, second = stream.getvalue().splitlines()
    assert "Hz" not in first
    assert second.endswith("sync 200 Hz vision 50 Hz")


def test_status_line_prints_plain_lines_when_not_a_terminal():
    clock = iter(np.arange(0, 12, 0.5))
    stream = io.StringIO()
    status = StatusLine(stream, clock=lambda: next(clock))
    for k in range(24):
        status.update(STATES, math.nan, math.nan, {}, t=0.5 * k)
    status.finish()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in stream.getvalue()  # at 0, 5 and 10 s
    assert lines[0] == "t    0.0 s | nodes OP OP OP OP OP OP | error — mm — mrad"
    assert (
        format_status([1, 2], 1e-3, 2e-3, {"sync": 199.6}, t=3.25)
        == "t    3.2 s | nodes 1 2 | error 1.000 mm 2.000 mrad | sync 200 Hz"
    )


def test_can_log_stop_from_a_signal_handler_keeps_what_was_logged(tmp_path):
    log = open_can_log(tmp_path / "can.log")
    previous = signal.signal(signal.SIGUSR1, lambda *_: log.stop())
    try:
        for k in range(100):
            log.on_message_received(
                can.Message(arbitration_id=0x100 + k, data=[k], is_extended_id=False, timestamp=k * 0.01)
            )
            if k == 60:
                signal.raise_signal(signal.SIGUSR1)
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert [m.arbitration_id for m in can.LogReader(str(log.path))] == [0x100 + k for k in range(61)]


def test_logs_off_the_loop_thread_keep_everything_and_a_stalled_disk_does_not_hold_the_caller(tmp_path):
    """Through the off-thread writer a row or a frame costs the caller a queue put: with the
    file's writes held up (a disk under writeback throttling), the loop's writes return at
    once; after close every row and frame is in the files, in order."""
    from host.telemetry.offthread import LogWriter, OffThreadCanLog, OffThreadTelemetry

    writer = LogWriter()
    csv_file = TelemetryCsv(tmp_path / "t.csv", has_truth=False)
    telemetry = OffThreadTelemetry(csv_file, writer)
    can_log = OffThreadCanLog(open_can_log(tmp_path / "can.log"), writer)
    stalled = threading.Event()
    write_row = csv_file.write_row

    def slow_write_row(row):
        stalled.wait(10.0)  # the disk holds the first write until the loop has written everything
        write_row(row)
        csv_file.write_row = write_row

    csv_file.write_row = slow_write_row
    pose = np.arange(6.0)
    for k in range(200):
        telemetry.write(k / 200, pose, None, pose, pose, pose, None, STATES)
        can_log.on_message_received(
            can.Message(arbitration_id=0x100 + k % 16, data=[k % 256], is_extended_id=False)
        )
        pose[0] += 1.0  # the caller's array changes after each write, as the loop's do
    assert (tmp_path / "t.csv").read_text().count("\n") == 1  # the header only: every row is still queued
    stalled.set()
    telemetry.close()
    can_log.stop()
    rows = read_telemetry(tmp_path / "t.csv")
    assert np.array_equal(rows["desired_x_m"], np.arange(200.0))
    frames = list(can.LogReader(str(tmp_path / "can.log")))
    assert [f.data[0] for f in frames] == [k % 256 for k in range(200)]


def test_a_full_disk_stops_the_logs_with_one_line_and_tells_the_loop(tmp_path, capfd):
    """/dev/full fails every write with ENOSPC, as a full disk does: the writer thread says
    why once (no traceback), drops the rest, and the loop's next row raises LogFailed."""
    from host.telemetry.offthread import LogFailed, LogWriter, OffThreadCanLog, OffThreadTelemetry
    from host.telemetry.rotation import RotatingCanLog, RotatingTelemetry

    (tmp_path / "telemetry-0002.csv").symlink_to("/dev/full")  # the disk is full after part 1
    writer = LogWriter()
    telemetry = OffThreadTelemetry(RotatingTelemetry(tmp_path, part_rows=20), writer)
    can_log = OffThreadCanLog(RotatingCanLog(tmp_path), writer)
    pose = np.zeros(6)
    with pytest.raises(LogFailed, match="No space left on device: logging stopped"):
        for k in range(100_000):
            telemetry.write(k / 200, pose, None, pose, pose, pose, None, STATES)
            can_log.on_message_received(
                can.Message(arbitration_id=0x100, data=[k % 256], is_extended_id=False)
            )
            if k % 50 == 49:
                time.sleep(0.06)  # a cycle's worth of time for the writer's turn
    assert k < 2000
    telemetry.close()
    can_log.stop()
    assert "No space left on device" in writer.failure
    assert capfd.readouterr().err == ""
    assert len(read_telemetry(tmp_path / "telemetry-0001.csv")["t_s"]) == 20  # what was written stays
    assert (
        len(list(can.LogReader(str(tmp_path / "can-0001.log")))) == 19
    )  # those queued before the failed row


def test_a_writer_too_far_behind_stops_logging_instead_of_growing(tmp_path):
    """A disk that stalls for good: the queue stops at max_queued writes and the loop is told."""
    from host.telemetry.offthread import LogFailed, LogWriter, OffThreadTelemetry

    writer = LogWriter(max_queued=500)
    csv_file = TelemetryCsv(tmp_path / "t.csv", has_truth=False)
    telemetry = OffThreadTelemetry(csv_file, writer)
    released = threading.Event()
    write_row = csv_file.write_row
    csv_file.write_row = lambda row: (released.wait(10.0), write_row(row))
    pose = np.zeros(6)
    with pytest.raises(LogFailed, match="fell 500 writes behind"):
        for k in range(1000):
            telemetry.write(k / 200, pose, None, pose, pose, pose, None, STATES)
    assert 500 <= k <= 502 and writer._queue.qsize() <= 500
    released.set()
    telemetry.close()
