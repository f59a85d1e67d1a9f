"""Across processes: firmware_sim as a subprocess on a python-can-remote server bound to
127.0.0.1, and `stewart-host run --camera sim:T` as another, both in lockstep."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest

from harness.processes import REPO, run_module, start_module
from host.geometry import save_geometry
from host.packaged import paper_cameras, paper_rig
from host.sim.rig import perturbed_geometry
from host.telemetry.csvlog import read_telemetry


def bench(remote_url, tmp_path, *run_args):
    """firmware_sim in lockstep, then stewart-host run against it; returns (run, firmware log)."""
    from host.geometry import load_geometry

    true_path = tmp_path / "true.yaml"
    save_geometry(perturbed_geometry(load_geometry(paper_rig()), seed=5), true_path)
    firmware = start_module("firmware_sim", "--interface", "remote", "--can", remote_url, "--lockstep")
    try:
        time.sleep(1.0)  # let it connect
        host = [
            "--interface",
            "remote",
            "--can",
            remote_url,
            "--lockstep",
            "--geometry",
            str(paper_rig()),
            "--cameras",
            str(paper_cameras()),
            "--camera",
            f"sim:{true_path}",
            "--log",
            str(tmp_path / "log"),
            "--json",
            *run_args,
        ]
        return host, firmware
    except BaseException:
        firmware.kill()
        raise


def stop(firmware) -> str:
    firmware.send_signal(signal.SIGINT)
    return firmware.communicate(timeout=20)[1]


@pytest.mark.slow
def test_run_reaches_the_pose_closed_loop(remote_url, tmp_path):
    host, firmware = bench(remote_url, tmp_path)
    try:
        result = run_module("host", "run", *host, "--pose", "0.02,-0.01,0.01,0.01,0,-0.02", "--hold", "1")
    finally:
        log = stop(firmware)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert set(report) == {
        "pose_desired",
        "pose_measured",
        "extensions",
        "faults",
        "correction",
        "vision",
        "link",
    }
    assert set(report["link"]) == {"late_points", "stalls", "longest_stall_s"}
    assert report["faults"] == []
    assert report["correction"]["limited"] == {"translation": False, "rotation": False}
    assert report["vision"]["measurements"] > 50 and report["vision"]["failures"] == 0
    desired = np.array(list(report["pose_desired"].values()))
    measured = np.array(list(report["pose_measured"].values()))
    np.testing.assert_allclose(desired, [0.02, -0.01, 0.01, 0.01, 0, -0.02], atol=1e-12)
    assert np.abs(measured - desired)[:3].max() < 1e-4 and np.abs(measured - desired)[3:].max() < 2e-4
    run_directory = next((tmp_path / "log").iterdir())
    assert {"telemetry.csv", "can.log", "summary.json", "tracking.png"} <= {
        p.name for p in run_directory.iterdir()
    }
    assert sum(1 for _ in can.LogReader(str(run_directory / "can.log"))) > 1000
    assert "DISABLED" in log  # the legs were disabled at the end


@pytest.mark.slow
def test_sigint_stops_the_platform_and_keeps_the_logs(remote_url, tmp_path):
    host, firmware = bench(remote_url, tmp_path)
    try:
        run = start_module("host", "run", *host, "--pose", "0.05,0,0,0,0,0", "--hold", "60")
        deadline = time.monotonic() + 60
        log_dir = tmp_path / "log"
        while time.monotonic() < deadline:  # wait until it is moving (telemetry rows appear)
            rows = list(log_dir.glob("*/telemetry.csv"))
            if rows and rows[0].stat().st_size > 150_000:
                break
            time.sleep(0.2)
        run.send_signal(signal.SIGINT)
        out, err = run.communicate(timeout=30)
    finally:
        log = stop(firmware)
    assert run.returncode == 1
    assert "SIGINT received: platform stopped" in err and "Traceback" not in err
    report = json.loads(out)
    assert any("SIGINT" in fault for fault in report["faults"])
    # the last desired and measured poses are reported however the run ended
    assert report["pose_desired"] is not None and report["pose_measured"] is not None
    assert abs(report["pose_measured"]["x"] - report["pose_desired"]["x"]) < 0.01
    run_directory = next(log_dir.iterdir())
    data = read_telemetry(run_directory / "telemetry.csv")
    assert len(data["t_s"]) > 100 and np.all(np.diff(data["t_s"]) > 0)
    summary = json.loads((run_directory / "summary.json").read_text())
    assert summary["faults"] == report["faults"] and summary["pose_desired"] == report["pose_desired"]
    assert "STOPPING" in log or "DISABLED" in log
    # seconds of plotting are left out when the user asked to stop, and can be had afterwards
    assert not (run_directory / "tracking.png").exists() and f"stewart-host plot {run_directory}" in err
    drawn = run_module("host", "plot", str(run_directory))
    assert drawn.returncode == 0, drawn.stderr
    assert (run_directory / "tracking.png").stat().st_size > 10_000


@pytest.mark.slow
def test_plot_names_what_is_missing(tmp_path):
    result = run_module("host", "plot", str(tmp_path))
    assert result.returncode == 2 and "no telemetry.csv" in result.stderr and "Traceback" not in result.stderr
    result = run_module("host", "plot", str(tmp_path / "nowhere"))
    assert result.returncode == 2 and "not a directory" in result.stderr


@pytest.mark.slow
def test_a_lead_outside_its_range_is_refused_before_the_bus_opens():
    result = run_module(
        "host",
        "run",
        "--can",
        "ws://127.0.0.1:9/",
        "--interface",
        "remote",
        "--geometry",
        str(paper_rig()),
        "--cameras",
        str(paper_cameras()),
        "--camera",
        "files:.",
        "--pose",
        "0,0,0,0,0,0",
        "--lead",
        "0.5",
    )
    assert result.returncode == 2 and "--lead: must be in [0.02, 0.25] s" in result.stderr


@pytest.mark.slow
def test_sim_stopped_by_a_signal_writes_its_summary(tmp_path):
    for stop_signal in (signal.SIGINT, signal.SIGTERM):
        out = tmp_path / stop_signal.name
        sim = start_module("host", "sim", "--duration", "20", "--no-plots", "--out", str(out))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait until the open loop is under way
            rows = list(out.glob("*/open_loop.csv"))
            if rows and rows[0].stat().st_size > 100_000:
                break
            time.sleep(0.2)
        sim.send_signal(stop_signal)
        _, err = sim.communicate(timeout=30)
        assert sim.returncode == 1 and "Traceback" not in err, err
        [run_directory] = out.iterdir()
        summary = json.loads((run_directory / "summary.json").read_text())
        assert summary["ended"] == f"{stop_signal.name} received: platform stopped"
        assert summary["samples"]["open_loop"] > 0 and summary["open_loop"]["x"] > 0


def _ended(pid: int) -> bool:
    """The process is gone or a zombie (it ended; nobody has reaped it yet)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_the_vision_child_ends_when_its_parent_is_killed():
    """A host killed with SIGKILL cannot tell its vision child anything: the child sees its
    parent gone and ends, instead of holding the cameras at real-time priority."""
    script = (
        "import time\n"
        "from host.packaged import paper_cameras, paper_rig\n"
        "from host.vision.feed import ProcessVision\n"
        "vision = ProcessVision(f'sim:{paper_rig()}', str(paper_rig()), str(paper_cameras()))\n"
        "while not vision.ready():\n"
        "    time.sleep(0.05)\n"
        "print(vision._process.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert not _ended(child)
        parent.kill()
        parent.wait(10)
        deadline = time.monotonic() + 10
        while not _ended(child) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _ended(child), "the vision child outlived its parent"
    finally:
        parent.kill()
