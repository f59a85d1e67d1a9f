"""Kinematics speed: IK single and batched, FK warm-started and from home, each beside a
naive per-leg pure-Python implementation measured in the same run.

Goals: IK single <= 10 µs; batched >= 1 000 000 poses/s; FK <= 100 µs per
warm-started solve in <= 5 iterations to 1e-12 m."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from benchmarks.timing import per_call_seconds, print_table
from host.geometry import load_geometry
from host.kinematics import forward_kinematics, leg_lengths, leg_lengths_batch

RIG = Path(__file__).resolve().parents[1] / "examples" / "paper-rig.yaml"
LIMITS = np.array([0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])


def naive_leg_lengths(base, platform, home_height, pose):
    """Eq. (7) leg by leg in plain Python lists: the baseline."""
    x, y, z, a, b, t = pose
    ca, sa, cb, sb, ct, st = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(t), math.sin(t)
    r = [[ct * cb, ct * sb * sa - st * ca, st * sa + ct * sb * ca],
         [st * cb, ct * ca + st * sb * sa, st * sb * ca - ct * sa],
         [-sb, cb * sa, cb * ca]]
    out = []
    for (bx, by, bz), (px, py, pz) in zip(base, platform):
        lx = r[0][0] * px + r[0][1] * py + r[0][2] * pz + x - bx
        ly = r[1][0] * px + r[1][1] * py + r[1][2] * pz + y - by
        lz = r[2][0] * px + r[2][1] * py + r[2][2] * pz + z + home_height - bz
        out.append(math.sqrt(lx * lx + ly * ly + lz * lz))
    return out


def naive_fk(base, platform, home_height, target, guess, tolerance=1e-12):
    """Newton-Raphson with a finite-difference Jacobian on the naive IK: the FK baseline."""
    pose = list(guess)
    for iteration in range(50):
        current = naive_leg_lengths(base, platform, home_height, pose)
        error = [c - t for c, t in zip(current, target)]
        if max(abs(e) for e in error) <= tolerance:
            return pose, iteration
        jac = np.empty((6, 6))
        for k in range(6):
            shifted = list(pose)
            shifted[k] += 1e-7
            jac[:, k] = (np.array(naive_leg_lengths(base, platform, home_height, shifted)) - current) / 1e-7
        pose = list(np.array(pose) - np.linalg.solve(jac, error))
    return pose, 50


def run(quick: bool = False) -> None:
    geometry = load_geometry(RIG)
    rng = np.random.default_rng(0)
    poses = rng.uniform(-1, 1, (100_000, 6)) * LIMITS
    pose = poses[0]
    base, platform, h = geometry.base_joints.tolist(), geometry.platform_joints.tolist(), geometry.home_height
    calls = 2_000 if quick else 20_000

    ik_single = per_call_seconds(lambda: leg_lengths(geometry, pose), calls)
    ik_naive = per_call_seconds(lambda: naive_leg_lengths(base, platform, h, pose), calls)
    batch_time = per_call_seconds(lambda: leg_lengths_batch(geometry, poses), 1, repeats=3 if quick else 10)
    naive_batch = per_call_seconds(lambda: [naive_leg_lengths(base, platform, h, p) for p in poses[:10_000]], 1, 1) * 10

    targets = leg_lengths_batch(geometry, poses[:200])
    neighbours = poses[:200] + rng.uniform(-1, 1, (200, 6)) * 0.001
    warm = [forward_kinematics(geometry, l, g) for l, g in zip(targets, neighbours)]
    home = [forward_kinematics(geometry, l) for l in targets]
    fk_calls = 50 if quick else 200
    fk_warm = per_call_seconds(lambda: [forward_kinematics(geometry, l, g) for l, g in zip(targets[:fk_calls], neighbours)], 1) / fk_calls
    fk_home = per_call_seconds(lambda: [forward_kinematics(geometry, l) for l in targets[:fk_calls]], 1) / fk_calls
    naive_warm = per_call_seconds(
        lambda: [naive_fk(base, platform, h, l, g) for l, g in zip(targets[:50], neighbours)], 1, 2) / 50

    print_table(
        "Inverse kinematics (paper rig, poses uniform in the paper's workspace)",
        ("case", "this code", "naive pure Python", "goal"),
        [
            ("IK single call", f"{ik_single * 1e6:.1f} µs", f"{ik_naive * 1e6:.1f} µs", "<= 10 µs"),
            ("IK batched, N = 100 000", f"{len(poses) / batch_time / 1e6:.2f} M poses/s",
             f"{1 / naive_batch * 1e5 / 1e6:.3f} M poses/s", ">= 1 M poses/s"),
        ],
    )
    print_table(
        "Forward kinematics (Newton-Raphson, analytic Jacobian, tolerance 1e-12 m)",
        ("start", "time per solve", "iterations (mean / max)", "naive (FD Jacobian)", "goal"),
        [
            ("warm, 1 mm / 1 mrad away", f"{fk_warm * 1e6:.0f} µs",
             f"{np.mean([s.iterations for s in warm]):.1f} / {max(s.iterations for s in warm)}",
             f"{naive_warm * 1e6:.0f} µs", "<= 100 µs, <= 5 it"),
            ("from home", f"{fk_home * 1e6:.0f} µs",
             f"{np.mean([s.iterations for s in home]):.1f} / {max(s.iterations for s in home)}", "", ""),
        ],
    )
