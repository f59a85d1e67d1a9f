"""Reading and writing the project's YAML files: one validating reader, atomic writes.

Every reader error is an InputError of the form ``<file>: <field>: <what is wrong>``.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from stewart_common.errors import InputError


def read_text(path: str | os.PathLike) -> str:
    """A UTF-8 text file, or an InputError naming it."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None


def parse_csv_table(
    text: str, source: str, columns: tuple[str, ...], nan_columns: frozenset = frozenset()
) -> np.ndarray:
    """A CSV with a header naming at least `columns` -> (N, len(columns)) finite floats (`nan`
    allowed, and only, in the columns named in `nan_columns`); InputError '<source>: line N:
    <column>: ...' on any fault. Extra columns are ignored."""
    rows = list(csv.reader(io.StringIO(text)))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()
    if not rows:
        raise InputError(f"{source}: empty file, expected a header row {','.join(columns)}")
    header = [cell.strip() for cell in rows[0]]
    for name in header:
        if header.count(name) > 1:
            raise InputError(f"{source}: header: column {name!r} appears twice")
    missing = [name for name in columns if name not in header]
    if missing:
        raise InputError(
            f"{source}: header: missing column(s) {', '.join(missing)} (need {','.join(columns)})"
        )
    index = [header.index(name) for name in columns]
    values = []
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise InputError(f"{source}: line {line}: expected {len(header)} fields, got {len(row)}")
        values.append(
            [_number(row[i], line, name, source, name in nan_columns) for i, name in zip(index, columns)]
        )
    if not values:
        raise InputError(f"{source}: no data rows after the header")
    return np.array(values, dtype=float)


def read_csv_table(path: str | os.PathLike, columns: tuple[str, ...]) -> np.ndarray:
    """Read a CSV file with parse_csv_table."""
    return parse_csv_table(read_text(path), str(path), columns)


def _number(cell: str, line: int, column: str, source: str, nan_ok: bool = False) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise InputError(f"{source}: line {line}: {column}: not a number: {cell.strip()!r}") from None
    if nan_ok and math.isnan(value):
        return value
    if not math.isfinite(value):
        raise InputError(f"{source}: line {line}: {column}: must be finite, got {cell.strip()!r}")
    return value


def read_yaml_mapping(path: str | os.PathLike) -> dict:
    """Load a YAML file whose top level must be a mapping; clear errors for everything else."""
    return parse_yaml_mapping(read_text(path), str(path))


def parse_yaml_mapping(text: str, source: str) -> dict:
    """YAML text (of the file named `source`) whose top level must be a mapping."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise InputError(f"{source}: not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a mapping of keys at the top level, got {type(data).__name__}")
    return data


def _umask() -> int:
    """The process's file-creation mask (os has no getter: set it and put it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write text (UTF-8) to path so that readers see the old file or the whole new one, never
    half (atomic_write_bytes)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write data to path so that readers see the old file or the whole new one, never half;
    InputError naming the path and the reason when it cannot be written.
    The file's mode follows the umask like any other new file (mkstemp's temporary is 0600)."""
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _unwritable(path, exc) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fchmod(handle.fileno(), 0o666 & ~_umask())
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise _unwritable(path, exc) from None
        raise


def _unwritable(path: Path, exc: OSError) -> InputError:
    return InputError(f"{path}: cannot write: {exc.strerror or exc}")


def check_output_file(path: str | os.PathLike, option: str) -> None:
    """InputError '<option>: <path>: ...' unless atomic_write_text can write `path`: called
    before a long job, so that its result is not lost at the end. Tries a temporary file in
    the folder (permissions alone do not tell: root, read-only or special file systems)."""
    path = Path(path)
    folder = path.parent
    if path.is_dir():
        raise InputError(f"{option}: {path}: is a directory, expected a file")
    if not folder.is_dir():
        raise InputError(f"{option}: {path}: folder {folder} does not exist")
    _try_writing_in(folder, f"{option}: {path}")


def check_output_folder(path: str | os.PathLike, option: str) -> Path:
    """The folder `path`, made if missing, or InputError '<option>: <path>: ...' when it cannot
    be made or written in (as check_output_file, for a command that writes several files)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option}: {path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option}: {path}: cannot make the folder: {exc.strerror or exc}") from None
    _try_writing_in(path, f"{option}: {path}")
    return path


