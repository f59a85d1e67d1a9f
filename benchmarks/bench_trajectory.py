"""Trajectory costs against the 200 Hz SYNC loop's 5 ms period: sampling one pose, a whole
run vectorised, and the motion check that runs before the first frame."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from host.geometry import load_geometry
from host.trajectory import (
    check_motion,
    load_trajectory,
    paper_trajectory,
    point_to_point,
)

ROOT = Path(__file__).resolve().parents[1]


def _per_call(function, repeat: int) -> float:
    started = time.perf_counter()
    for _ in range(repeat):
        function()
    return (time.perf_counter() - started) / repeat


def run(quick: bool) -> None:
    geometry = load_geometry(ROOT / "examples" / "paper-rig.yaml")
    repeat = 200 if quick else 2000
    cases = [
        ("paper trajectory (20 s)", paper_trajectory()),
        ("S-curve move 100 mm", point_to_point(np.zeros(6), [0.1, 0, 0.02, 0, 0, 0.05], profile="scurve")),
        ("waypoints CSV", load_trajectory(ROOT / "examples" / "trajectory-waypoints.csv")),
        ("moves YAML", load_trajectory(ROOT / "examples" / "trajectory-moves.yaml")),
    ]
    print("reference: one SYNC period at 200 Hz = 5000 us")
    print(f"{'trajectory':<26} {'sample(t) us':>13} {'sample_many 200 Hz':>19} {'check_motion':>13}")
    for name, trajectory in cases:
        one = _per_call(lambda: trajectory.sample(trajectory.duration * 0.37), repeat)
        times = np.arange(int(trajectory.duration * 200) + 1) / 200
        many = _per_call(lambda: trajectory.sample_many(times), max(5, repeat // 100))
        check = _per_call(lambda: check_motion(geometry, trajectory), 1 if quick else 3)
        print(f"{name:<26} {one * 1e6:>13.1f} {many * 1e3:>15.2f} ms {check * 1e3:>10.0f} ms")
