"""`stewart-host serve --sim` as users drive it: the server file, the token and the Host check,
where/move/stop/limits from the command line and the Python client, frames, refusals
before anything moves, a client that goes away, stop and enable."""

from __future__ import annotations

import json
import math
import os
import signal
import stat
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from harness.serving import served, serving_env
from host.kinematics import POSE_AXES
from stewart_common.errors import InputError, JobError

pytestmark = pytest.mark.realtime  # serve --sim runs in real time


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with served(tmp_path_factory.mktemp("serve")) as running:
        yield running


def as_array(pose: dict) -> np.ndarray:
    return np.array([pose[axis] for axis in POSE_AXES])


def status_after(client, seconds: float, until=lambda status: False) -> dict:
    """The status once the server's clock has run `seconds` on (a loaded machine runs the
    simulated rig slower than wall time), or as soon as `until(status)`."""
    start = client.status()["t"]
    deadline = time.monotonic() + 60
    while True:
        status = client.status()
        if until(status) or status["t"] >= start + seconds or time.monotonic() > deadline:
            return status
        time.sleep(0.1)


def faulted(status: dict) -> bool:
    return status["state"] == "fault"


def raw(server, route: str, headers: dict) -> int:
    port = json.loads(server.server_file.read_text())["port"]
    request = urllib.request.Request(f"http://127.0.0.1:{port}{route}", headers=headers)
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


@pytest.mark.slow
def test_server_file_is_private_and_the_address_is_printed(server):
    mode = stat.S_IMODE(server.server_file.stat().st_mode)
    assert mode == 0o600
    data = json.loads(server.server_file.read_text())
    assert set(data) >= {"port", "token", "pid"}
    log = (server.server_file.parent / "serve.stderr").read_text()
    assert f"http://127.0.0.1:{data['port']}/" in log


def test_token_and_host_are_checked(server):
    token = json.loads(server.server_file.read_text())["token"]
    assert raw(server, "/api/status", {}) == 401
    assert raw(server, "/api/status", {"Authorization": "Bearer wrong"}) == 401
    assert raw(server, "/api/status", {"Authorization": f"Bearer {token}"}) == 200
    assert raw(server, "/api/status", {"Authorization": f"Bearer {token}", "Host": "evil.example:80"}) == 400


def test_where_json_names_three_poses_and_their_frame(server):
    result = server.command("where", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    for key in ("desired", "measured", "commanded"):
        assert set(data[key]) == {*POSE_AXES, "frame"} and data[key]["frame"] == "home"
    assert data["state"] in ("holding", "moving")


@pytest.mark.slow
def test_move_reaches_the_pose_measured(server):
    result = server.command("move", "--pose", "0.01,-0.005,0.004,0,0,0.01", "--velocity", "0.04", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    goal = np.array([0.01, -0.005, 0.004, 0, 0, 0.01])
    assert np.allclose(as_array(data["desired"]), goal, atol=1e-9)
    assert np.abs(as_array(data["measured"])[:3] - goal[:3]).max() < 5e-4


def test_refused_before_anything_moves(server):
    before = server.client.status()["sequence"]
    unreachable = server.command("move", "--pose", "0.6,0,0,0,0,0")
    assert (
        unreachable.returncode == 2 and "out of reach" in unreachable.stderr and "leg" in unreachable.stderr
    )
    assert len(unreachable.stderr.strip().splitlines()) == 1
    with pytest.raises(InputError, match="velocity"):
        server.client.move({"x": 0.0}, velocity=1.0)
    with pytest.raises(InputError, match=r"pose\.x"):
        server.client.move({"x": "far"})
    with pytest.raises(InputError, match="frame"):
        server.client.move({"x": 0.0}, frame="nowhere")
    assert server.client.status()["sequence"] == before


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ("move", "--pose", "0.01,0,0,0,0,0", "--velocity", "nan"),
            "--velocity: must be a finite speed > 0 m/s, got nan",
        ),
        (
            ("move", "--pose", "0.01,0,0,0,0,0", "--velocity", "inf"),
            "--velocity: must be a finite speed > 0 m/s, got inf",
        ),
        (
            ("move", "--pose", "0.01,0,0,0,0,0", "--velocity", "-1"),
            "--velocity: must be a finite speed > 0 m/s, got -1",
        ),
        (
            ("where", "--wait-for-server", "-1"),
            "--wait-for-server: must be a finite number of seconds >= 0, got -1",
        ),
        (
            ("where", "--wait-for-server", "nan"),
            "--wait-for-server: must be a finite number of seconds >= 0, got nan",
        ),
    ],
)
def test_client_numbers_are_checked_before_sending(server, args, message):
    before = server.client.status()["sequence"]
    result = server.command(*args)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert server.client.status()["sequence"] == before


