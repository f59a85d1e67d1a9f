"""Trajectory costs against the 200 Hz SYNC loop's 5 ms period: sampling one pose, a whole
run vectorised, and the motion check that runs before the first frame, beside the motion
check as it was (one check_pose per sample) measured in the same run.

Goal: check_motion of a 1.25 s point-to-point move within 50 ms (a controller plans and
checks a move per interactive command)."""

from __future__ import annotations

import time
from pathlib import Path
from unittest import mock

import numpy as np

from benchmarks.timing import paired_per_call_seconds
from host.geometry import load_geometry
from host.reach import Reach, Reachability
from host.trajectory import (
    check_motion,
    load_trajectory,
    paper_trajectory,
    point_to_point,
)
from host.workspace import WorkspaceLimits, check_pose

ROOT = Path(__file__).resolve().parents[1]


def naive_check_trajectory(geometry, poses, limits=WorkspaceLimits()):
    """The baseline, frozen: the workspace check before vectorising — leg lengths batched,
    then check_pose (cones, one condition number) sample by sample up to the first bad one."""
    from host.kinematics import leg_lengths_batch

    lengths = leg_lengths_batch(geometry, poses)
    bad = np.flatnonzero(
        np.any((lengths < geometry.leg_length_min) | (lengths > geometry.leg_length_max), axis=1)
    )
    first_bad = int(bad[0]) if bad.size else len(poses)
    for index in range(first_bad):
        found = check_pose(geometry, poses[index], limits)
        if found:
            return index, found
    if bad.size:
        return first_bad, check_pose(geometry, poses[first_bad], limits)
    return None


def _naive_check_path(model: Reachability, poses):
    found = naive_check_trajectory(model.geometry, poses, model.workspace)
    return None if found is None else (found[0], Reach(tuple(found[1])))


def _check_motion_before(geometry, trajectory) -> None:
    """check_motion with the frozen per-sample workspace check in place of today's."""
    with mock.patch.object(Reachability, "check_path", _naive_check_path):
        check_motion(geometry, trajectory)


def _per_call(function, repeat: int) -> float:
    started = time.perf_counter()
    for _ in range(repeat):
        function()
    return (time.perf_counter() - started) / repeat


def run(quick: bool) -> None:
    geometry = load_geometry(ROOT / "examples" / "paper-rig.yaml")
    repeat = 200 if quick else 2000
    rounds = 2 if quick else 5
    cases = [
        ("move 1.25 s (trapezoid)", point_to_point(np.zeros(6), [0.05, 0.02, 0.01, 0.02, 0, 0.03])),
        ("paper trajectory (20 s)", paper_trajectory()),
        ("S-curve move 100 mm", point_to_point(np.zeros(6), [0.1, 0, 0.02, 0, 0, 0.05], profile="scurve")),
        ("waypoints CSV", load_trajectory(ROOT / "examples" / "trajectory-waypoints.csv")),
        ("moves YAML", load_trajectory(ROOT / "examples" / "trajectory-moves.yaml")),
    ]
    print(
        f"reference: one SYNC period at 200 Hz = 5000 us; check_motion and before: best of {rounds}, alternating"
    )
    print(
        f"{'trajectory':<26} {'duration':>8} {'sample(t) us':>13} {'sample_many 200 Hz':>19} "
        f"{'check_motion':>13} {'before':>9} {'ratio':>7}"
    )
    for name, trajectory in cases:
        one = _per_call(lambda: trajectory.sample(trajectory.duration * 0.37), repeat)
        times = np.arange(int(trajectory.duration * 200) + 1) / 200
        many = _per_call(lambda: trajectory.sample_many(times), max(5, repeat // 100))
        check, before = paired_per_call_seconds(
            lambda: check_motion(geometry, trajectory),
            lambda: _check_motion_before(geometry, trajectory),
            1,
            rounds,
        )
        print(
            f"{name:<26} {trajectory.duration:>6.2f} s {one * 1e6:>13.1f} {many * 1e3:>16.2f} ms "
            f"{check * 1e3:>10.1f} ms {before * 1e3:>6.1f} ms {before / check:>6.1f}x"
        )
