"""What a study's rows say (DIR/summary.json, `--json`): per error metric its percentiles
(p50, p95, worst) over the samples that completed, and a sensitivity table, which varied
parameter explains how much of each error:

- `src`, the standardized regression coefficient of each numeric parameter (the linear
  model of the error on all the varied parameters, categorical ones as indicators, each
  variable scaled by its standard deviation; src² is the share of the error's variance the
  parameter explains when the model is linear and the parameters independent, as they are
  drawn), with the model's `r2`;
- `first_order`, the parameter's first-order (Sobol) index estimated from the samples
  themselves: the variance of the error's mean within bins of the parameter (its levels, or
  equal-count bins of a numeric one), over the error's variance, corrected for the bins'
  noise (epsilon squared). It needs no linearity, and says the same for a categorical one.

Pure functions of the rows; `plot_study` draws the histograms and the error against each
parameter. Errors in m and rad."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from host.kinematics import POSE_AXES
from stewart_common.files import atomic_write_bytes
from stewart_study.results import number

ERRORS = (
    *(f"open_{axis}" for axis in POSE_AXES),
    *(f"closed_{axis}" for axis in POSE_AXES),
    "open_3d",
    "closed_3d",
)
PERCENTILES = {"p50": 50.0, "p95": 95.0}
#: Most bins a numeric parameter's first-order index is estimated with.
MAX_BINS = 20


def standardized_coefficients(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """(SRC per column of X (n, p), R²) of the least-squares fit of y (n,) on X: each
    column and y scaled to zero mean and unit (population) standard deviation. A constant
    column or y gives 0 for it."""
    X, y = np.asarray(X, float), np.asarray(y, float)
    scale = X.std(axis=0)
    usable = scale > 0
    if y.std() == 0 or not usable.any():
        return np.zeros(X.shape[1]), 0.0
    Z = (X[:, usable] - X[:, usable].mean(axis=0)) / scale[usable]
    target = (y - y.mean()) / y.std()
    fitted, *_ = np.linalg.lstsq(Z, target, rcond=None)
    coefficients = np.zeros(X.shape[1])
    coefficients[usable] = fitted
    residual = target - Z @ fitted
    return coefficients, float(1.0 - residual @ residual / (target @ target))


def first_order_index(groups: np.ndarray, y: np.ndarray) -> float:
    """Epsilon squared of y (n,) grouped by `groups` (n,: a label per sample): (SS between the
    groups - (groups - 1) · MS within) / SS total, at least 0; 0 when y is constant."""
    y = np.asarray(y, float)
    labels, index = np.unique(groups, return_inverse=True)
    total = float(np.sum((y - y.mean()) ** 2))
    if total == 0 or len(labels) < 2:
        return 0.0
    counts = np.bincount(index)
    means = np.bincount(index, weights=y) / counts
    between = float(np.sum(counts * (means - y.mean()) ** 2))
    within = total - between
    freedom = len(y) - len(labels)
    noise = (len(labels) - 1) * (within / freedom) if freedom > 0 else between
    return max(0.0, (between - noise) / total)


def numeric_bins(values: np.ndarray) -> np.ndarray:
    """Equal-count bins of a numeric parameter (n,): about sqrt(n) of them, 2 to MAX_BINS."""
    values = np.asarray(values, float)
    bins = int(np.clip(round(math.sqrt(len(values))), 2, MAX_BINS))
    order = np.argsort(values, kind="stable")
    labels = np.empty(len(values), int)
    labels[order] = np.arange(len(values)) * bins // len(values)
    return labels


def summarize(rows: list[dict], varied: dict[str, bool]) -> dict:
    """The summary of results rows (column -> text, results.read_rows); `varied`: parameter
    name -> categorical? for the varied parameters."""
    completed = [row for row in rows if not row.get("failed")]
    summary: dict = {
        "samples": len(rows),
        "completed": len(completed),
        "failed": len(rows) - len(completed),
        # samples whose vision correction hit its size limit at some time (docs/correction.md)
        "limited": sum(
            number(row["limited_translation_s"]) > 0 or number(row["limited_rotation_s"]) > 0
            for row in completed
        ),
        "percentiles": {},
        "sensitivity": {},
    }
    if not completed:
        return summary
    errors = {name: np.array([number(row[name]) for row in completed]) for name in ERRORS}
    for name, values in errors.items():
        summary["percentiles"][name] = {
            **{key: float(np.percentile(values, q)) for key, q in PERCENTILES.items()},
            "worst": float(np.max(values)),
        }
    columns: list[np.ndarray] = []
    owners: list[str | None] = []  # the varied parameter each column belongs to
    groups: dict[str, np.ndarray] = {}
    for name, categorical in varied.items():
        if categorical:
            levels = np.array([row[name] for row in completed])
            groups[name] = levels
            for level in np.unique(levels)[1:]:
                columns.append(levels == level)
                owners.append(None)
        else:
            values = np.array([number(row[name]) for row in completed])
            groups[name] = numeric_bins(values)
            columns.append(values)
            owners.append(name)
    X = np.column_stack(columns).astype(float) if columns else np.zeros((len(completed), 0))
    for metric, y in errors.items():
        src, r2 = standardized_coefficients(X, y)
        by_name = {owner: float(c) for owner, c in zip(owners, src) if owner is not None}
        summary["sensitivity"][metric] = {
            "r2": r2,
            **{
                name: {"src": by_name.get(name), "first_order": first_order_index(groups[name], y)}
                for name in varied
            },
        }
    return summary


def ranking(summary: dict, metric: str = "closed_3d") -> list[tuple[str, float, float | None]]:
    """(parameter, first-order index, src) for `metric`, the most explaining first."""
    table = summary["sensitivity"].get(metric, {})
    found = [(name, cell["first_order"], cell["src"]) for name, cell in table.items() if name != "r2"]
    return sorted(found, key=lambda item: -item[1])


def plot_study(rows: list[dict], varied: dict[str, bool], folder: Path) -> list[Path]:
    """histograms.png (the closed loop's error per axis, mm and mrad) and
    error_vs_parameters.png (the closed loop's mean 3D error, mm, against each varied
    parameter), written atomically in `folder`; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    completed = [row for row in rows if not row.get("failed")]
    if not completed:
        return []
    written = []
    fig, axes = plt.subplots(2, 3, figsize=(11, 6), constrained_layout=True)
    for i, (ax, axis) in enumerate(zip(axes.ravel(), POSE_AXES)):
        values = np.array([number(row[f"closed_{axis}"]) for row in completed]) * 1e3
        ax.hist(values, bins=max(5, min(50, len(values) // 4)))
        ax.set_xlabel(f"closed loop |{axis}| error ({'mm' if i < 3 else 'mrad'})")
    axes[0, 0].set_ylabel("samples")
    fig.suptitle(f"{len(completed)} samples: mean absolute TRUE error per axis")
    written.append(_save(fig, folder / "histograms.png"))
    if varied:
        count = len(varied)
        wide = min(count, 4)
        fig, axes = plt.subplots(
            math.ceil(count / wide), wide, figsize=(3.2 * wide, 2.8 * math.ceil(count / wide)), squeeze=False
        )
        error = np.array([number(row["closed_3d"]) for row in completed]) * 1e3
        for ax, (name, categorical) in zip(axes.ravel(), varied.items()):
            if categorical:
                levels = sorted({row[name] for row in completed})
                ax.scatter([levels.index(row[name]) for row in completed], error, s=6)
                ax.set_xticks(range(len(levels)), [Path(level).stem for level in levels], fontsize=7)
            else:
                ax.scatter([number(row[name]) for row in completed], error, s=6)
            ax.set_xlabel(name)
            ax.set_ylabel("closed 3D error (mm)")
        for ax in axes.ravel()[count:]:
            ax.set_visible(False)
        fig.tight_layout()
        written.append(_save(fig, folder / "error_vs_parameters.png"))
    return written


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return path
