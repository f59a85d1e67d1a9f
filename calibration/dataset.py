"""The calibration data file D.csv (docs/files.md): read, validate, write atomically.

A header row, then one row per configuration with columns s1..s6 (actuator extensions, m)
and x, y, z, alpha, beta, theta (the pose measured by vision, m and rad, relative to home).
Extra columns are allowed and ignored; column order is free.

For `stewart-calib bundle` the rows also carry the markers' images: for marker j = 1..N (the
geometry file's order) and each camera, m{j}_left_u, m{j}_left_v, m{j}_right_u, m{j}_right_v,
the sub-pixel centroid (px, OpenCV pixel convention: the first pixel's centre is 0, 0) of
the marker's image, averaged over the measuring window; `nan` in both u and v where the
camera did not see the marker. These are the only columns where `nan` is accepted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from host.kinematics import POSE_AXES
from stewart_common.errors import InputError
from stewart_common.files import atomic_write_text, parse_csv_table, read_text

EXTENSION_COLUMNS = tuple(f"s{i}" for i in range(1, 7))
COLUMNS = EXTENSION_COLUMNS + POSE_AXES
VIEWS = ("left", "right")


def image_columns(markers: int) -> tuple[str, ...]:
    """The 4N image columns, m1_left_u, m1_left_v, m1_right_u, m1_right_v, m2_left_u, ..."""
    return tuple(f"m{j}_{view}_{axis}" for j in range(1, markers + 1) for view in VIEWS for axis in "uv")


@dataclass(frozen=True)
class CalibrationData:
    """Rows of D.csv: extensions (N, 6) m and measured poses (N, 6) m/rad."""

    extensions: np.ndarray
    poses: np.ndarray
    source: str = "<data>"

    def __len__(self) -> int:
        return len(self.poses)

    def subset(self, rows) -> CalibrationData:
        """The rows with the given indices (for hold-out splits)."""
        return CalibrationData(self.extensions[rows], self.poses[rows], self.source)


@dataclass(frozen=True)
class BundleData:
    """Rows of D.csv with the markers' images: extensions (K, 6) m, measured poses (K, 6)
    m/rad (the starting point of the bundle fit), image_points (K, 2, N, 2) px, view 0 left,
    1 right, NaN where a marker was not seen."""

    extensions: np.ndarray
    poses: np.ndarray
    image_points: np.ndarray
    source: str = "<data>"

    def __len__(self) -> int:
        return len(self.poses)

    def subset(self, rows) -> BundleData:
        """The rows with the given indices (for hold-out splits)."""
        return BundleData(self.extensions[rows], self.poses[rows], self.image_points[rows], self.source)

    def legs(self) -> CalibrationData:
        """The extensions and measured poses alone (for calibration.geometry_fit's checks)."""
        return CalibrationData(self.extensions, self.poses, self.source)


def parse_dataset(text: str, source: str) -> CalibrationData:
    """Parse D.csv text; InputError '<source>: line N: <column>: ...' on any fault."""
    table = parse_csv_table(text, source, COLUMNS)
    return CalibrationData(table[:, :6], table[:, 6:], source)


def read_dataset(path: str | os.PathLike) -> CalibrationData:
    """Read and validate D.csv."""
    return parse_dataset(read_text(path), str(path))


def parse_bundle_dataset(text: str, source: str, markers: int, image_size: tuple[int, int]) -> BundleData:
    """Parse D.csv text with the image columns of `markers` markers; InputError naming the line
    or data row and the column for a missing column, a bad number, a half-seen marker (u
    without v) or a point outside the (width, height) image."""
    names = image_columns(markers)
    table = parse_csv_table(text, source, COLUMNS + names, nan_columns=frozenset(names))
    points = table[:, 12:].reshape(len(table), markers, 2, 2).transpose(0, 2, 1, 3)  # (K, view, marker, uv)
    seen = np.isfinite(points)
    half = np.argwhere(seen[..., 0] != seen[..., 1])
    if len(half):
        row, view, marker = (int(i) for i in half[0])
        given, missing = ("u", "v") if seen[row, view, marker, 0] else ("v", "u")
        raise InputError(
            f"{source}: data row {row + 1}: m{marker + 1}_{VIEWS[view]}_{missing}: nan while "
            f"m{marker + 1}_{VIEWS[view]}_{given} is a number (an unseen marker is nan in both)"
        )
    width, height = image_size
    outside = seen.all(axis=3) & ((points < -0.5) | (points > np.array([width, height]) - 0.5)).any(axis=3)
    if outside.any():
        row, view, marker = (int(i) for i in np.argwhere(outside)[0])
        u, v = points[row, view, marker]
        raise InputError(
            f"{source}: data row {row + 1}: m{marker + 1}_{VIEWS[view]}_u/v: ({u:g}, {v:g}) px is outside "
            f"the {width}x{height} image"
        )
    return BundleData(table[:, :6], table[:, 6:12], points, source)


def read_bundle_dataset(path: str | os.PathLike, markers: int, image_size: tuple[int, int]) -> BundleData:
    """Read and validate D.csv with image columns (see parse_bundle_dataset)."""
    return parse_bundle_dataset(read_text(path), str(path), markers, image_size)


def format_table(columns: tuple[str, ...], table: np.ndarray, integers: tuple[str, ...] = ()) -> str:
    """CSV text: a header and the rows (N, len(columns)) at full float precision; the columns
    named in `integers` (counts, indices) as integers; NaN as `nan`."""
    table = np.asarray(table, dtype=float).reshape(-1, len(columns))
    whole = [name in integers for name in columns]
    lines = [",".join(columns)]
    lines += [",".join(str(int(v)) if w else repr(float(v)) for v, w in zip(row, whole)) for row in table]
    return "\n".join(lines) + "\n"


def format_dataset(extensions: np.ndarray, poses: np.ndarray) -> str:
    """D.csv text: header and rows at full float precision."""
    extensions = np.asarray(extensions, dtype=float).reshape(-1, 6)
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    if len(extensions) != len(poses):
        raise ValueError(f"{len(extensions)} extension rows but {len(poses)} pose rows")
    return format_table(COLUMNS, np.hstack((extensions, poses)))


def format_bundle_dataset(data: BundleData) -> str:
    """D.csv text with the image columns (the layout parse_bundle_dataset reads)."""
    markers = data.image_points.shape[2]
    images = np.asarray(data.image_points, dtype=float).transpose(0, 2, 1, 3).reshape(len(data), 4 * markers)
    return format_table(COLUMNS + image_columns(markers), np.hstack((data.extensions, data.poses, images)))


def write_dataset(path: str | os.PathLike, data: CalibrationData | BundleData) -> None:
    """Write D.csv atomically (readers see the old file or the whole new one); with the image
    columns for BundleData."""
    text = (
        format_bundle_dataset(data)
        if isinstance(data, BundleData)
        else format_dataset(data.extensions, data.poses)
    )
    atomic_write_text(path, text)
