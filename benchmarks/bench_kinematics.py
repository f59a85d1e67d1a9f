"""Kinematics speed: IK single and batched, FK warm-started and from home, each beside its
naive baseline measured in the same run (alternating rounds, best of each), with the ratio.

The baselines are frozen here, so that a ratio means the same from one run to the next:

- IK single: `naive_leg_lengths`, eq. (7) leg by leg in pure Python, fed plain lists of
  floats (the joints and the pose as Python lists, not numpy arrays);
- IK batched: that loop over the poses, each a plain list;
- FK: `naive_fk`, Newton-Raphson on the Euler angles with a forward-difference Jacobian of
  the naive IK (step 1e-7), the step from numpy's solve, same tolerance (1e-12 m).

Goals: IK single (numpy in, numpy out) no slower than the naive loop on a list; batched
>= 15x the naive loop; FK warm-started (1 mm / 1 mrad away) >= 5x the naive FK in <= 3
iterations."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from benchmarks.timing import paired_per_call_seconds, per_call_seconds, print_table
from host.geometry import load_geometry
from host.kinematics import forward_kinematics, leg_lengths, leg_lengths_batch

RIG = Path(__file__).resolve().parents[1] / "examples" / "paper-rig.yaml"
LIMITS = np.array([0.15, 0.15, 0.05, math.radians(5), math.radians(5), math.radians(10)])
#: Forward-difference step of the naive FK's Jacobian (m, rad).
NAIVE_FD_STEP = 1e-7


def naive_leg_lengths(base, platform, home_height, pose):
    """Eq. (7) leg by leg in plain Python lists: the IK baseline. All arguments plain lists."""
    x, y, z, a, b, t = pose
    ca, sa, cb, sb, ct, st = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(t), math.sin(t)
    r = [
        [ct * cb, ct * sb * sa - st * ca, st * sa + ct * sb * ca],
        [st * cb, ct * ca + st * sb * sa, st * sb * ca - ct * sa],
        [-sb, cb * sa, cb * ca],
    ]
    out = []
    for (bx, by, bz), (px, py, pz) in zip(base, platform):
        lx = r[0][0] * px + r[0][1] * py + r[0][2] * pz + x - bx
        ly = r[1][0] * px + r[1][1] * py + r[1][2] * pz + y - by
        lz = r[2][0] * px + r[2][1] * py + r[2][2] * pz + z + home_height - bz
        out.append(math.sqrt(lx * lx + ly * ly + lz * lz))
    return out


def naive_fk(base, platform, home_height, target, guess, tolerance=1e-12, max_iterations=50):
    """The FK baseline: Newton-Raphson on (x, y, z, alpha, beta, theta) with a
    forward-difference Jacobian of naive_leg_lengths. Plain lists in; (pose, iterations) out."""
    pose = list(guess)
    for iteration in range(max_iterations + 1):
        current = naive_leg_lengths(base, platform, home_height, pose)
        error = [c - t for c, t in zip(current, target)]
        if max(abs(e) for e in error) <= tolerance:
            return pose, iteration
        columns = []
        for k in range(6):
            shifted = list(pose)
            shifted[k] += NAIVE_FD_STEP
            moved = naive_leg_lengths(base, platform, home_height, shifted)
            columns.append([(m - c) / NAIVE_FD_STEP for m, c in zip(moved, current)])
        step = np.linalg.solve(np.array(columns).T, error).tolist()
        pose = [p - s for p, s in zip(pose, step)]
    return pose, max_iterations


def _histogram(iterations) -> str:
    """'2: 180, 3: 20' — how many solves took each number of iterations."""
    return ", ".join(f"{k}: {n}" for k, n in sorted(Counter(iterations).items()))


def _ratio(baseline: float, ours: float) -> str:
    return f"{baseline / ours:.2f}x"


def run(quick: bool = False) -> None:
    geometry = load_geometry(RIG)
    rng = np.random.default_rng(0)
    poses = rng.uniform(-1, 1, (100_000, 6)) * LIMITS
    pose = poses[0]
    pose_list = pose.tolist()
    base, platform, h = geometry.base_joints.tolist(), geometry.platform_joints.tolist(), geometry.home_height
    calls = 2_000 if quick else 20_000
    naive_count = 2_000 if quick else 10_000
    naive_poses = poses[:naive_count].tolist()

    rounds = 3 if quick else 9
    ik_single, ik_naive = paired_per_call_seconds(
        lambda: leg_lengths(geometry, pose),
        lambda: naive_leg_lengths(base, platform, h, pose_list),
        calls,
        rounds,
    )
    batch_time, naive_batch = paired_per_call_seconds(
        lambda: leg_lengths_batch(geometry, poses),
        lambda: [naive_leg_lengths(base, platform, h, p) for p in naive_poses],
        1,
        rounds,
    )
    batch_time, naive_batch = batch_time / len(poses), naive_batch / naive_count

    solves = 50 if quick else 200
    targets = leg_lengths_batch(geometry, poses[:solves])
    neighbours = poses[:solves] + rng.uniform(-1, 1, (solves, 6)) * 0.001  # 1 mm / 1 mrad away
    warm = [forward_kinematics(geometry, lengths, g) for lengths, g in zip(targets, neighbours)]
    home = [forward_kinematics(geometry, lengths) for lengths in targets]
    fk_home = (
        per_call_seconds(lambda: [forward_kinematics(geometry, lengths) for lengths in targets], 1) / solves
    )
    target_lists, neighbour_lists = targets.tolist(), neighbours.tolist()
    naive_warm_runs = [
        naive_fk(base, platform, h, lengths, g) for lengths, g in zip(target_lists, neighbour_lists)
    ]
    fk_warm, naive_warm = paired_per_call_seconds(
        lambda: [forward_kinematics(geometry, lengths, g) for lengths, g in zip(targets, neighbours)],
        lambda: [
            naive_fk(base, platform, h, lengths, g) for lengths, g in zip(target_lists, neighbour_lists)
        ],
        1,
        rounds,
    )
    fk_warm, naive_warm = fk_warm / solves, naive_warm / solves

    print_table(
        "Inverse kinematics (paper rig, poses uniform in the paper's workspace)",
        ("case", "this code", "naive baseline", "ratio", "goal"),
        [
            (
                "IK single call (numpy in/out; baseline on a list)",
                f"{ik_single * 1e6:.2f} µs",
                f"{ik_naive * 1e6:.2f} µs",
                _ratio(ik_naive, ik_single),
                ">= 1x",
            ),
            (
                f"IK batched, N = {len(poses):,} (baseline N = {naive_count:,})",
                f"{1 / batch_time / 1e6:.2f} M poses/s",
                f"{1 / naive_batch / 1e6:.3f} M poses/s",
                _ratio(naive_batch, batch_time),
                ">= 15x",
            ),
        ],
    )
    print_table(
        f"Forward kinematics ({solves} solves, tolerance 1e-12 m; baseline: Newton, finite-difference Jacobian)",
        (
            "start",
            "this code",
            "iterations (count: solves)",
            "naive baseline",
            "baseline iterations",
            "ratio",
            "goal",
        ),
        [
            (
                "warm, 1 mm / 1 mrad away",
                f"{fk_warm * 1e6:.1f} µs",
                _histogram(s.iterations for s in warm),
                f"{naive_warm * 1e6:.1f} µs",
                _histogram(n for _, n in naive_warm_runs),
                _ratio(naive_warm, fk_warm),
                ">= 5x, <= 3 it",
            ),
            ("from home", f"{fk_home * 1e6:.1f} µs", _histogram(s.iterations for s in home), "", "", "", ""),
        ],
    )