def post(server, route: str, data: bytes) -> tuple[int, dict]:
    info = json.loads(server.server_file.read_text())
    request = urllib.request.Request(
        f"http://127.0.0.1:{info['port']}{route}",
        data=data,
        method="POST",
        headers={"Authorization": f"Bearer {info['token']}", "Content-Type": "application/json"},
    )
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


@pytest.mark.parametrize(
    "data, field",
    [
        (b"{not json", "body"),
        (b"[1, 2]", "body"),
        (b'{"pose": {"x": 0}, "relative": "yes"}', "relative"),
        (b'{"pose": {"x": 0, "roll": 1}}', "pose.roll"),
        (b'{"timeout": -1}', "timeout"),
    ],
)
def test_bad_requests_are_one_line_naming_the_field(server, data, field):
    route = "/api/wait" if b"timeout" in data else "/api/move"
    status, answer = post(server, route, data)
    assert status == 400 and answer["status"] == 2
    assert answer["error"].startswith(field) and "\n" not in answer["error"]


@pytest.mark.slow
def test_reachable_and_limits_name_the_limit(server):
    found = server.client.reachable({"z": 0.5})
    assert not found["reachable"] and found["violations"][0]["excess"] > 0
    assert server.client.reachable({"z": 0.01})["reachable"]
    travel = server.client.limits("x", [0, 0, 0, 0, 0, 0])
    assert -0.6 < travel["low"] < 0 < travel["high"] < 0.6
    assert travel["positive"]["stop"]["limit"]
    assert server.command("limits", "--axis", "z").returncode == 0
    unreachable = server.command("limits", "--axis", "x", "--from", "5,0,0,0,0,0")
    assert (
        unreachable.returncode == 2
        and "the start pose (from_pose, --from) is out of reach" in unreachable.stderr
    )
    assert len(unreachable.stderr.strip().splitlines()) == 1


def test_frames_are_defined_and_listed(server):
    client = server.client
    assert client.set_pivot([0.0, 0.0, 0.1], frame="probe")["pivot"] == [0.0, 0.0, 0.1]
    client.define_frame("table", work=[0.1, 0, 0.9, 0, 0, 0])
    listed = client.frames()
    assert listed["probe"]["pivot"] == [0.0, 0.0, 0.1] and listed["table"]["work"][0] == 0.1
    in_table = client.pose("table")["desired"]  # the same pose, seen from a work frame 0.1 m along x
    assert in_table["frame"] == "table"
    assert in_table["x"] == pytest.approx(client.pose()["desired"]["x"] - 0.1, abs=1e-9)
    with pytest.raises(InputError, match="home"):
        client.set_pivot([0, 0, 0.1], frame="home")


@pytest.mark.slow
def test_a_rotation_about_a_pivot_keeps_the_pivot_in_place(server):
    server.client.define_frame("tcp", pivot=[0.0, 0.0, 0.3])
    client = server.client
    client.move([0.0] * 6, frame="tcp").wait()
    client.move({"beta": 0.02}, frame="tcp").wait()
    held = client.pose("tcp")["desired"]
    assert held["frame"] == "tcp"
    assert np.allclose(as_array(held), [0, 0, 0, 0, 0.02, 0], atol=1e-9)
    home = as_array(client.pose()["desired"])  # the platform's origin moved so that the pivot did not
    assert np.allclose(home, [-0.3 * math.sin(0.02), 0, 0.3 * (1 - math.cos(0.02)), 0, 0.02, 0], atol=1e-9)
    client.move([0.0] * 6).wait()


@pytest.mark.slow
def test_a_client_that_goes_away_neither_moves_nor_stops_the_platform(server):
    result = server.command("move", "--pose", "0,0.01,0,0,0,0", "--no-wait")
    assert result.returncode == 0, result.stderr
    done = server.client.wait(timeout=30)
    assert done["state"] == "holding"
    assert np.allclose(as_array(done["desired"]), [0, 0.01, 0, 0, 0, 0], atol=1e-9)


@pytest.mark.slow
def test_stop_refuses_moves_until_enable(server):
    stopped = server.command("stop", "--keep-serving", "--json")
    assert stopped.returncode == 0, stopped.stderr
    assert json.loads(stopped.stdout)["state"] == "stopped"
    status = server.client.status()
    assert all(leg["state"] in ("DISABLED", "STOPPING") for leg in status["legs"])
    refused = server.command("move", "--pose", "0,0,0,0,0,0")
    assert refused.returncode == 1 and "enable" in refused.stderr
    with pytest.raises(JobError, match="stopped"):
        server.client.wait(timeout=5)
    assert server.command("enable").returncode == 0
    server.client.move([0.0] * 6).wait()
    assert server.client.status()["state"] == "holding"


