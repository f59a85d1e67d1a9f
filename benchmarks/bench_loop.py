"""The closed loop: `stewart-host sim --world ideal` as a user runs it (both runs, plots) against
the same command on benchmarks.baseline.BASELINE, wall and CPU time side by side; the paper's
Table 1 reproduced by `stewart-host sim --world ideal` (the
control law alone: the host's cameras are the true ones, images instant; benchmarks/bench_world.py
adds the world's imperfections one at a time), the simulation's real-time factor, the bus load measured from the CAN log against SPEC.md's budget, and the
SYNC period and vision rate of a real-time bench run (firmware_sim and stewart-host as
separate processes on a python-can-remote bus on 127.0.0.1).

Goals: closed-loop mean error per axis <= 0.1 mm and <= 0.2 mrad, >= 95% better than
open loop (the paper: 0.6-2.1 mm, 0.9-5.9 mrad, 36%); vision >= 30 Hz and SYNC at 200 Hz in
real time; `stewart-host sim` both runs in < 60 s on 2 cores, and in at most half the
baseline's wall and CPU time (issue #16)."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np

from benchmarks.baseline import BASELINE, checkout, print_comparison
from benchmarks.timing import print_table
from harness.bench import Bench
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


def real_time_bench(seconds: float, directory: Path) -> dict:
    """The bench as a user runs it, in real time: `stewart-relay` on 127.0.0.1, `firmware_sim`
    and `stewart-host run --camera sim:T --log`, each its own process (vision in the host's
    child process), started and stopped by harness.bench (a process that does not end on
    SIGINT is killed). SYNC periods from the CAN log, over the closed-loop motion (first to
    last setpoint); vision rate from the telemetry."""
    true_path = directory / "true.yaml"
    save_geometry(perturbed_geometry(load_geometry(paper_rig()), seed=0), true_path)
    with Bench(directory / "bench") as bench:
        bench.start_bus()
        bench.start_firmware()
        host = subprocess.run(
            [
                sys.executable,
                "-m",
                "host",
                "run",
                "--interface",
                "remote",
                "--can",
                bench.url,
                "--geometry",
                str(paper_rig()),
                "--cameras",
                str(paper_cameras()),
                "--camera",
                f"sim:{true_path}",
                "--pose",
                "0.03,0,0.01,0,0,0.02",
                "--hold",
                str(seconds),
                "--log",
                str(directory / "log"),
                "--json",
            ],
            check=False,
            cwd=ROOT,
            env=dict(os.environ, PYTHONPATH=str(ROOT)),
            capture_output=True,
            text=True,
            timeout=120 + seconds,
        )
    if host.returncode != 0:
        return {
            "error": host.stderr.strip().splitlines()[-1]
            if host.stderr.strip()
            else f"exit {host.returncode}"
        }
    run_directory = next((directory / "log").iterdir())
    codec = default_codec()
    sync_id, setpoint_ids = codec.frame_id("sync"), {codec.frame_id("setpoint", n) for n in range(1, 7)}
    frames = list(can.LogReader(str(run_directory / "can.log")))
    moving = [m.timestamp for m in frames if m.arbitration_id in setpoint_ids]
    syncs = [
        m.timestamp for m in frames if m.arbitration_id == sync_id and moving[0] <= m.timestamp <= moving[-1]
    ]
    telemetry = read_telemetry(run_directory / "telemetry.csv")
    measured = int(np.isfinite(telemetry["measured_x_m"]).sum())
    return {
        "periods": np.diff(syncs) * 1e3,
        "vision_hz": measured / telemetry["t_s"][-1],
        "report": json.loads(host.stdout),
    }


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's waited-for children so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def sim_command(tree: Path, world_flag: bool) -> dict:
    """`stewart-host sim` (both runs, with plots, as a user runs it) on the code of `tree`, as
    a subprocess: its wall and CPU time (s) and its summary.json, or {"error": its last line
    on stderr} when it fails. `world_flag`: pass `--world ideal` (commits before the flag
    existed have no other world than the ideal one)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    found = subprocess.run(
        [sys.executable, "-c", "import host; print(host.__file__)"],
        cwd=tree,
        env=env,
        check=False,
        capture_output=True,
        text=True,
    ).stdout.strip()
    if not found or not Path(found).resolve().is_relative_to(Path(tree).resolve()):
        return {"error": f"{tree}: its host package is not the one imported ({found or 'none found'})"}
    with tempfile.TemporaryDirectory() as out:
        command = [
            sys.executable,
            "-m",
            "host",
            "sim",
            *(["--world", "ideal"] if world_flag else []),
            "--out",
            out,
        ]
        cpu, started = _children_cpu(), time.perf_counter()
        done = subprocess.run(
            command,
            cwd=tree,
            env=env,
            check=False,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            timeout=600,
        )
        wall, cpu = time.perf_counter() - started, _children_cpu() - cpu
        if done.returncode != 0:
            lines = done.stderr.strip().splitlines()
            return {"error": f"{tree}: exit {done.returncode}: {lines[-1] if lines else 'no output'}"}
        summary = json.loads(next(Path(out).glob("*/summary.json")).read_text(encoding="utf-8"))
    return {"wall": wall, "cpu": cpu, "summary": summary}


