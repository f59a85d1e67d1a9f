"""The paper's Table 1 (pose accuracy, open vs closed loop) computed for a run, pure (the
definitions and the paper's own inconsistencies are in docs/closed-loop.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from host.kinematics import POSE_AXES
from stewart_common.errors import InputError

#: The paper's Table 1 as printed: e in mm (x, y, z) and rad (alpha, beta, theta).
PAPER_TABLE1: dict[str, Any] = {
    "open_loop": dict(zip(POSE_AXES, (3.00444, 0.88202, 1.09267, 0.00138, 0.00552, 0.00503))),
    "closed_loop": dict(zip(POSE_AXES, (2.09588, 0.61825, 0.78637, 8.99412e-4, 0.00261, 0.00586))),
    "improvement": dict(zip(POSE_AXES, (0.30241, 0.29905, 0.28032, 0.34825, 0.48111, 0.43217))),
    "translation": 0.29393,
    "rotation": 0.42051,
    "translation_3d": 0.29974,
    "overall": 0.35722,
}


@dataclass(frozen=True)
class Table1:
    """Mean absolute errors (6,) in m and rad, mean 3D translation error norms (m) and the
    improvements (fractions) derived from them."""

    open_errors: np.ndarray  # e^{a,o} (6,)
    closed_errors: np.ndarray  # e^{a,c} (6,)
    open_translation_3d: float  # mean |(dx, dy, dz)| open loop, m
    closed_translation_3d: float  # the same, closed loop
    open_samples: int = 0
    closed_samples: int = 0

    @property
    def improvement(self) -> np.ndarray:
        """delta^a (6,) = 1 - e^{a,c} / e^{a,o} (NaN where e^{a,o} = 0)."""
        return _improvement(self.closed_errors, self.open_errors)

    @property
    def translation(self) -> float:
        """delta^t: mean of delta^x, delta^y, delta^z."""
        return float(np.mean(self.improvement[:3]))

    @property
    def rotation(self) -> float:
        """delta^r: mean of delta^alpha, delta^beta, delta^theta."""
        return float(np.mean(self.improvement[3:]))

    @property
    def translation_3d(self) -> float:
        """delta^{3t} from the mean 3D translation error norms."""
        return float(
            _improvement(np.array([self.closed_translation_3d]), np.array([self.open_translation_3d]))[0]
        )

    @property
    def overall(self) -> float:
        """delta: mean of the six delta^a."""
        return float(np.mean(self.improvement))

    def to_json(self) -> dict:
        """The `stewart-host sim --json` object: open_loop, closed_loop (m, rad) and improvement (fractions)
        keyed x..theta, plus the aggregates and the 3D translation errors."""
        return {
            "open_loop": _keyed(self.open_errors),
            "closed_loop": _keyed(self.closed_errors),
            "improvement": _keyed(self.improvement),
            "improvement_translation": _plain(self.translation),
            "improvement_rotation": _plain(self.rotation),
            "improvement_translation_3d": _plain(self.translation_3d),
            "improvement_overall": _plain(self.overall),
            "open_loop_translation_3d": self.open_translation_3d,
            "closed_loop_translation_3d": self.closed_translation_3d,
            "samples": {"open_loop": self.open_samples, "closed_loop": self.closed_samples},
        }


def table1(open_errors, closed_errors) -> Table1:
    """Table 1 from per-sample signed or absolute errors (N, 6) and (M, 6) (true - desired, SI)."""
    open_errors = _errors(open_errors, "open_errors")
    closed_errors = _errors(closed_errors, "closed_errors")
    return Table1(
        open_errors=np.mean(np.abs(open_errors), axis=0),
        closed_errors=np.mean(np.abs(closed_errors), axis=0),
        open_translation_3d=float(np.mean(np.linalg.norm(open_errors[:, :3], axis=1))),
        closed_translation_3d=float(np.mean(np.linalg.norm(closed_errors[:, :3], axis=1))),
        open_samples=len(open_errors),
        closed_samples=len(closed_errors),
    )


def aggregates(improvement) -> dict:
    """delta^t, delta^r and delta from six delta^a (used to check the paper's own column)."""
    improvement = np.asarray(improvement, dtype=float)
    return {
        "translation": float(np.mean(improvement[:3])),
        "rotation": float(np.mean(improvement[3:])),
        "overall": float(np.mean(improvement)),
    }


def format_table1(table: Table1, setting: str = "") -> str:
    """Table 1 for people, this run beside the paper's: e in mm and mrad, delta in %;
    `setting`: a line under the title saying what the run simulated (world, host files)."""
    paper = PAPER_TABLE1
    ours = table.improvement
    lines = [
        "Table 1 — pose accuracy: this run vs the paper (Zuo & Wu); e in mm and mrad",
        *([setting] if setting else []),
        f"{'axis':<6} {'e_open':>13} {'e_closed':>13} {'δ':>7} | {'paper e_o':>13} {'paper e_c':>13} {'paper δ':>7}",
    ]
    for index, axis in enumerate(POSE_AXES):
        unit = "mm" if index < 3 else "mrad"
        paper_scale = 1.0 if index < 3 else 1e3  # the paper prints mm and rad
        cells = [
            _value(table.open_errors[index] * 1e3, unit),
            _value(table.closed_errors[index] * 1e3, unit),
            f"{_percent(ours[index]):>7}",
            "|",
            _value(paper["open_loop"][axis] * paper_scale, unit),
            _value(paper["closed_loop"][axis] * paper_scale, unit),
            f"{_percent(paper['improvement'][axis]):>7}",
        ]
        lines.append(f"{axis:<6} " + " ".join(cells))
    for label, value, key in (
        ("δ^t  translation (mean of x, y, z)", table.translation, "translation"),
        ("δ^r  rotation (mean of α, β, θ)", table.rotation, "rotation"),
        ("δ^3t 3D translation error norm", table.translation_3d, "translation_3d"),
        ("δ    mean of the six axes", table.overall, "overall"),
    ):
        lines.append(f"{label:<34} {_percent(value):>7} | {'paper':>27} {_percent(paper[key]):>7}")
    lines.append(
        f"mean 3D translation error: open {table.open_translation_3d * 1e3:.4g} mm, "
        f"closed {table.closed_translation_3d * 1e3:.4g} mm "
        f"({table.open_samples} and {table.closed_samples} samples)"
    )
    lines.append(
        "note: the paper's β and θ rows do not follow from its own e columns (θ: e_c > e_o, yet δ = 43%)."
    )
    return "\n".join(lines)


def _errors(values, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 2 or array.shape[1] != 6 or len(array) == 0:
        raise InputError(f"table1: {name}: expected errors of shape Nx6 with N >= 1, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"table1: {name}: contains NaN or infinite values")
    return array


def _improvement(closed: np.ndarray, opened: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(opened > 0, 1.0 - closed / np.where(opened > 0, opened, 1.0), np.nan)


def _keyed(values) -> dict:
    return {axis: _plain(v) for axis, v in zip(POSE_AXES, values)}


def _plain(value) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None


def _value(value: float, unit: str) -> str:
    return f"{value:>8.4g} {unit:<4}"


def _percent(value: float) -> str:
    return f"{value * 100:.1f}%" if np.isfinite(value) else "—"
