"""The simulated worlds measured (docs/world.md). Errors are the closed loop's TRUE error
(`stewart-host sim`'s Table 1, closed loop: mean absolute over the paper's trajectory, mm and
mrad).

1. The tolerance budget: the ideal world with ONE imperfection added at a time: each component
   of a board calibration's error (seeded draws within ± the bound, host.sim.rig.
   perturbed_cameras: the principal points, each camera's turn about its centre, the focal
   lengths, the right camera along the baseline), the cameras' latency, trigger skew (with and
   without the right image's own timestamp) and exposure (motion blur), a mount's drift and the
   legs' warming. A rig builder reads off what calibration and timing 0.1 mm needs.
2. The paper world, seeds 0-2, beside the paper's Table 1.
3. Latency at 12.5 Hz in the ideal world: 80 ms against none, per axis, against the goal
   (within 1.5x plus 0.01 mm / 0.02 mrad).
4. Stability without retuning: latencies 0-250 ms x frame rates 1-100 Hz at the default gain.
   A run is unstable when, over the trajectory's last quarter, its 3D error is above 0.5 mm
   RMS (a correction swinging between its limits or stuck on them; stable runs stay under
   0.2 mm) or its ripple above 0.1 mm RMS (the ripple: the 3D error minus its 1 s moving
   mean, what oscillates faster than about 1 Hz, not the rig's error along the trajectory).
5. The gain margin: the largest gain that stays stable at 50 Hz for a few latencies, for the
   delay-aware correction and for the plain integral (CorrectorSettings.delay_aware False),
   both with the constant model the discrete-time model describes (host.loop.margin), beside
   the model's; plotted to world-gain-margin.png ($STEWART_BENCH_DIR, else the current
   directory).

`--quick`: shorter trajectories, fewer seeds and grid points."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.timing import print_table
from host.geometry import load_geometry
from host.loop.correction import CorrectorSettings
from host.loop.link import CONTROL_PERIOD, DEFAULT_LEAD
from host.loop.margin import delay_samples, gain_margin
from host.packaged import paper_cameras, paper_rig
from host.sim.experiment import ExperimentResult, ExperimentSettings, run_experiment
from host.sim.rig import perturbed_cameras, perturbed_geometry
from host.sim.table1 import PAPER_TABLE1, POSE_AXES
from host.sim.world import CameraBehaviour, LegWarming, Truth, load_world, truth_of, with_camera_overrides
from host.vision.cameras import load_cameras
from stewart_common.errors import JobError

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
    (
        "trigger skew 5 ms, one stamp per pair",
        {},
        {"skew": 0.005, "latency": 0.005, "stamp_each_view": False},
        {},
    ),
    ("exposure 4 ms (blur)", {}, {"exposure": 0.004, "latency": 0.002}, {}),
    ("exposure 20 ms (blur)", {}, {"exposure": 0.020, "latency": 0.010}, {}),
    (
        "mount drift 0.05 mrad/h, 1 h on",
        {},
        {"mount_drift": (0.05e-3 / HOUR, 0.05e-3 / HOUR)},
        {"since_calibration": HOUR},
    ),
    (
        "mount drift 0.2 mrad/h, 1 h on",
        {},
        {"mount_drift": (0.2e-3 / HOUR, 0.2e-3 / HOUR)},
        {"since_calibration": HOUR},
    ),
    (
        "legs warming 5 K/h, 1 h on",
        {},
        {},
        {"legs": LegWarming(warming=5.0 / HOUR), "since_calibration": HOUR},
    ),
)


#: Stability grid (s, Hz) and the gain sweep (s, gains tried in turn, Hz).
GRID_LATENCIES = (0.0, 0.040, 0.080, 0.150, 0.250)
GRID_RATES = (1.0, 5.0, 12.5, 50.0, 100.0)
SWEEP_LATENCIES = (0.0, 0.040, 0.080, 0.150)
SWEEP_GAINS = (0.05, 0.07, 0.1, 0.14, 0.2, 0.28, 0.4, 0.56, 0.8, 1.0)
SWEEP_RATE = 50.0
#: The ripple's moving mean (control periods: 1 s); the 3D error and the ripple (m RMS, the
#: last quarter) beyond which a run is unstable.
RIPPLE_WINDOW = 200
UNSTABLE_ERROR, UNSTABLE_RIPPLE = 5e-4, 1e-4
#: The goal for 80 ms at 12.5 Hz: within this factor of no latency, plus (m, rad).
LATENCY_FACTOR, LATENCY_SLACK = 1.5, (1e-5, 2e-5)


def simulate(
    nominal,
    truth: Truth,
    host_cameras,
    duration: float,
    seed: int = 0,
    corrector: CorrectorSettings = CorrectorSettings(),
) -> ExperimentResult:
    """One `stewart-host sim` experiment (open and closed loop), no files written."""
    return run_experiment(
        nominal,
        truth,
        host_cameras,
        None,
        seed=seed,
        settings=ExperimentSettings(duration=duration, corrector=corrector, plots=False),
    )


def ripple(errors: np.ndarray, window: int = RIPPLE_WINDOW) -> tuple[float, float]:
    """(first, last quarter) RMS (m) of the 3D translation error minus its moving mean over
    `window` samples."""
    norms = np.linalg.norm(np.asarray(errors)[:, :3], axis=1)
    mean = np.convolve(norms, np.ones(window) / window, mode="valid")
    wobble = norms[window // 2 : window // 2 + len(mean)] - mean
    quarter = len(wobble) // 4
    return float(np.sqrt(np.mean(wobble[:quarter] ** 2))), float(np.sqrt(np.mean(wobble[-quarter:] ** 2)))


def closed_ripple(result: ExperimentResult) -> tuple[float, float]:
    return ripple(result.true_errors["closed_loop"])


def last_quarter_error(result: ExperimentResult) -> float:
    """RMS 3D translation error (m) over the last quarter of the closed-loop run."""
    errors = np.asarray(result.true_errors["closed_loop"])
    return float(np.sqrt(np.mean(np.sum(errors[-(len(errors) // 4) :, :3] ** 2, axis=1))))


def stable(result: ExperimentResult) -> bool:
    return last_quarter_error(result) < UNSTABLE_ERROR and closed_ripple(result)[1] < UNSTABLE_RIPPLE


def milli(values) -> list[str]:
    return [f"{v * 1e3:.3f}" for v in values]


def ideal_world(rate: float, latency: float, nominal):
    """(truth, host cameras) of the ideal world at a frame rate (Hz) and latency (s), seed 0."""
    world = with_camera_overrides(load_world("ideal"), rate, latency)
    return truth_of(world, nominal, 0), load_cameras(world.host_cameras)


def tolerance_budget(nominal, cameras, duration: float) -> None:
    true_geometry = perturbed_geometry(nominal, 0)
    rows = []
    for what, calibration, behaviour, truth_changes in IMPERFECTIONS:
        host = cameras
        if calibration:
            bounds = {"principal": 0.0, "rotation": 0.0, "focal": 0.0, "baseline": 0.0, **calibration}
            host = perturbed_cameras(cameras, 0, **bounds)
        truth = replace(
            Truth(true_geometry, cameras, replace(CameraBehaviour(), **behaviour)), **truth_changes
        )
        result = simulate(nominal, truth, host, duration)
        closed, opened = result.table.closed_errors, result.table.open_errors
        rows.append(
            (
                what,
                *milli(closed),
                f"{np.linalg.norm(closed[:3]) * 1e3:.3f}",
                f"{np.linalg.norm(opened[:3]) * 1e3:.2f}",
                f"{result.wall_time:.0f}",
            )
        )
    print_table(
        f"1. Closed-loop TRUE error with one imperfection (the paper's trajectory in {duration:g} s, "
        "ideal world at 50 Hz otherwise; mm and mrad, mean absolute)",
        ("imperfection", *POSE_AXES, "|xyz|", "open |xyz|", "wall s"),
        rows,
    )


def paper_world(nominal, duration: float, seeds) -> None:
    world = load_world("paper")
    cameras = load_cameras(world.host_cameras)
    closed = np.array(
        [
            simulate(nominal, truth_of(world, nominal, seed), cameras, duration, seed).table.closed_errors
            for seed in seeds
        ]
    )
    paper = np.array(
        [PAPER_TABLE1["closed_loop"][axis] * (1e-3 if i < 3 else 1.0) for i, axis in enumerate(POSE_AXES)]
    )
    rows = [
        (
            axis,
            f"{paper[i] * 1e3:.3f}",
            *milli(closed[:, i]),
            f"{closed[:, i].max() / paper[i]:.2f}",
            "yes" if closed[:, i].max() < paper[i] else "NO",
        )
        for i, axis in enumerate(POSE_AXES)
    ]
    print_table(
        f"2. The paper world (12.5 Hz, 80 ms, skew 10 ms, board-calibrated; the trajectory in {duration:g} s): "
        "closed-loop error beside the paper's Table 1 (mm, mrad)",
        ("axis", "paper e_c", *(f"seed {s}" for s in seeds), "worst / paper", "beats it"),
        rows,
    )


def latency_goal(nominal, duration: float) -> None:
    runs = {
        latency: simulate(nominal, *ideal_world(12.5, latency, nominal), duration) for latency in (0.0, 0.080)
    }
    none, late = (runs[latency].table.closed_errors for latency in (0.0, 0.080))
    slack = np.repeat(LATENCY_SLACK, 3)
    rows = [
        (
            axis,
            f"{none[i] * 1e3:.4f}",
            f"{late[i] * 1e3:.4f}",
            f"{late[i] / none[i]:.2f}",
            f"{(LATENCY_FACTOR * none[i] + slack[i]) * 1e3:.4f}",
            "yes" if late[i] <= LATENCY_FACTOR * none[i] + slack[i] else "NO",
        )
        for i, axis in enumerate(POSE_AXES)
    ]
    print_table(
        f"3. Ideal world at 12.5 Hz, the trajectory in {duration:g} s: closed-loop error with 80 ms latency "
        "against none (mm, mrad; ripple in the last quarter {:.4f} and {:.4f} mm)".format(
            *(closed_ripple(runs[latency])[1] * 1e3 for latency in (0.0, 0.080))
        ),
        ("axis", "0 ms", "80 ms", "ratio", "goal", "within"),
        rows,
    )


def stability_grid(nominal, duration: float, rates, latencies) -> None:
    rows = []
    for rate in rates:
        for latency in latencies:
            result = simulate(nominal, *ideal_world(rate, latency, nominal), duration)
            closed, (first, last) = result.table.closed_errors, closed_ripple(result)
            rows.append(
                (
                    f"{rate:g}",
                    f"{latency * 1e3:g}",
                    f"{np.linalg.norm(closed[:3]) * 1e3:.3f}",
                    f"{np.linalg.norm(closed[3:]) * 1e3:.3f}",
                    f"{last_quarter_error(result) * 1e3:.3f}",
                    f"{first * 1e3:.4f}",
                    f"{last * 1e3:.4f}",
                    "yes" if stable(result) else "NO",
                    f"{result.wall_time:.0f}",
                )
            )
    print_table(
        f"4. Stability without retuning (ideal world, gain {CorrectorSettings.gain}, the trajectory in {duration:g} s)",
        (
            "Hz",
            "latency ms",
            "|xyz| mm",
            "|rot| mrad",
            "last quarter mm",
            "ripple first mm",
            "ripple last mm",
            "stable",
            "wall s",
        ),
        rows,
    )


def measured_margin(nominal, latency: float, delay_aware: bool, duration: float) -> tuple[float, float]:
    """(the largest of SWEEP_GAINS stable at SWEEP_RATE and `latency`, the smallest unstable or
    inf), by bisection over SWEEP_GAINS, the largest tried first (the model's stable gains are
    an interval from 0); a run that stops (a node's protection tripped) is unstable."""
    truth, cameras = ideal_world(SWEEP_RATE, latency, nominal)

    def holds(index: int) -> bool:
        corrector = CorrectorSettings(gain=SWEEP_GAINS[index], model="constant", delay_aware=delay_aware)
        try:
            return stable(simulate(nominal, truth, cameras, duration, corrector=corrector))
        except JobError as exc:  # e.g. a leg's following error tripped by the oscillating correction
            print(f"  (gain {SWEEP_GAINS[index]:g}, latency {latency * 1e3:g} ms: the run stopped: {exc})")
            return False

    top = len(SWEEP_GAINS) - 1
    if holds(top):
        return SWEEP_GAINS[top], float("inf")
    low, high = -1, top  # indices known stable (-1: none) and unstable
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if holds(middle) else (low, middle)
    return (SWEEP_GAINS[low] if low >= 0 else 0.0), SWEEP_GAINS[high]


def gain_margins(nominal, duration: float, latencies) -> None:
    rows, measured = [], {}
    for delay_aware in (True, False):
        for latency in latencies:
            d = delay_samples(SWEEP_RATE, latency + DEFAULT_LEAD + CONTROL_PERIOD)
            largest, first_unstable = measured_margin(nominal, latency, delay_aware, duration)
            theory = gain_margin(d, delay_aware)
            measured[delay_aware, latency] = largest, first_unstable
            rows.append(
                (
                    "delay-aware" if delay_aware else "plain integral",
                    f"{latency * 1e3:g}",
                    f"{d}",
                    f"{theory:.3f}",
                    f"{largest:g}",
                    f"{first_unstable:g}",
                )
            )
    print_table(
        f"5. Gain margin at {SWEEP_RATE:g} Hz (ideal world, lead {DEFAULT_LEAD * 1e3:g} ms; the trajectory in "
        f"{duration:g} s; gains tried {', '.join(f'{g:g}' for g in SWEEP_GAINS)})",
        ("correction", "latency ms", "delay d", "theory", "largest stable", "first unstable"),
        rows,
    )
    plot_margins(
        measured, latencies, Path(os.environ.get("STEWART_BENCH_DIR", ".")) / "world-gain-margin.png"
    )


def plot_margins(measured: dict, latencies, path: Path) -> None:
    """Gain margin against latency: the model's (lines) and the measured, (largest stable,
    first unstable) gains per (delay_aware, latency) in `measured` (markers)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fine = np.linspace(0.0, max(latencies) * 1.1, 200)
    figure, axes = plt.subplots(figsize=(7, 4.5))
    for delay_aware, colour, label in (
        (True, "tab:blue", "delay-aware"),
        (False, "tab:red", "plain integral"),
    ):
        theory = [
            gain_margin(delay_samples(SWEEP_RATE, t + DEFAULT_LEAD + CONTROL_PERIOD), delay_aware)
            for t in fine
        ]
        axes.plot(fine * 1e3, theory, color=colour, label=f"{label}: model")
        axes.plot(
            [t * 1e3 for t in latencies],
            [measured[delay_aware, t][0] for t in latencies],
            "o",
            color=colour,
            label=f"{label}: largest stable gain measured",
        )
        unstable = [
            (t * 1e3, measured[delay_aware, t][1])
            for t in latencies
            if np.isfinite(measured[delay_aware, t][1])
        ]
        if unstable:
            axes.plot(*zip(*unstable), "x", color=colour, label=f"{label}: smallest unstable gain measured")
    axes.axhline(max(SWEEP_GAINS), color="grey", linestyle=":", label="largest gain the correction allows")
    axes.set(
        xlabel="camera latency (ms)",
        ylabel="gain per update",
        yscale="log",
        title=f"Gain margin at {SWEEP_RATE:g} Hz, lead {DEFAULT_LEAD * 1e3:g} ms",
    )
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    print(f"  plot: {path}")


def run(quick: bool = False) -> None:
    nominal, cameras = load_geometry(paper_rig()), load_cameras(paper_cameras())
    long, short = (7.0, 8.0) if quick else (20.0, 8.0)  # s: at 7 s the legs reach their speed limit
    tolerance_budget(nominal, cameras, long)
    paper_world(nominal, long, (0,) if quick else (0, 1, 2))
    latency_goal(nominal, long)
    stability_grid(
        nominal, short, (1.0, 50.0) if quick else GRID_RATES, (0.0, 0.250) if quick else GRID_LATENCIES
    )
    gain_margins(nominal, short, (0.0, 0.080) if quick else SWEEP_LATENCIES)
