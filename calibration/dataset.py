"""The calibration data file D.csv (docs/files.md): read, validate, write atomically.

A header row, then one row per configuration with columns s1..s6 (actuator extensions, m)
and x, y, z, alpha, beta, theta (the pose measured by vision, m and rad, relative to home).
Extra columns are allowed and ignored; column order is free.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from common.files import atomic_write_text, parse_csv_table, read_text
from host.kinematics import POSE_AXES

EXTENSION_COLUMNS = tuple(f"s{i}" for i in range(1, 7))
COLUMNS = EXTENSION_COLUMNS + POSE_AXES


@dataclass(frozen=True)
class CalibrationData:
    """Rows of D.csv: extensions (N, 6) m and measured poses (N, 6) m/rad."""

    extensions: np.ndarray
    poses: np.ndarray
    source: str = "<data>"

    def __len__(self) -> int:
        return len(self.poses)

    def subset(self, rows) -> "CalibrationData":
        """The rows with the given indices (for hold-out splits)."""
        return CalibrationData(self.extensions[rows], self.poses[rows], self.source)


def parse_dataset(text: str, source: str) -> CalibrationData:
    """Parse D.csv text; InputError '<source>: line N: <column>: ...' on any fault."""
    table = parse_csv_table(text, source, COLUMNS)
    return CalibrationData(table[:, :6], table[:, 6:], source)


def read_dataset(path: str | os.PathLike) -> CalibrationData:
    """Read and validate D.csv."""
    return parse_dataset(read_text(path), str(path))


def format_table(columns: tuple[str, ...], table: np.ndarray) -> str:
    """CSV text: a header and the rows (N, len(columns)) at full float precision."""
    table = np.asarray(table, dtype=float).reshape(-1, len(columns))
    lines = [",".join(columns)] + [",".join(repr(float(v)) for v in row) for row in table]
    return "\n".join(lines) + "\n"


def format_dataset(extensions: np.ndarray, poses: np.ndarray) -> str:
    """D.csv text: header and rows at full float precision."""
    extensions = np.asarray(extensions, dtype=float).reshape(-1, 6)
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    if len(extensions) != len(poses):
        raise ValueError(f"{len(extensions)} extension rows but {len(poses)} pose rows")
    return format_table(COLUMNS, np.hstack((extensions, poses)))


def write_dataset(path: str | os.PathLike, data: CalibrationData) -> None:
    """Write D.csv atomically (readers see the old file or the whole new one)."""
    atomic_write_text(path, format_dataset(data.extensions, data.poses))