def sim_side_by_side(rounds: int) -> None:
    """`stewart-host sim --world ideal` here against the same command on BASELINE, alternately
    `rounds` times each: best wall and CPU time of each, and how far Table 1 differs between runs."""
    baseline_tree = checkout(BASELINE)
    now, then = [], []
    for _ in range(rounds):
        now.append(sim_command(ROOT, world_flag=True))
        then.append(sim_command(baseline_tree, world_flag=False))
    failed = [run["error"] for run in now + then if "error" in run]
    if failed:
        print(f"stewart-host sim against the baseline: a run failed: {failed[0]}")
        return
    print_comparison(
        f"stewart-host sim --world ideal (42 s simulated, plots), subprocess, best of {rounds} "
        "alternating (goal now/baseline <= 0.5x)",
        [
            (f"{name} time (s)", min(r[key] for r in then), min(r[key] for r in now), ".1f")
            for name, key in (("wall", "wall"), ("CPU", "cpu"))
        ],
    )
    print(
        f"  Table 1 errors, largest relative difference from this tree's first run: its other runs "
        f"{_table1_difference(now[0], now[1:]):.1e}, the baseline's {_table1_difference(now[0], then):.1e} "
        "(the baseline's firmware_sim and host differ)"
    )


def _table1_difference(reference: dict, runs: list[dict]) -> float:
    """The largest relative difference of any Table 1 error (open and closed loop, per axis)
    of `runs` from the `reference` run's (sim_command results)."""
    first = reference["summary"]
    return max(
        (
            abs(run["summary"][loop][axis] / first[loop][axis] - 1.0)
            for run in runs
            for loop in ("open_loop", "closed_loop")
            for axis in first[loop]
        ),
        default=0.0,
    )


def run(quick: bool = False) -> None:
    sim_side_by_side(1 if quick else 2)
    print()
    nominal, cameras = load_geometry(paper_rig()), load_cameras(paper_cameras())
    duration = 8.0 if quick else 20.0
    with tempfile.TemporaryDirectory() as directory:
        started = time.perf_counter()
        result = run_experiment(
            nominal,
            Truth(perturbed_geometry(nominal, 0), cameras),
            cameras,
            Path(directory),
            seed=0,
            settings=ExperimentSettings(duration=duration, plots=False),
        )
        wall = time.perf_counter() - started
        load, syncs = measured_bus_load(Path(directory) / "can.log")
    print(format_table1(result.table))
    print()
    print_table(
        "Simulation speed (stewart-host sim --world ideal: both runs, lockstep, vision at 50 Hz)",
        ("figure", "measured", "goal"),
        [
            ("simulated time", f"{result.simulated_time:.0f} s", ""),
            ("wall time", f"{wall:.1f} s", "< 60 s"),
            ("real-time factor", f"{result.simulated_time / wall:.2f}x", ""),
            ("vision measurements", f"{sum(result.measurements.values())}", ""),
        ],
    )
    print_table(
        "Bus load measured from the run's CAN log (worst-case bit stuffing, 1 Mbit/s)",
        ("figure", "measured", "SPEC.md budget"),
        [("SYNC periods logged", syncs, ""), ("bus load", f"{load * 100:.1f} %", f"<= {BUDGET * 100:.0f} %")],
    )
    seconds = 3.0 if quick else 10.0
    with tempfile.TemporaryDirectory() as directory:
        rt = real_time_bench(seconds, Path(directory))
    title = (
        f"Real time: firmware_sim and stewart-host run as processes on a python-can-remote bus, "
        f"{seconds:.0f} s closed-loop hold, simulated cameras at 50 Hz"
    )
    if "error" in rt:
        print(f"{title}\n  the run failed: {rt['error']}")
        return
    p = rt["periods"]
    print_table(
        title,
        ("figure", "measured", "goal"),
        [
            ("SYNC period mean", f"{p.mean():.3f} ms", "5.000 ms (200 Hz)"),
            (
                "SYNC period std / p99 / max",
                f"{p.std():.3f} / {np.percentile(p, 99):.3f} / {p.max():.3f} ms",
                "< 15 ms (node setpoint watchdog)",
            ),
            ("vision measurements", f"{rt['vision_hz']:.1f} Hz", ">= 30 Hz"),
        ],
    )
