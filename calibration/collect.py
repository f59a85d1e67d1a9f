"""Collecting calibration data on the rig: drive to each planned pose, let it settle, record
the extensions the legs report and the pose vision measures, one D.csv row per pose.

The file (D.csv's columns of docs/files.md plus `pose`, the plan index, `cmd_*`, the commanded pose, and
`measurements`, how many vision measurements were averaged) is rewritten atomically after
every pose, so an interruption loses at most the pose in progress; a new run with the same
plan (same geometry, --poses, --seed) resumes with the poses not yet in the file.
The bookkeeping (plan, resume, rows) is pure; `collect` drives the rig (calibration.rig).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from calibration.dataset import COLUMNS, format_table
from calibration.rig import VisitSettings, run_tour
from common.errors import InputError, JobError
from common.files import atomic_write_text, parse_csv_table
from host.geometry import Geometry
from host.kinematics import POSE_AXES

COMMANDED_COLUMNS = tuple(f"cmd_{axis}" for axis in POSE_AXES)
COLLECT_COLUMNS = COLUMNS + ("pose",) + COMMANDED_COLUMNS + ("measurements",)
#: A row's commanded pose must match the plan's to this (m, rad) for the row to count as done.
PLAN_MATCH = 1e-9

Log = Callable[[str], None]


def completed_rows(plan: np.ndarray, table: np.ndarray | None, source: str) -> np.ndarray:
    """Plan indices (sorted) already in a collection table; InputError when the table was
    collected with another plan, so resuming would mix two sets of poses."""
    if table is None or len(table) == 0:
        return np.zeros(0, dtype=int)
    index = table[:, COLLECT_COLUMNS.index("pose")]
    commanded = table[:, [COLLECT_COLUMNS.index(c) for c in COMMANDED_COLUMNS]]
    done = []
    for line, (k, pose) in enumerate(zip(index, commanded), start=2):
        if k != int(k) or not 0 <= k < len(plan) or np.max(np.abs(plan[int(k)] - pose)) > PLAN_MATCH:
            raise InputError(f"{source}: line {line}: pose {k:g} is not pose {k:g} of this plan; the file was "
                             "collected with another plan (geometry, cameras, --poses, --seed or ranges; use a new --out)")
        if int(k) in done:
            raise InputError(f"{source}: line {line}: pose {int(k)} appears twice")
        done.append(int(k))
    return np.array(sorted(done), dtype=int)


def row(plan_index: int, commanded, extensions, measured_pose, measurements: int) -> np.ndarray:
    """One collection row in COLLECT_COLUMNS order."""
    return np.r_[np.asarray(extensions, float), np.asarray(measured_pose, float), plan_index,
                 np.asarray(commanded, float), measurements]


def read_collection(path: str | Path) -> np.ndarray | None:
    """The rows of an existing collection file, or None when there is none yet."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    if not text.strip():
        return None
    lines = text.splitlines()
    if len(lines) == 1:
        return np.zeros((0, len(COLLECT_COLUMNS)))
    return parse_csv_table(text, str(path), COLLECT_COLUMNS)


def write_collection(path: str | Path, table: np.ndarray) -> None:
    """Rewrite the collection file atomically, rows in plan order."""
    table = np.asarray(table, dtype=float).reshape(-1, len(COLLECT_COLUMNS))
    order = np.argsort(table[:, COLLECT_COLUMNS.index("pose")], kind="stable")
    atomic_write_text(path, format_table(COLLECT_COLUMNS, table[order]))


@dataclass
class CollectResult:
    table: np.ndarray  # all rows in the file
    collected: int  # poses recorded in this run
    skipped: list  # plan indices without enough valid measurements


def collect(manager, geometry: Geometry, plan: np.ndarray, vision, out: str | Path, table: np.ndarray | None,
            settings: VisitSettings = VisitSettings(), log: Log = lambda message: None,
            stop_signals=None) -> CollectResult:
    """Drive the rig through the plan's poses not yet in `table` (one tour, calibration.rig),
    recording each into `out` as its measuring window closes: the extensions the legs report
    and the mean measured pose. The file is written by a worker thread so the SYNC loop never
    waits on the disk; after any failure (the legs stopped, the error raised) it holds every
    pose recorded so far."""
    table = np.zeros((0, len(COLLECT_COLUMNS))) if table is None else np.asarray(table, dtype=float)
    done = completed_rows(plan, table, str(out))
    todo = [k for k in range(len(plan)) if k not in set(done.tolist())]
    result = CollectResult(table, 0, [])
    writes = []
    writer = ThreadPoolExecutor(max_workers=1)

    def on_pose(index: int, measurements: list) -> None:
        k = todo[index]
        poses = np.array([m.pose for m in measurements]).reshape(-1, 6)
        if len(poses) < settings.min_measurements:
            log(f"pose {k + 1}: only {len(poses)} vision measurement(s) ({vision.last_failure or 'no frames'}); skipped")
            result.skipped.append(k)
            return
        result.table = np.vstack((result.table, row(k, plan[k], manager.extensions(), poses.mean(axis=0), len(poses))))
        result.collected += 1
        writes.append(writer.submit(write_collection, out, result.table.copy()))
        log(f"[{len(done) + result.collected}/{len(plan)}] pose {k + 1}: {len(poses)} measurements")

    try:
        run_tour(manager, geometry, plan[todo], vision, on_pose, settings, stop_signals, log)
    finally:
        writer.shutdown(wait=True)
        for write in writes:
            if write.exception() is not None:
                raise JobError(f"{out}: cannot write: {write.exception()}")
    return result
