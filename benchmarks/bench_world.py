"""The tolerance budget: the closed loop's TRUE error (`stewart-host sim`'s Table 1, closed
loop) on the paper's trajectory in the ideal world with ONE imperfection added at a time: each
component of a board calibration's error (the host's cameras off the true ones), the cameras'
latency, trigger skew and exposure (motion blur), a mount's drift and the legs' warming. A rig
builder reads off what camera calibration and timing the accuracy goal (0.1 mm) needs.

Calibration errors are seeded draws within ± the bound (host.sim.rig.perturbed_cameras: the
principal points, each camera's turn about its centre, the focal lengths, the right camera
along the baseline). Errors in mm and mrad, mean absolute over the trajectory, as Table 1.
`--quick`: the trajectory in 7 s instead of 20."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.timing import print_table
from host.geometry import load_geometry
from host.packaged import paper_cameras, paper_rig
from host.sim.experiment import ExperimentSettings, run_experiment
from host.sim.rig import perturbed_cameras, perturbed_geometry
from host.sim.world import CameraBehaviour, LegWarming, Truth
from host.vision.cameras import load_cameras

HOUR = 3600.0
#: (what, host-camera errors for perturbed_cameras, camera behaviour changes, truth changes)
IMPERFECTIONS = (
    ("none (the ideal world)", {}, {}, {}),
    ("principal points ±0.5 px", {"principal": 0.5}, {}, {}),
    ("camera rotation ±0.2 mrad", {"rotation": 0.2e-3}, {}, {}),
    ("focal lengths ±0.1 %", {"focal": 1e-3}, {}, {}),
    ("baseline ±0.1 mm", {"baseline": 1e-4}, {}, {}),
    ("all four together", {"principal": 0.5, "rotation": 0.2e-3, "focal": 1e-3, "baseline": 1e-4}, {}, {}),
    ("latency 20 ms", {}, {"latency": 0.020}, {}),
    ("latency 40 ms", {}, {"latency": 0.040}, {}),
    ("latency 80 ms", {}, {"latency": 0.080}, {}),
    ("trigger skew 1 ms", {}, {"skew": 0.001, "latency": 0.001}, {}),
    ("trigger skew 5 ms", {}, {"skew": 0.005, "latency": 0.005}, {}),
    ("exposure 4 ms (blur)", {}, {"exposure": 0.004, "latency": 0.002}, {}),
    ("exposure 20 ms (blur)", {}, {"exposure": 0.020, "latency": 0.010}, {}),
    ("mount drift 0.05 mrad/h, 1 h on", {}, {"mount_drift": (0.05e-3 / HOUR, 0.05e-3 / HOUR)}, {"since_calibration": HOUR}),
    ("mount drift 0.2 mrad/h, 1 h on", {}, {"mount_drift": (0.2e-3 / HOUR, 0.2e-3 / HOUR)}, {"since_calibration": HOUR}),
    ("legs warming 5 K/h, 1 h on", {}, {}, {"legs": LegWarming(warming=5.0 / HOUR), "since_calibration": HOUR}),
)


def closed_loop_error(nominal, truth: Truth, host_cameras, duration: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(closed-loop mean |error| per axis, open-loop, wall s) of one simulated run."""
    with tempfile.TemporaryDirectory() as folder:
        result = run_experiment(nominal, truth, host_cameras, Path(folder), seed=0,
                                settings=ExperimentSettings(duration=duration, plots=False))
    return result.table.closed_errors, result.table.open_errors, result.wall_time


def run(quick: bool = False) -> None:
    nominal, cameras = load_geometry(paper_rig()), load_cameras(paper_cameras())
    true_geometry = perturbed_geometry(nominal, 0)
    duration = 7.0 if quick else 20.0
    rows = []
    for what, calibration, behaviour, truth_changes in IMPERFECTIONS:
        host = cameras
        if calibration:
            bounds = {"principal": 0.0, "rotation": 0.0, "focal": 0.0, "baseline": 0.0, **calibration}
            host = perturbed_cameras(cameras, 0, **bounds)
        truth = replace(Truth(true_geometry, cameras, replace(CameraBehaviour(), **behaviour)), **truth_changes)
        closed, opened, wall = closed_loop_error(nominal, truth, host, duration)
        rows.append((what, *(f"{e * 1e3:.3f}" for e in closed), f"{np.linalg.norm(closed[:3]) * 1e3:.3f}",
                     f"{np.linalg.norm(opened[:3]) * 1e3:.2f}", f"{wall:.0f}"))
    print_table(f"Closed-loop TRUE error with one imperfection (the paper's trajectory in {duration:g} s, "
                "ideal world at 50 Hz otherwise; mm and mrad, mean absolute)",
                ("imperfection", "x", "y", "z", "alpha", "beta", "theta", "|xyz|", "open |xyz|", "wall s"), rows)
