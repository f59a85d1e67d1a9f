"""Plots of a run from its telemetry CSV: the paper's Fig. 9 (tracking) and the per-axis
error of the open- and the closed-loop run."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from host.telemetry.csvlog import EXPOSURE_COLUMN, incomplete_rows, read_telemetry, telemetry_header
from stewart_common.errors import InputError
from stewart_common.files import read_yaml_mapping

_AXIS_LABELS = ("x", "y", "z", "α", "β", "θ")
_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _scaled(poses: np.ndarray, rotation_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) SI -> translation in mm (N, 3), rotation times rotation_scale (N, 3)."""
    return poses[:, :3] * 1e3, poses[:, 3:] * rotation_scale


def measured_errors(data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(when (N,) s, measured (N, 6), measured - desired (N, 6)) for the rows with a
    measurement: each measured pose at its images' exposure and set against the pose desired
    then (interpolated between rows), not at its row, which is the cameras' latency later: at
    speed that latency would show as error the platform does not have. A telemetry file
    without the exposure column (measured_t_s, files before it) is set against its rows
    (plot_run_directory warns of it)."""
    t, measured = data["t_s"], data["measured"]
    seen = np.all(np.isfinite(measured), axis=1)
    when = t[seen]
    if EXPOSURE_COLUMN in data:  # a row whose writer gave no exposure keeps its own time
        exposed = data[EXPOSURE_COLUMN][seen]
        when = np.where(np.isfinite(exposed), exposed, when)
    desired = np.column_stack([np.interp(when, t, data["desired"][:, axis]) for axis in range(6)])
    return when, measured[seen], measured[seen] - desired


def plot_pose_tracking(
    csv_path: str | os.PathLike, png_path: str | os.PathLike, title: str | None = None
) -> None:
    """The paper's Fig. 9 for one run: desired (line) vs measured (dots, at their images'
    exposure) and, in simulation, true pose (dotted) over time, translation in mm and rotation
    in degrees, with the measured - desired (desired at the exposure: measured_errors) and
    true - desired error below in mm and mrad."""
    data = read_telemetry(csv_path)
    plt = _pyplot()
    from matplotlib.lines import Line2D

    t = data["t_s"]
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    desired = data["desired"]
    true = data.get("true")
    when, measured, measured_error = measured_errors(data)
    styles: list[tuple[str, dict[str, Any]]] = [
        ("desired", {"color": "0.2", "lw": 1.6}),
        ("measured", {"color": "0.2", "ls": "", "marker": ".", "ms": 5}),
    ]
    if true is not None:
        styles.insert(1, ("true", {"color": "0.2", "lw": 1.0, "ls": ":"}))
    for column, (scale, unit) in enumerate(((1e3, "mm"), (math.degrees(1), "deg"))):
        top, bottom = axes[0, column], axes[1, column]
        for k in range(3):
            axis = column * 3 + k
            colour = _COLOURS[k]
            # decreasing widths: axes moving in step (the paper trajectory) stay visible under each other
            top.plot(t, desired[:, axis] * scale, color=colour, lw=(3.2, 2.0, 1.2)[k])
            if true is not None:
                top.plot(t, true[:, axis] * scale, color="k", lw=0.8, ls=":")
            top.plot(when, measured[:, axis] * scale, ".", color=colour, ms=2.5)
            bottom.plot(when, measured_error[:, axis] * 1e3, ".", color=colour, ms=2)
            if true is not None:
                bottom.plot(t, (true[:, axis] - desired[:, axis]) * 1e3, color=colour, lw=1.0)
        handles = [Line2D([], [], color=_COLOURS[k], lw=3) for k in range(3)]
        handles += [Line2D([], [], **style) for _, style in styles]
        labels = list(_AXIS_LABELS[column * 3 : column * 3 + 3]) + [name for name, _ in styles]
        top.legend(
            handles,
            labels,
            fontsize=8,
            ncol=len(labels),
            loc="lower center",
            bbox_to_anchor=(0.5, 1.0),
            frameon=False,
        )
        top.set_ylabel(f"{'(a) translation' if column == 0 else '(b) rotation'} ({unit})")
        what = "dots: measured − desired at the exposure" + (
            ", lines: true − desired" if true is not None else ""
        )
        bottom.set_ylabel(f"error ({'mm' if column == 0 else 'mrad'})")
        bottom.set_title(what, fontsize=8, loc="left")
        bottom.set_xlabel("time (s)")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
    fig.suptitle(title or f"Pose tracking — {Path(csv_path).parent.name}/{Path(csv_path).name}")
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def pose_errors(data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, str]:
    """(times, |reference - desired| (N, 6), what the reference is): the true pose in simulation,
    else the measured pose, at its exposure (measured_errors)."""
    if "true" in data:
        return data["t_s"], np.abs(data["true"] - data["desired"]), "true"
    when, _, errors = measured_errors(data)
    return when, np.abs(errors), "measured"


def error_series(csv_path: str | os.PathLike, since: float = 0.0) -> tuple[np.ndarray, np.ndarray, str]:
    """`pose_errors` of a telemetry CSV from run time `since` (s) on."""
    t, errors, reference = pose_errors(read_telemetry(csv_path))
    kept = t >= since - 1e-9
    return t[kept], errors[kept], reference


def plot_error_comparison(
    open_csv: str | os.PathLike,
    closed_csv: str | os.PathLike,
    png_path: str | os.PathLike,
    since: float = 0.0,
) -> None:
    """Per-axis |true - desired| (or |measured - desired| without ground truth) over time for
    the open- and the closed-loop run, in mm and mrad, from `since` (s: a settling hold before
    the trajectory is left out, as the accuracy table leaves it out), mean of each in the legend."""
    plt = _pyplot()
    runs = []
    for name, path in (("open loop", open_csv), ("closed loop", closed_csv)):
        runs.append((name, *error_series(path, since)))
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for axis in range(6):
        ax = axes.flat[axis]
        unit = "mm" if axis < 3 else "mrad"
        means = []
        for (name, t, errors, _), colour in zip(runs, ("tab:red", "tab:blue")):
            values = errors[:, axis] * 1e3
            means.append(float(np.mean(values)) if len(values) else math.nan)
            ax.plot(t, values, color=colour, lw=0.9, label=f"{name}: mean {means[-1]:.3g} {unit}")
        # closed loop is meant to be many times better: a log scale keeps both readable
        if all(m > 0 for m in means) and max(means) > 10 * min(means):
            ax.set_yscale("log")
            ax.set_ylim(bottom=min(means) / 30)
        ax.set_title(f"|{_AXIS_LABELS[axis]} {runs[0][3]} − desired|")
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3, which="both" if ax.get_yscale() == "log" else "major")
        ax.legend(fontsize=8, loc="best", framealpha=0.85)
        if axis >= 3:
            ax.set_xlabel("time (s)")
    fig.suptitle("Pose error, open vs closed loop")
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def plot_run_directory(directory: str | os.PathLike, warn: Callable[[str], None] | None = None) -> list[Path]:
    """Draw the plots of a run directory from its telemetry: `tracking.png` for a run's
    `telemetry.csv`; `closed_loop_tracking.png` and `error_open_vs_closed.png` for a
    simulation's `open_loop.csv` and `closed_loop.csv` (its settling hold, `preroll_s` in
    summary.json, left out of the error plot). The paths written; InputError when there is
    no telemetry to plot. `warn`, when given, is told of every row left out of a CSV it draws."""
    directory = Path(directory)
    run = (directory / "telemetry.csv").is_file()
    simulation = (directory / "open_loop.csv").is_file() and (directory / "closed_loop.csv").is_file()
    drawn = (["telemetry.csv"] if run else []) + (["open_loop.csv", "closed_loop.csv"] if simulation else [])
    if warn is not None:
        for path in (directory / name for name in drawn):
            for line in incomplete_rows(path):
                warn(f"{path}: line {line}: incomplete row left out (the file was cut off?)")
            if EXPOSURE_COLUMN not in telemetry_header(path):
                warn(
                    f"{path}: no measured_t_s column (an older file): measured poses are set against the "
                    "pose desired at their row, so the cameras' latency shows as error"
                )
    written = []
    if run:
        plot_pose_tracking(directory / "telemetry.csv", directory / "tracking.png")
        written.append(directory / "tracking.png")
    if simulation:
        summary = directory / "summary.json"
        preroll = float(read_yaml_mapping(summary).get("preroll_s", 0.0)) if summary.is_file() else 0.0
        plot_pose_tracking(directory / "closed_loop.csv", directory / "closed_loop_tracking.png")
        plot_error_comparison(
            directory / "open_loop.csv",
            directory / "closed_loop.csv",
            directory / "error_open_vs_closed.png",
            since=preroll,
        )
        written += [directory / "closed_loop_tracking.png", directory / "error_open_vs_closed.png"]
    if not written:
        raise InputError(f"{directory}: no telemetry.csv, or open_loop.csv and closed_loop.csv, to plot")
    return written
