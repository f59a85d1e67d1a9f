"""The closed loop: the paper's Table 1 reproduced by `stewart-host sim --world ideal` (the
control law alone: the host's cameras are the true ones, images instant; benchmarks/bench_world.py
adds the world's imperfections one at a time), the simulation's real-time factor, the bus load measured from the CAN log against SPEC.md's budget, and the
SYNC period and vision rate of a real-time bench run (firmware_sim and stewart-host as
separate processes on a python-can-remote bus on 127.0.0.1).

Goals: closed-loop mean error per axis <= 0.1 mm and <= 0.2 mrad, >= 95% better than
open loop (the paper: 0.6-2.1 mm, 0.9-5.9 mrad, 36%); vision >= 30 Hz and SYNC at 200 Hz in
real time; `stewart-host sim` both runs in < 60 s on 2 cores."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np

from benchmarks.timing import print_table
from host.geometry import load_geometry, save_geometry
from host.loop.link import CONTROL_PERIOD
from host.packaged import paper_cameras, paper_rig
from host.sim.experiment import ExperimentSettings, run_experiment
from host.sim.rig import perturbed_geometry
from host.sim.table1 import format_table1
from host.sim.world import Truth
from host.telemetry.csvlog import read_telemetry
from host.vision.cameras import load_cameras
from protocol import default_codec
from protocol.busload import BUDGET, frame_bits_worst

ROOT = Path(__file__).resolve().parents[1]


def measured_bus_load(log: Path) -> tuple[float, int]:
    """(worst-case-stuffed bus load, SYNC count) of a CAN log, per simulated 5 ms SYNC period."""
    sync_id = default_codec().frame_id("sync")
    bits, syncs = 0, 0
    for msg in can.LogReader(str(log)):
        bits += frame_bits_worst(msg.dlc)
        syncs += msg.arbitration_id == sync_id
    return bits / (syncs * CONTROL_PERIOD) / 1_000_000, syncs


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def real_time_bench(seconds: float, directory: Path) -> dict:
    """The bench as a user runs it, in real time: a python-can-remote server on 127.0.0.1,
    `firmware_sim` and `stewart-host run --camera sim:T --log`, each its own process (vision
    in the host's child process). SYNC periods from the CAN log, over the closed-loop
    motion (first to last setpoint); vision rate from the telemetry."""
    true_path = directory / "true.yaml"
    save_geometry(perturbed_geometry(load_geometry(paper_rig()), seed=0), true_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    port = _free_port()
    url = f"ws://127.0.0.1:{port}/"
    processes = [subprocess.Popen([sys.executable, "-m", "can_remote", "-i", "virtual", "-c", "bench", "-H", "127.0.0.1",
                                   "-p", str(port)], cwd=ROOT, env=env, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(1.5)
        processes.append(subprocess.Popen([sys.executable, "-m", "firmware_sim", "--interface", "remote", "--can", url,
                                           "--quiet"], cwd=ROOT, env=env, stderr=subprocess.DEVNULL))
        time.sleep(2.0)
        host = subprocess.run([sys.executable, "-m", "host", "run", "--interface", "remote", "--can", url,
                               "--geometry", str(paper_rig()), "--cameras", str(paper_cameras()),
                               "--camera", f"sim:{true_path}", "--pose", "0.03,0,0.01,0,0,0.02",
                               "--hold", str(seconds), "--log", str(directory / "log"), "--json"],
                              cwd=ROOT, env=env, capture_output=True, text=True, timeout=120 + seconds)
    finally:
        for process in reversed(processes):
            process.send_signal(signal.SIGINT)
            process.wait(timeout=20)
    if host.returncode != 0:
        return {"error": host.stderr.strip().splitlines()[-1] if host.stderr.strip() else f"exit {host.returncode}"}
    run_directory = next((directory / "log").iterdir())
    codec = default_codec()
    sync_id, setpoint_ids = codec.frame_id("sync"), {codec.frame_id("setpoint", n) for n in range(1, 7)}
    frames = list(can.LogReader(str(run_directory / "can.log")))
    moving = [m.timestamp for m in frames if m.arbitration_id in setpoint_ids]
    syncs = [m.timestamp for m in frames if m.arbitration_id == sync_id and moving[0] <= m.timestamp <= moving[-1]]
    telemetry = read_telemetry(run_directory / "telemetry.csv")
    measured = int(np.isfinite(telemetry["measured_x_m"]).sum())
    return {"periods": np.diff(syncs) * 1e3, "vision_hz": measured / telemetry["t_s"][-1],
            "report": json.loads(host.stdout)}


def run(quick: bool = False) -> None:
    nominal, cameras = load_geometry(paper_rig()), load_cameras(paper_cameras())
    duration = 8.0 if quick else 20.0
    with tempfile.TemporaryDirectory() as directory:
        started = time.perf_counter()
        result = run_experiment(nominal, Truth(perturbed_geometry(nominal, 0), cameras), cameras, Path(directory), seed=0,
                                settings=ExperimentSettings(duration=duration, plots=False))
        wall = time.perf_counter() - started
        load, syncs = measured_bus_load(Path(directory) / "can.log")
    print(format_table1(result.table))
    print()
    print_table("Simulation speed (stewart-host sim --world ideal: both runs, lockstep, vision at 50 Hz)",
                ("figure", "measured", "goal"),
                [("simulated time", f"{result.simulated_time:.0f} s", ""),
                 ("wall time", f"{wall:.1f} s", "< 60 s"),
                 ("real-time factor", f"{result.simulated_time / wall:.2f}x", ""),
                 ("vision measurements", f"{sum(result.measurements.values())}", "")])
    print_table("Bus load measured from the run's CAN log (worst-case bit stuffing, 1 Mbit/s)",
                ("figure", "measured", "SPEC.md budget"),
                [("SYNC periods logged", syncs, ""), ("bus load", f"{load * 100:.1f} %", f"<= {BUDGET * 100:.0f} %")])
    seconds = 3.0 if quick else 10.0
    with tempfile.TemporaryDirectory() as directory:
        rt = real_time_bench(seconds, Path(directory))
    title = (f"Real time: firmware_sim and stewart-host run as processes on a python-can-remote bus, "
             f"{seconds:.0f} s closed-loop hold, simulated cameras at 50 Hz")
    if "error" in rt:
        print(f"{title}\n  the run failed: {rt['error']}")
        return
    p = rt["periods"]
    print_table(title, ("figure", "measured", "goal"),
                [("SYNC period mean", f"{p.mean():.3f} ms", "5.000 ms (200 Hz)"),
                 ("SYNC period std / p99 / max", f"{p.std():.3f} / {np.percentile(p, 99):.3f} / {p.max():.3f} ms",
                  "< 15 ms (node setpoint watchdog)"),
                 ("vision measurements", f"{rt['vision_hz']:.1f} Hz", ">= 30 Hz")])