def _try_writing_in(folder: Path, what: str) -> None:
    """Make and remove a temporary file in `folder`, or InputError '<what>: cannot write in ...'."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".check.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"{what}: cannot write in folder {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(tmp)


def write_yaml(path: str | os.PathLike, data: dict, header: str = "") -> None:
    """Write a mapping as YAML atomically; numpy values are converted to plain lists/floats."""
    body = yaml.safe_dump(to_plain(data), sort_keys=False, default_flow_style=None, width=100)
    atomic_write_text(path, header + body)


def to_plain(value: Any) -> Any:
    """numpy arrays and scalars -> Python lists and floats, recursively (for YAML and JSON)."""
    if isinstance(value, dict):
        return {key: to_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def require(data: dict, key: str, source: str) -> Any:
    """data[key], or an InputError naming the missing field."""
    if key not in data or data[key] is None:
        raise InputError(f"{source}: {key}: missing")
    return data[key]


def _nearest(key, known) -> str | None:
    """The known key `key` is most likely a misspelling of, or None."""
    near = difflib.get_close_matches(str(key), list(known), n=1)
    return near[0] if near else None


def check_keys(data: dict, known, source: str, where: str = "") -> None:
    """InputError naming the first key of `data` not in `known` and the nearest known one: a
    misspelt optional key would otherwise be ignored and its default silently used."""
    for key in data:
        if key not in known:
            near = _nearest(key, known)
            hint = f"did you mean {near!r}? " if near else ""
            raise InputError(
                f"{source}: {where}{key}: unknown key ({hint}expected one of {', '.join(known)})"
            )


def warn_misspelt_keys(data: dict, known, source: str, where: str = "") -> None:
    """For a format that allows keys of its own to other tools (geometry, cameras): a warning
    on stderr for each key not in `known` but close to one, which is ignored, so that a
    misspelt optional key is not silently left at its default. Other extra keys are allowed."""
    for key in data:
        near = None if key in known else _nearest(key, known)
        if near is not None:
            print(
                f"warning: {source}: {where}{key}: unknown key, ignored (did you mean {near!r}?)",
                file=sys.stderr,
            )


#: A plain decimal or scientific number: PyYAML (YAML 1.1) leaves 1e9 and 1e308 (no dot) strings.
_NUMBER_TEXT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def as_float(value: Any, field: str, source: str, *, positive: bool = False) -> float:
    """A finite float (optionally > 0) or an InputError naming the field; a string that is a
    plain decimal or scientific number (``1e9``) counts as that number."""
    if isinstance(value, str) and _NUMBER_TEXT.fullmatch(value):
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{source}: {field}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{source}: {field}: must be finite, got {value}")
    if positive and value <= 0:
        raise InputError(f"{source}: {field}: must be > 0, got {value}")
    return value


def as_array(value: Any, field: str, source: str, shape: tuple) -> np.ndarray:
    """A finite float array of the given shape (None in shape = any length) or an InputError."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{source}: {field}: expected numbers in shape {_shape_text(shape)}") from None
    if array.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, array.shape)):
        raise InputError(
            f"{source}: {field}: expected shape {_shape_text(shape)}, got {_shape_text(array.shape)}"
        )
    if not np.all(np.isfinite(array)):
        raise InputError(f"{source}: {field}: contains NaN or infinite values")
    return array


def _shape_text(shape: tuple) -> str:
    return "x".join("N" if n is None else str(n) for n in shape) or "scalar"
