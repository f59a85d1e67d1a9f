"""Self-calibration end to end in simulation (calibration/selfcal.py, the chain of
docs/calibration.md) on the lab world over five seeds of the rig's manufacturing errors and
of the host's starting calibration: the TRUE pose error after each step, absolute (the
zero-pose base-frame convention, the truth expressed in it) and relative (the motion from
home), mean absolute per axis over the paper's trajectory, then the mean and the worst over
the seeds.

Two cases: the usual board calibration (render-board, stereo, register --sim) then collect and
bundle; and bundle started from the true cameras with a good board calibration's errors
(principal point 0.5 px, each camera turned 0.2 mrad, focal 0.1 %, baseline 0.1 mm), no board
step at all. Goals, after the whole chain, closed loop: relative <= 0.1 mm and 0.2 mrad,
absolute <= 0.2 mm and 0.4 mrad per axis (the paper: 0.6-2.1 mm, 0.9-5.9 mrad); bundle's
reprojection RMS at the image noise (<= 0.05 px), its hold-out within 20 % of it (both RMS
corrected for their degrees of freedom: the raw ratio of a correct model is about +18 % for 40
poses, docs/calibration.md), a 40-pose fit (with its hold-out fit) under 60 s. `--quick`: one
seed."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.timing import print_table
from calibration.selfcal import ChainSettings, run_chain

SEEDS = range(5)
CASES = (
    ("board calibration, then collect + bundle", ChainSettings()),
    ("bundle from cameras with board-calibration errors, no board step", ChainSettings(board=False)),
)
AXES = ("x", "y", "z", "alpha", "beta", "theta")


def _progress(message: str) -> None:
    print(f"  [{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def chains(settings: ChainSettings, seeds) -> list:
    """(seed, ChainResult, wall s) of the chain for each seed."""
    done = []
    for seed in seeds:
        _progress(f"seed {seed}: chain starts")
        with tempfile.TemporaryDirectory() as folder:
            started = time.perf_counter()
            result = run_chain(
                "lab",
                seed,
                Path(folder),
                settings,
                log=lambda message, seed=seed: _progress(f"seed {seed}: {message}"),
            )
            done.append((seed, result, time.perf_counter() - started))
    return done


def _figures(values: list) -> list[str]:
    """mean/worst per axis (mm, mrad) of a list of (6,) arrays."""
    stacked = np.array(values) * 1e3
    return [f"{m:.3f}/{w:.3f}" for m, w in zip(stacked.mean(axis=0), stacked.max(axis=0))]


def report(label: str, done: list) -> None:
    """The per-step truth table and the bundle table of one case."""
    rows = []
    first = done[0][1]
    stages = [(f"model: {name}", lambda r, name=name: r.models[name]) for name in first.models]
    stages += [
        (f"closed loop: {name} files", lambda r, name=name: r.closed_loop[name]) for name in first.closed_loop
    ]
    for name, pick in stages:
        for kind in ("absolute", "relative"):
            values = [getattr(pick(result), kind) for _, result, _ in done]
            if values[0] is not None:
                rows.append((name, kind, *_figures(values)))
    print_table(
        f"lab world, {label}: TRUE pose error, mean absolute per axis over the paper's trajectory "
        f"(models: {first.models[next(iter(first.models))].samples} poses rendered noise-free, measured as the "
        "host does; closed loop: "
        f"stewart-host sim), mean/worst over seeds {', '.join(str(s) for s, _, _ in done)}; mm and mrad; goals "
        "after the chain, closed loop: relative <= 0.1 mm / 0.2 mrad, absolute <= 0.2 mm / 0.4 mrad",
        ("step", "error", *AXES),
        rows,
    )
    bundle_rows = [
        (
            seed,
            f"{r.bundle['rms_px_before']:.4f}",
            f"{r.bundle['rms_px_after']:.4f}",
            f"{r.bundle['rms_holdout_px_after']:.4f}",
            f"{100 * (r.bundle['rms_holdout_px_after'] / r.bundle['rms_px_after'] - 1):+.0f}",
            f"{r.bundle['rms_px_after_dof']:.4f}",
            f"{r.bundle['rms_holdout_px_after_dof']:.4f}",
            f"{100 * (r.bundle['rms_holdout_px_after_dof'] / r.bundle['rms_px_after_dof'] - 1):+.0f}",
            f"{r.bundle['sigma0']:.2f}",
            f"{r.bundle['condition_number']:.2g}",
            f"{r.bundle['seconds']:.1f}",
            f"{wall:.0f}",
        )
        for seed, r, wall in done
    ]
    print_table(
        f"bundle in that chain ({done[0][1].bundle['poses']} poses rendered and measured by the host's vision); "
        "goals: rms after <= 0.05 px, hold-out within 20 % (of the degrees-of-freedom-corrected figures, "
        "'dof': docs/calibration.md), fit < 60 s",
        (
            "seed",
            "rms before [px]",
            "rms after [px]",
            "held-out [px]",
            "held-out vs after [%]",
            "after, dof [px]",
            "held-out, dof [px]",
            "held-out vs after, dof [%]",
            "sigma0",
            "condition",
            "fit [s]",
            "chain wall [s]",
        ),
        bundle_rows,
    )


def run(quick: bool = False) -> None:
    seeds = range(1) if quick else SEEDS
    print(f"load average at the start {os.getloadavg()[0]:.2f}")
    for label, settings in CASES:
        report(label, chains(settings, seeds))
        print()
