"""The vision correction on rigs further from their model than the old 10 mm / 10 mrad cap
(issue 25): the limits a tolerance sets, the issue's bench, and what checking every point
costs the control loop.

1. The correction a rig within ±2 mm can need (host.loop.correction_limits.largest_correction)
   at home, over the paper trajectory and over the reachable workspace.
2. The issue's bench: `stewart-host run --lockstep` against `firmware_sim --lockstep` over
   `stewart-relay` (harness/bench.py), the nominal paper rig, cameras exact, true rigs with
   normal errors (sigma 2 and 5 mm, host.sim.rig.perturbed_geometry(normal=True)) on every
   joint coordinate and leg zero, to the pose 60, -40, 20 mm, 2, -3, 4 deg, held 4 s: the TRUE
   error (forward kinematics of the true rig on the extensions the legs report) open and
   closed loop, with the default limits and with the old cap (--max-correction 0.01,0.01).
3. The loop's work per point sent (ClosedLoop.setpoints_for: correction, IK, and now the
   checks of every limit) on this checkout and on the commit before the change.

Goals (issue 25): the 2 mm rig ends within 0.3 mm / 0.5 mrad of the target; the 5 mm rig gets
there or says why not; a limited correction is never silent."""

from __future__ import annotations

import itertools
import json
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.baseline import measure, print_comparison, side_by_side
from benchmarks.timing import per_call_seconds, print_table
from harness.bench import GEOMETRY, Bench, load_average

#: The issue's pose: 60, -40, 20 mm; 2, -3, 4 degrees.
POSE = (0.06, -0.04, 0.02, *np.radians([2.0, -3.0, 4.0]).tolist())
RIGS = ((0.002, 4), (0.005, 4), (0.005, 26))  # (sigma m, seed)
TOLERANCE = 0.002
#: The commit issue 25's correction work started from: the loop before every point was checked.
BEFORE = "82b596982bd4c1bc3d0f17736b82e73eb943d345"


def limits_table() -> None:
    from host.geometry import load_geometry
    from host.kinematics import condition_numbers, leg_lengths_batch
    from host.loop.correction_limits import largest_correction
    from host.reach import limits
    from host.trajectory import paper_trajectory

    geometry = load_geometry(GEOMETRY)
    travel = [limits(geometry, axis, np.zeros(6)) for axis in range(6)]
    fractions = np.array(list(itertools.product((-1.0, -0.5, 0.0, 0.5, 1.0), repeat=6)))
    grid = np.where(fractions < 0, -fractions * [t.low for t in travel], fractions * [t.high for t in travel])
    lengths = leg_lengths_batch(geometry, grid)
    reachable = np.all((lengths >= geometry.leg_length_min) & (lengths <= geometry.leg_length_max), axis=1)
    reachable &= condition_numbers(geometry, grid) <= 200
    paper = paper_trajectory().sample_many(np.linspace(0, 20, 2001))
    rows = []
    for name, poses in (
        ("home", np.zeros((1, 6))),
        ("the issue's pose", np.array([POSE])),
        ("the paper trajectory (2001 poses), largest", paper),
        (f"reachable workspace grid ({int(reachable.sum())} poses), median", grid[reachable]),
        ("reachable workspace grid, largest", grid[reachable]),
    ):
        need = largest_correction(geometry, poses) * TOLERANCE
        pick = np.median(need, axis=0) if "median" in name else need.max(axis=0)
        rows.append((name, f"{pick[0] * 1e3:.1f}", f"{pick[1] * 1e3:.1f}"))
    print_table(
        f"1. The largest correction a rig within ±{TOLERANCE * 1e3:g} mm can need (first order, exact over the "
        "tolerance box; the default limits are 1.5 times it at the pose commanded)",
        ("poses", "translation mm", "rotation mrad"),
        rows,
    )


def _true_error(true, outcome: dict) -> tuple[float, float]:
    from host.kinematics import forward_kinematics
    from host.loop.correction import pose_error

    reported = np.array(outcome["extensions"], dtype=float)
    reached = forward_kinematics(true, true.leg_length_at_zero + reported, guess=np.array(POSE)).pose
    error = pose_error(np.array(POSE), reached)
    return float(np.linalg.norm(error[:3])), float(np.linalg.norm(error[3:]))


