"""What a lab scripts against `stewart-host serve --sim` (issue 28): a trajectory file moved and
recorded, the wave generator's response checked against the wave asked for, the data
recorder, streamed poses followed, a point out of reach and a client gone each ending a
stream at rest at its last point; bad input refused in one line before anything moves."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from harness.serving import served
from host.kinematics import POSE_AXES
from host.loop.link import CONTROL_PERIOD
from host.serve.stream import TIMEOUT
from host.telemetry.csvlog import read_telemetry
from host.trajectory import DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY, load_trajectory
from stewart_common.errors import InputError, JobError

#: serve --sim runs in real time, and every test shares its start (a module fixture).
pytestmark = [pytest.mark.realtime, pytest.mark.slow]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with served(tmp_path_factory.mktemp("serve-lab")) as running:
        running.client.wait(timeout=60)
        yield running


def pose_of(status_pose: dict) -> np.ndarray:
    return np.array([status_pose[axis] for axis in POSE_AXES])


def one_line_exit_2(result) -> None:
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_a_trajectory_file_is_moved_and_recorded(server, tmp_path):
    path = tmp_path / "scan.csv"
    path.write_text(
        "t,x,y,z,alpha,beta,theta\n0,0.002,0,0,0,0,0\n1,0.004,0.002,0.001,0,0,0.002\n2,0.002,0,0,0,0,0\n"
    )
    record = tmp_path / "scan-recording.csv"
    result = server.command("move", "--trajectory", str(path), "--record", str(record), "--json")
    assert result.returncode == 0, result.stderr
    answer = json.loads(result.stdout)
    assert answer["duration"] == pytest.approx(2.0 + answer["lead_in"]) and answer["lead_in"] > 0
    data = read_telemetry(record)
    np.testing.assert_allclose(np.diff(data["t_s"]), CONTROL_PERIOD, atol=1e-9)  # every cycle, none lost
    # the desired pose is the file's trajectory once the lead-in is over
    local = data["t_s"] - answer["start"] - answer["lead_in"]
    inside = (local >= 0) & (local <= 2.0)
    expected = load_trajectory(path).sample_many(local[inside])
    np.testing.assert_allclose(data["desired"][inside], expected, atol=1e-12)
    assert inside.sum() > 380
    measured = np.all(np.isfinite(data["measured"]), axis=1)
    assert measured.sum() > 50
    assert np.abs(data["measured"][measured, :3] - data["desired"][measured, :3]).max() < 5e-4
    assert np.abs(data["true"][:, :3] - data["desired"][:, :3]).max() < 5e-4  # --sim: the true pose
    assert np.isfinite(data["following_error_s"]).all() and np.abs(data["following_error_s"]).max() < 1e-3
    assert set(data["state1"]) == {"ENABLED"}
    np.testing.assert_allclose(
        pose_of(json.loads(result.stdout)["desired"]), [0.002, 0, 0, 0, 0, 0], atol=1e-9
    )


def test_waypoints_from_the_client_in_a_frame(server):
    rig = server.client
    rig.define_frame("raised", pivot=[0, 0, 0.1])
    times = np.array([0.0, 0.5, 1.0])
    poses = np.zeros((3, 6))
    poses[1, 4] = 0.01  # beta about a pivot 0.1 m up: the origin moves along x
    rig.run_trajectory((times, poses), frame="raised", record=["desired"]).wait()
    data = rig.recording()
    assert list(data) == [
        "t_s",
        *[f"desired_{a}_{u}" for a, u in zip(POSE_AXES, "m m m rad rad rad".split())],
    ]
    moved = rig.last_move
    along = data["t_s"] >= moved["start"] + moved["lead_in"]  # led in from where the last test left it
    assert data["desired_beta_rad"][along].max() == pytest.approx(0.01, rel=1e-6)
    # the pivot stays put: the origin moves the other way along x
    assert data["desired_x_m"][along].min() == pytest.approx(-0.1 * math.sin(0.01), rel=1e-3)
    assert data.info["lost"] == 0 and data.info["rows"] == len(data["t_s"])


def test_a_wave_is_followed_with_the_amplitude_and_lag_measured(server, tmp_path):
    """1 mm on x at 2 Hz. The lab world's camera delivers each pose 10 ms after its exposure:
    measured against its delivery that would be a lag of 0.126 rad; against its exposure the
    platform's own lag is what is left (the simulated legs follow within a few ms)."""
    record = tmp_path / "wave.csv"
    result = server.command(
        "wave", "--axis", "x", "--amplitude", "0.001", "--frequency", "2", "--cycles", "4",
        "--record", str(record), "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found["asked_amplitude"] == 0.001 and found["measurements"] >= 90, found  # 50 Hz, 2 s
    assert found["measured_amplitude"] == pytest.approx(0.001, rel=0.05)
    assert abs(found["phase_lag"]) < 0.05 and found["rms_error"] < 1e-4
    assert found["true_amplitude"] == pytest.approx(0.001, rel=0.05) and abs(found["true_phase_lag"]) < 0.05
    assert abs(found["phase_lag"] - found["true_phase_lag"]) < 0.02  # vision sees the motion the rig makes
    # the same lag from the recording by another method: the delay that best lines the
    # measured x (at its exposure) up with the desired x
    data = read_telemetry(record)
    seen = np.isfinite(data["measured_t_s"])
    delays = np.linspace(-0.02, 0.02, 401)
    misfit = [
        np.sum(
            (
                np.interp(data["measured_t_s"][seen] - d, data["t_s"], data["desired_x_m"])
                - data["measured_x_m"][seen]
            )
            ** 2
        )
        for d in delays
    ]
    delay = delays[int(np.argmin(misfit))]
    assert found["phase_lag"] == pytest.approx(2 * math.pi * 2.0 * delay, abs=0.01)


def test_a_triangle_wave_of_theta_in_a_frame(server):
    rig = server.client
    rig.define_frame("turntable", pivot=[0, 0, 0.05])
    found = rig.wave("theta", 0.002, 1.0, 2, frame="turntable", shape="triangle")
    assert found["axis"] == "theta" and found["frame"] == "turntable" and found["shape"] == "triangle"
    assert found["measured_amplitude"] == pytest.approx(0.002, rel=0.05) and abs(found["phase_lag"]) < 0.05
    data = rig.recording()
    assert data["desired_theta_rad"].max() == pytest.approx(0.002, rel=1e-3)


def test_the_recorder_takes_every_cycle_for_its_duration(server, tmp_path):
    out = tmp_path / "r.csv"
    result = server.command(
        "record", "--duration", "1", "--out", str(out), "--signals", "desired,following_error", "--json"
    )
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["rows"] == 200 and info["lost"] == 0 and info["rate"] == 200
    data = read_telemetry(out)
    assert len(data["t_s"]) == 200 and "following_error_s6_m" in data and "measured_x_m" not in data
    slower = server.client.record(0.5, ["commanded_s"], rate=50)
    assert len(slower["t_s"]) == 25 and np.allclose(np.diff(slower["t_s"]), 0.02)


def test_a_stream_at_100_hz_is_followed_within_the_limits(server):
    """A ramp of 2 mm up z streamed over 3 s of wall time. serve --sim runs slower than wall
    time on a loaded machine (the points then come faster in its time): the ramp is followed
    however fast, within the move's speed and acceleration, to rest on the last point."""
    rig = server.client
    start = pose_of(rig.status()["desired"])
    data = {}
    recorder = threading.Thread(target=lambda: data.update(rig.record(4.0, ["desired"])))
    recorder.start()
    time.sleep(0.3)
    began = time.monotonic()
    with rig.stream(rate=100) as stream:
        for k in range(1, 301):
            target = start + [0, 0, 0.002 * min(1.0, k / 250), 0, 0, 0]
            stream.send(target.tolist())
    elapsed = time.monotonic() - began
    assert stream.sent == 300 and elapsed > 2.9  # paced to its rate
    done = rig.wait()
    np.testing.assert_allclose(pose_of(done["desired"]), target, atol=1e-9)  # at rest on its last point
    recorder.join(60)
    z = data["desired_z_m"] - start[2]
    assert np.all(np.diff(z) >= -1e-12) and z[-1] == pytest.approx(0.002, abs=1e-9)  # up, never back
    assert np.count_nonzero((z > 1e-5) & (z < 0.00199)) > 20  # on the way, not in a jump
    speed = np.diff(data["desired_z_m"]) / CONTROL_PERIOD
    assert np.abs(speed).max() <= DEFAULT_MAX_VELOCITY[2] * (1 + 1e-9)
    assert np.abs(np.diff(speed)).max() / CONTROL_PERIOD <= DEFAULT_MAX_ACCELERATION[2] * (1 + 1e-6)
    np.testing.assert_array_equal(data["desired_x_m"], np.full(len(z), start[0]))


def test_a_point_out_of_reach_ends_the_stream_at_the_last_point(server):
    rig = server.client
    start = pose_of(rig.status()["desired"])
    stream = rig.stream(rate=50)
    last = start + [0.001, 0, 0, 0, 0, 0]
    stream.send(last.tolist())
    with pytest.raises(InputError, match=r"stream \d+ ended: point 2: out of reach: .*leg_length_max"):
        stream.send({"z": 0.4})
    with pytest.raises(InputError, match="out of reach"):  # and so it stays
        stream.send(last.tolist())
    done = rig.wait()
    assert done["state"] == "holding" and done["reason"] == ""
    np.testing.assert_allclose(pose_of(done["desired"]), last, atol=1e-9)


def test_a_client_that_stops_sending_ends_in_a_stop_at_its_last_point(server):
    rig = server.client
    start = pose_of(rig.status()["desired"])
    stream = rig.stream(rate=50)
    for k in range(1, 11):
        stream.send((start + [0, 0.0002 * k, 0, 0, 0, 0]).tolist())
    time.sleep(TIMEOUT + 0.5)  # a client gone quiet
    status = rig.status()
    assert status["state"] in ("holding", "moving") and status["reason"] == ""
    assert status["stream"] is None or status["stream"]["ended"].startswith("no point for")
    done = rig.wait()
    np.testing.assert_allclose(pose_of(done["desired"]), start + [0, 0.002, 0, 0, 0, 0], atol=1e-9)
    with pytest.raises(
        JobError, match=r"ended: no point for 0\.\d+ s \(timeout 0\.5 s\): stopped at the last point"
    ):
        stream.send(start.tolist())
    rig.move(start).wait()  # moves are taken again


def test_a_move_waits_for_no_stream_to_be_open(server):
    rig = server.client
    with rig.stream(rate=20) as stream:
        stream.send(rig.status()["desired"])
        with pytest.raises(JobError, match=r"stream \d+ is open: close it first"):
            rig.move({"x": 0.0})
    rig.wait()  # the closed stream's stop at its last point is done before the next test


@pytest.mark.parametrize(
    "args, message",
    [
        (("move", "--trajectory", "{dir}/missing.csv"), "missing.csv: file not found"),
        (("move", "--trajectory", "{dir}/bad.csv"), "bad.csv: line 3: x: not a number: 'far'"),
        (("move", "--trajectory", "{dir}/bad.csv", "--relative"), "--relative: not with --trajectory"),
        (("move", "--pose", "0,0,0,0,0,0", "--record", "{dir}/nowhere/r.csv"), "--record: "),
        (
            ("wave", "--axis", "w", "--amplitude", "1e-3", "--frequency", "1", "--cycles", "2"),
            "--axis: expected one of x, y, z, alpha, beta, theta, got 'w'",
        ),
        (
            ("wave", "--axis", "x", "--amplitude", "1e-3", "--frequency", "50", "--cycles", "2"),
            "--frequency: expected (0, 20] Hz",
        ),
        (
            ("wave", "--axis", "x", "--amplitude", "0.01", "--frequency", "8", "--cycles", "2"),
            "beyond max_leg_",
        ),
        (("wave", "--axis", "z", "--amplitude", "0.5", "--frequency", "0.1", "--cycles", "1"), "wave: t="),
        (
            ("wave", "--axis", "x", "--amplitude", "-1", "--frequency", "1", "--cycles", "2"),
            "--amplitude: must be > 0",
        ),
        (
            ("record", "--duration", "1", "--out", "{dir}/r.csv", "--signals", "desird_x_m"),
            "--signals: desird_x_m: unknown",
        ),
        (
            ("record", "--duration", "1", "--out", "{dir}/r.csv", "--rate", "30"),
            "--rate: expected the control rate",
        ),
        (("record", "--duration", "nan", "--out", "{dir}/r.csv"), "--duration: must be a finite number"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_moves(server, tmp_path, args, message):
    (tmp_path / "bad.csv").write_text("t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n1,far,0,0,0,0,0\n")
    before = server.client.status()["sequence"]
    result = server.command(*(arg.format(dir=tmp_path) for arg in args))
    one_line_exit_2(result)
    assert message in result.stderr
    assert server.client.status()["sequence"] == before