@pytest.mark.slow
def test_the_tilt_of_issue_25_is_reached_and_held_in_closed_loop(server):
    """limits said a 0.62 rad tilt is reachable, move reported 34.26 deg measured against
    35.52 deg and vision then refused every pair (angles <= 0.6 rad): the loop faulted. Now
    the planner and vision share one model: the tilt is reached, measured and held."""
    found = server.command("limits", "--pose", "0,0,0,0,0.62,0", "--json")
    assert found.returncode == 0 and json.loads(found.stdout)["reachable"], found.stderr
    moved = server.command("move", "--pose", "0,0,0,0,0.62,0", "--json", timeout=120)
    assert moved.returncode == 0, moved.stderr
    data = json.loads(moved.stdout)
    assert data["loop"] == "closed" and data["measured_fresh"] and data["measured_age"] < 0.1
    assert abs(data["measured"]["beta"] - 0.62) < 3e-3  # the correction still settling (1 mrad)
    held = status_after(server.client, 1.0)  # twice the vision timeout: where the loop faulted before
    assert held["state"] == "holding" and held["vision_failure"] == "", held["vision_failure"]
    assert abs(held["measured"]["beta"] - 0.62) < 1e-3
    server.client.move([0.0] * 6).wait()


def test_enable_answers_the_state_it_reached(server):
    assert server.command("stop", "--keep-serving").returncode == 0
    enabled = server.command("enable", "--json")
    assert enabled.returncode == 0, enabled.stderr
    assert json.loads(enabled.stdout) == {"state": "holding", "reason": "", "loop": "closed"}
    assert server.client.status()["state"] == "holding"  # where agrees at once
    again = server.command("enable", "--json")  # during the first lead it answered 'moving'
    assert json.loads(again.stdout)["state"] == "holding"


@pytest.mark.slow
def test_a_vision_fault_has_a_way_back_in_open_loop(tmp_path):
    """Vision gone (a cameras file for other cameras: every pair refused): closed loop faults,
    and faults again after enable; enable --open-loop holds without it, says so everywhere,
    and moves the platform on command."""
    from harness.processes import REPO

    lab = (REPO / "host" / "data" / "worlds" / "lab-board-cameras.yaml").read_text()
    assert "image_size: [1280, 1024]" in lab
    wrong = tmp_path / "wider-cameras.yaml"
    wrong.write_text(lab.replace("image_size: [1280, 1024]", "image_size: [1288, 1024]"))
    with served(tmp_path, "--cameras", str(wrong)) as running:
        client = running.client
        status_after(client, 5.0, until=faulted)
        fault = running.command("where")
        assert "fault: no valid vision measurement" in fault.stdout and "enable --open-loop" in fault.stdout
        assert "1280x1024 px, but the cameras are 1288x1024" in fault.stdout
        assert running.command("enable").returncode == 0
        assert status_after(client, 5.0, until=faulted)["state"] == "fault"  # closed loop: faulted again
        refused = running.command("move", "--pose", "0,0,0,0,0,0")
        assert refused.returncode == 1 and "enable" in refused.stderr
        opened = running.command("enable", "--open-loop")
        assert opened.returncode == 0, opened.stderr
        assert opened.stdout.strip() == "state     holding (open loop: no vision correction)"
        moved = running.command("move", "--pose", "0,0,0.005,0,0,0", "--json")
        assert moved.returncode == 0, moved.stderr
        data = json.loads(moved.stdout)
        assert data["loop"] == "open" and not data["measured_fresh"] and data["state"] == "holding"
        assert np.allclose(as_array(data["commanded"]), [0, 0, 0.005, 0, 0, 0], atol=1e-9)
        where = running.command("where")
        assert "(open loop: no vision correction)" in where.stdout
        assert "none since the platform came to rest" in where.stdout
        assert client.status()["loop"] == "open"
        assert json.loads(running.command("enable", "--json").stdout)["loop"] == "open"  # stays until stopped
        closing = running.command("enable", "--open-loop")
        assert closing.returncode == 0