def bench_table(quick: bool) -> None:
    from host.geometry import load_geometry, save_geometry
    from host.sim.rig import perturbed_geometry

    nominal = load_geometry(GEOMETRY)
    rows = []
    cases = [
        ("open loop", ("--open-loop",)),
        ("closed loop", ()),
        ("closed, the old cap", ("--max-correction", "0.01,0.01")),
    ]
    with tempfile.TemporaryDirectory() as folder:
        for sigma, seed in RIGS[:1] if quick else RIGS:
            true = perturbed_geometry(nominal, seed, sigma, normal=True)
            path = Path(folder) / f"true-{sigma}-{seed}.yaml"
            save_geometry(true, path)
            for label, options in cases:
                with Bench(Path(folder) / f"{sigma}-{seed}-{len(rows)}", true_geometry=path) as bench:
                    bench.start_bus()
                    bench.start_firmware(lockstep=True)
                    host = bench.start_host(
                        "--pose", ",".join(map(repr, POSE)), "--hold", "4", "--json", *options, lockstep=True
                    )
                    run = bench.finish_host(host, timeout=600)
                if run.status != 0:
                    rows.append((f"{sigma * 1e3:g} mm, seed {seed}", label, "-", "-", run.last_line[:90]))
                    continue
                outcome = json.loads(run.stdout)
                translation, rotation = _true_error(true, outcome)
                correction = outcome["correction"]
                said = "-"
                if correction is not None:
                    cut = [part for part, limited in correction["limited"].items() if limited]
                    said = f"LIMITED ({', '.join(cut)})" if cut else "not limited"
                rows.append(
                    (
                        f"{sigma * 1e3:g} mm, seed {seed}",
                        label,
                        f"{translation * 1e3:.3f}",
                        f"{rotation * 1e3:.3f}",
                        said,
                    )
                )
    print_table(
        f"2. The issue's bench (lockstep, relay; pose 60,-40,20 mm 2,-3,4 deg, hold 4 s): TRUE error ({load_average()})",
        ("rig (normal errors)", "run", "error mm", "error mrad", "the run says"),
        rows,
    )


def point_cost(closed: bool, calls: int, views: bool = False) -> float:
    """Seconds per ClosedLoop.setpoints_for at a corrected pose, at rest (no bus; `views`: with
    the cameras whose views each point is checked against, which the commit before lacks)."""
    from host.geometry import load_geometry
    from host.loop.closed_loop import ClosedLoop, LoopSettings
    from host.packaged import paper_cameras, paper_rig
    from host.vision.cameras import load_cameras

    geometry, settings = load_geometry(paper_rig()), LoopSettings(closed_loop=closed)
    if views:
        loop = ClosedLoop(None, geometry, None, settings=settings, cameras=load_cameras(paper_cameras()))
    else:
        loop = ClosedLoop(None, geometry, None, settings=settings)
    loop.corrector.update(np.zeros(6), [-0.001, 0, 0, 0.001, 0, 0])
    pose, velocity = np.array(POSE), np.zeros(6)

    return per_call_seconds(lambda: loop.setpoints_for(pose, velocity), calls)


def cost_table(quick: bool) -> None:
    base = BEFORE
    calls = 300 if quick else 3000
    rows = []
    for closed in (True, False):
        now, then = side_by_side(point_cost, closed, calls, rounds=1 if quick else 3, commit=base)
        rows.append(
            (f"one point, {'closed' if closed else 'open'} loop, µs", min(then) * 1e6, min(now) * 1e6, ".1f")
        )
    viewed = min(measure(point_cost, True, calls, True) for _ in range(1 if quick else 3))
    rows.append(("one point, closed loop, views checked (run, serve), µs", float("nan"), viewed * 1e6, ".1f"))
    print_comparison("3. The loop's work per point sent (best of the rounds)", rows, commit=base)


def run(quick: bool = False) -> None:
    limits_table()
    bench_table(quick)
    cost_table(quick)
