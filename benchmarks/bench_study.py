"""stewart-study measured (docs/study.md):

1. What one sample costs: wall and CPU time of run_sample in this process, the lab world's
   study (examples/study-lab-tolerances.yaml) at the paper's 20 s.
2. Scaling: samples per minute of `stewart-study` with 1 and 2 local workers on the same
   samples (the goal: 2 workers at least 1.7x one on a 2-core machine), the whole program as
   a user runs it (start-up, spawning the workers and the summary included).
3. The lab world's study: which tolerance matters most, from the example's samples (100;
   `--quick`: 8 and the trajectory in 7 s); the closed loop's percentiles and the sensitivity
   of its 3D error. $STEWART_BENCH_DIR (else a temporary folder) keeps the study's folder.

`--quick`: the trajectory in 7 s, 4 samples for the scaling, 8 for the study."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from benchmarks.timing import print_table
from harness.processes import REPO, run_module
from stewart_study.sample import load_setup, run_sample
from stewart_study.spec import load_spec

EXAMPLE = REPO / "examples" / "study-lab-tolerances.yaml"
TIMEOUT = 6 * 3600.0


def one_sample(duration: float, samples: int) -> None:
    setup = load_setup(load_spec(EXAMPLE).with_overrides(duration=duration))
    rows = []
    for k in range(samples):
        wall, cpu = time.perf_counter(), time.process_time()
        row = run_sample(setup, k)
        rows.append(
            (k, f"{time.perf_counter() - wall:.1f}", f"{time.process_time() - cpu:.1f}", row["failed"] or "-")
        )
    print_table(
        f"1. One sample of the lab study in this process (the trajectory in {duration:g} s, open and closed loop)",
        ("sample", "wall s", "CPU s", "failed"),
        rows,
    )


def study(out: Path, samples: int, duration: float, *options: str) -> tuple[float, dict]:
    """(wall s, summary) of `stewart-study EXAMPLE --out out` as a user runs it, `out` made anew."""
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    done = run_module(
        "stewart_study", str(EXAMPLE), "--out", str(out), "--samples", str(samples),
        "--duration", repr(duration), "--json", *options, timeout=TIMEOUT,
    )  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(done.stderr.strip().splitlines()[-1])
    return time.perf_counter() - started, json.loads(done.stdout)


def scaling(folder: Path, samples: int, duration: float) -> None:
    rows, rates = [], {}
    for workers in (1, 2):
        wall, _ = study(folder / f"scaling-{workers}", samples, duration, "--workers", str(workers))
        rates[workers] = samples / wall * 60.0
        rows.append(
            (workers, samples, f"{wall:.0f}", f"{rates[workers]:.2f}", f"{rates[workers] / rates[1]:.2f}")
        )
    print_table(
        f"2. Samples per minute with local workers (the trajectory in {duration:g} s; goal: 2 workers >= 1.7x one)",
        ("workers", "samples", "wall s", "samples/min", "x one"),
        rows,
    )


def lab_study(folder: Path, samples: int, duration: float) -> None:
    wall, summary = study(folder / "lab", samples, duration)
    closed = [
        (name, *(f"{summary['percentiles'][name][key] * 1e3:.4f}" for key in ("p50", "p95", "worst")))
        for name in summary["percentiles"]
        if name.startswith("closed")
    ]
    print_table(
        f"3. The lab study, {summary['completed']} samples ({summary['failed']} failed), the trajectory in "
        f"{duration:g} s, {wall / 60:.1f} min on the machine's cores: the closed loop's error (mm, mrad)",
        ("error", "p50", "p95", "worst"),
        closed,
    )
    sensitivity = summary["sensitivity"]["closed_3d"]
    ranked = sorted(
        (name for name in sensitivity if name != "r2"), key=lambda n: -sensitivity[n]["first_order"]
    )
    print_table(
        f"   what explains closed_3d (linear model R² {sensitivity['r2']:.2f})",
        ("parameter", "first-order index", "SRC"),
        [
            (name, f"{sensitivity[name]['first_order']:.3f}", f"{sensitivity[name]['src'] or 0.0:+.3f}")
            for name in ranked
        ],
    )
    print(f"   study folder: {folder / 'lab'}")


def run(quick: bool = False) -> None:
    duration = 7.0 if quick else 20.0
    keep = os.environ.get("STEWART_BENCH_DIR")
    with tempfile.TemporaryDirectory(prefix="bench-study-") as scratch:
        folder = Path(keep) / "study" if keep else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        one_sample(duration, 1 if quick else 3)
        scaling(folder, 4 if quick else 8, duration)
        lab_study(folder, 8 if quick else 100, duration)