@pytest.mark.slow
def test_two_servers_started_at_once_one_wins(tmp_path):
    """Both start within the bring-up window: the server file's lock lets exactly one drive
    the bus; the other exits 1 with one line naming the first."""
    env = serving_env(tmp_path / "server.json")
    starts = [
        subprocess.Popen(
            [sys.executable, "-m", "host", "serve", "--sim"],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    try:
        deadline = time.monotonic() + 60
        while all(p.poll() is None for p in starts) and time.monotonic() < deadline:
            time.sleep(0.1)
        [loser] = [p for p in starts if p.poll() is not None]
        [winner] = [p for p in starts if p is not loser]
        lines = loser.stderr.read().strip().splitlines()
        assert loser.returncode == 1 and len(lines) == 1
        assert f"already running (pid {winner.pid}" in lines[0]
        from host.client import Hexapod

        Hexapod(server_file=tmp_path / "server.json", wait_for_server=60).stop(shutdown=True)
        assert winner.wait(30) == 0
    finally:
        for process in starts:
            if process.poll() is None:
                process.kill()
                process.wait()


@pytest.mark.slow
def test_stop_ends_the_server_and_then_no_server_is_found(tmp_path):
    with served(tmp_path, "--log", str(tmp_path / "logs")) as running:
        assert running.command("stop").returncode == 0
        assert running.process.wait(timeout=30) == 0
        assert not running.server_file.exists()
        [run_directory] = (tmp_path / "logs").iterdir()
        assert {"telemetry-0001.csv", "can-0001.log", "summary.json"} <= {
            p.name for p in run_directory.iterdir()
        }
        assert json.loads((run_directory / "summary.json").read_text())["ended"].startswith(
            "stopped by a client"
        )
        gone = running.command("where", "--json")
        assert gone.returncode == 1
        assert (
            gone.stderr.strip()
            == f"stewart-host where: error: no stewart-host serve running (looked in {running.server_file})"
        )


@pytest.mark.slow
def test_a_second_server_is_refused(server):
    second = server.command("serve", "--sim")
    assert second.returncode == 1
    assert "already running" in second.stderr and len(second.stderr.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        ((), "--geometry: required (or --sim"),
        (("--sim", "--camera", "opencv:0,1"), "--sim: the simulated rig has its own bus and cameras"),
        (("--sim", "--port", "70000"), "--port: expected 0..65535"),
        (("--sim", "--lead", "-1"), "--lead: must be in [0.02, 0.25] s"),
        (("--sim", "--lead", "0"), "--lead: must be in [0.02, 0.25] s"),
        (("--sim", "--lead", "100"), "--lead: must be in [0.02, 0.25] s"),
        (("--sim", "--lead", "nan"), "--lead: must be in [0.02, 0.25] s"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(tmp_path, args, message):
    from harness.processes import run_module

    result = run_module("host", "serve", *args, cwd=tmp_path)
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_lost_web_process_stops_the_platform_and_ends_the_server(tmp_path):
    """With its web process gone no client can reach the server: it stops the platform and
    ends with exit 1 and the reason, instead of holding with no way to be told anything."""
    with served(tmp_path) as running:
        pid = running.process.pid
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        web = [int(c) for c in children if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
        assert len(web) == 1
        os.kill(web[0], signal.SIGKILL)
        assert running.process.wait(timeout=30) == 1
        assert not running.server_file.exists()
    last = (tmp_path / "serve.stderr").read_text().strip().splitlines()[-1]
    assert last == (
        "stewart-host serve: error: the web process ended (no client can reach the server): platform stopped"
    )


@pytest.mark.slow
def test_a_real_time_rig_sends_its_camera_pictures(tmp_path):
    """On a bus (python-can-remote, firmware_sim in its own process) the vision child process
    measures; it also sends reduced pairs, which reach a dashboard's stream as two JPEGs."""
    from websockets.sync.client import connect

    from harness.bench import Bench
    from harness.serving import served_on_bench

    with Bench(tmp_path / "bench") as bench, served_on_bench(bench, "--lead", "0.25") as served:
        host, _firmware, client, server_file = served
        info = json.loads(server_file.read_text())
        pictures = None
        with connect(
            f"ws://127.0.0.1:{info['port']}/api/stream?token={info['token']}", open_timeout=30
        ) as stream:
            deadline = time.monotonic() + 60
            while pictures is None and time.monotonic() < deadline:
                pictures = json.loads(stream.recv(timeout=30)).get("pictures")
        client.stop(shutdown=True)
        host.wait(30)
    assert pictures is not None, host.stderr_text()[-2000:]
    assert len(pictures) == 2 and all(
        p.startswith("data:image/jpeg;base64,") and len(p) > 2000 for p in pictures
    )


@pytest.mark.slow
def test_where_says_a_limited_correction_and_what_it_leaves_per_axis(tmp_path):
    """Issue 25: the lab world's rig needs more than 2 mm / 2 mrad at home; with that as
    --max-correction, where says the correction is limited, and its --json the residual by axis."""
    with served(tmp_path, "--max-correction", "0.002,0.002") as server:
        status = status_after(
            server.client,
            2.0,
            until=lambda s: bool(s["correction"] and s["correction"]["limited"]["translation"]),
        )
        correction = status["correction"]
        assert correction["limits"] == {"translation": 0.002, "rotation": 0.002, "from": "--max-correction"}
        assert correction["limited"]["translation"], correction
        assert set(correction["residual"]) == set(POSE_AXES)
        where = server.command("where")
        assert where.returncode == 0, where.stderr
        line = [text for text in where.stdout.splitlines() if text.startswith("correction LIMITED")]
        assert len(line) == 1 and line[0].endswith("left uncorrected"), where.stdout
        assert "mm (x " in line[0] and "mrad (x " in line[0]
