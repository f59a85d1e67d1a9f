"""Collecting calibration data on the rig: drive to each planned pose, let it settle, record
the extensions the legs report, the pose vision measures and the markers' images, one D.csv
row per pose.

The file (D.csv's columns of docs/files.md plus `pose`, the plan index, `cmd_*`, the commanded pose,
`measurements`, how many vision measurements were averaged, both written as integers, and the
image columns of calibration.dataset, m{j}_left_u .. m{j}_right_v, each marker's centroid in
each image averaged over the measuring window, nan where it was never found) is rewritten atomically after
every pose, so an interruption loses at most the pose in progress; a new run with the same
plan (same geometry, --poses, --seed) resumes with the poses not yet in the file.
The bookkeeping (plan, resume, rows) is pure; `collect` drives the rig (calibration.rig).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.dataset import COLUMNS, format_table, image_columns
from calibration.rig import VisitSettings, run_tour
from host.geometry import Geometry
from host.kinematics import POSE_AXES
from stewart_common.errors import InputError, JobError
from stewart_common.files import atomic_write_text, parse_csv_table

COMMANDED_COLUMNS = tuple(f"cmd_{axis}" for axis in POSE_AXES)
INTEGER_COLUMNS = ("pose", "measurements")


def collect_columns(markers: int) -> tuple[str, ...]:
    """The collection file's columns for a rig with `markers` markers."""
    return COLUMNS + ("pose",) + COMMANDED_COLUMNS + ("measurements",) + image_columns(markers)


#: A row's commanded pose must match the plan's to this (m, rad) for the row to count as done.
PLAN_MATCH = 1e-9

Log = Callable[[str], None]


def completed_rows(plan: np.ndarray, table: np.ndarray | None, source: str) -> np.ndarray:
    """Plan indices (sorted) already in a collection table; InputError when the table was
    collected with another plan, so resuming would mix two sets of poses."""
    if table is None or len(table) == 0:
        return np.zeros(0, dtype=int)
    columns = collect_columns(0)
    index = table[:, columns.index("pose")]
    commanded = table[:, [columns.index(c) for c in COMMANDED_COLUMNS]]
    done = []
    for line, (k, pose) in enumerate(zip(index, commanded), start=2):
        if k != int(k) or not 0 <= k < len(plan) or np.max(np.abs(plan[int(k)] - pose)) > PLAN_MATCH:
            raise InputError(
                f"{source}: line {line}: pose {k:g} is not pose {k:g} of this plan; the file was "
                "collected with another plan (geometry, cameras, --poses, --seed or ranges; use a new --out)"
            )
        if int(k) in done:
            raise InputError(f"{source}: line {line}: pose {int(k)} appears twice")
        done.append(int(k))
    return np.array(sorted(done), dtype=int)


def row(plan_index: int, commanded, extensions, measured_pose, measurements: int, image_points) -> np.ndarray:
    """One collection row in collect_columns order; image_points (2, N, 2) px, NaN: not seen."""
    images = np.asarray(image_points, float).transpose(1, 0, 2).ravel()  # marker, view, (u, v)
    return np.r_[
        np.asarray(extensions, float),
        np.asarray(measured_pose, float),
        plan_index,
        np.asarray(commanded, float),
        measurements,
        images,
    ]


def mean_image_points(measurements: list, markers: int) -> np.ndarray:
    """(2, N, 2) px: each marker's image centroid averaged over the measurements that found it
    (host.vision Measurement.image_points), NaN where none did."""
    stacked = np.array([m.image_points for m in measurements], dtype=float).reshape(-1, 2, markers, 2)
    found = np.isfinite(stacked)
    count = found.sum(axis=0)
    total = np.where(found, stacked, 0.0).sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def read_collection(path: str | Path, markers: int) -> np.ndarray | None:
    """The rows of an existing collection file of a rig with `markers` markers, or None when
    there is none yet; InputError when the file is something else (collect would overwrite it)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    if not text.strip():
        return None
    columns = collect_columns(markers)
    lines = text.splitlines()
    header = {cell.strip() for cell in lines[0].split(",")}
    missing = [name for name in columns if name not in header]
    if missing:
        raise InputError(
            f"{path}: exists and is not a collection file of this rig (no column {missing[0]}); "
            "give another --out or remove it"
        )
    if len(lines) == 1:
        return np.zeros((0, len(columns)))
    return parse_csv_table(text, str(path), columns, nan_columns=frozenset(image_columns(markers)))


def write_collection(path: str | Path, table: np.ndarray, markers: int) -> None:
    """Rewrite the collection file atomically, rows in plan order."""
    columns = collect_columns(markers)
    table = np.asarray(table, dtype=float).reshape(-1, len(columns))
    order = np.argsort(table[:, columns.index("pose")], kind="stable")
    atomic_write_text(path, format_table(columns, table[order], INTEGER_COLUMNS))


@dataclass
class CollectResult:
    table: np.ndarray  # all rows in the file
    collected: int  # poses recorded in this run
    skipped: list  # plan indices without enough valid measurements


def collect(
    manager,
    geometry: Geometry,
    plan: np.ndarray,
    vision,
    out: str | Path,
    table: np.ndarray | None,
    settings: VisitSettings = VisitSettings(),
    log: Log = lambda message: None,
    stop_signals=None,
) -> CollectResult:
    """Drive the rig through the plan's poses not yet in `table` (one tour, calibration.rig),
    recording each into `out` as its measuring window closes: the extensions the legs report,
    the mean measured pose and the mean marker images. The file is written by a worker thread so the SYNC loop never
    waits on the disk; after any failure (the legs stopped, the error raised) it holds every
    pose recorded so far."""
    markers = len(geometry.markers)
    table = np.zeros((0, len(collect_columns(markers)))) if table is None else np.asarray(table, dtype=float)
    done = completed_rows(plan, table, str(out))
    todo = [k for k in range(len(plan)) if k not in set(done.tolist())]
    result = CollectResult(table, 0, [])
    writes = []
    writer = ThreadPoolExecutor(max_workers=1)

    def on_pose(index: int, measurements: list) -> None:
        k = todo[index]
        poses = np.array([m.pose for m in measurements]).reshape(-1, 6)
        if len(poses) < settings.min_measurements:
            log(
                f"pose {k + 1}: only {len(poses)} vision measurement(s) ({vision.last_failure or 'no frames'}); skipped"
            )
            result.skipped.append(k)
            return
        images = mean_image_points(measurements, markers)
        result.table = np.vstack(
            (result.table, row(k, plan[k], manager.extensions(), poses.mean(axis=0), len(poses), images))
        )
        result.collected += 1
        writes.append(writer.submit(write_collection, out, result.table.copy(), markers))
        log(f"[{len(done) + result.collected}/{len(plan)}] pose {k + 1}: {len(poses)} measurements")

    try:
        run_tour(manager, geometry, plan[todo], vision, on_pose, settings, stop_signals, log)
    finally:
        writer.shutdown(wait=True)
        for write in writes:
            error = write.exception()
            if error is not None:  # atomic_write_text's InputError names the file and the reason
                raise JobError(
                    str(error) if isinstance(error, InputError) else f"{out}: cannot write: {error}"
                )
    return result
