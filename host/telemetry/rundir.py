"""The run directory: one new folder per run, never overwriting an earlier one."""

from __future__ import annotations

import os
import re
from datetime import datetime, timezone
from pathlib import Path

from stewart_common.errors import InputError


def make_run_directory(root: str | os.PathLike, label: str) -> Path:
    """A new directory root/<UTC time>-<label> (e.g. 20261213T084700Z-sim); a suffix -2, -3, ...
    when that name exists, so an earlier run is never overwritten."""
    clean = re.sub(r"[^A-Za-z0-9._-]+", "-", label).strip("-") or "run"
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{root}: cannot create the log directory: {exc.strerror or exc}") from None
    for attempt in range(1, 1000):
        path = root / (f"{stamp}-{clean}" if attempt == 1 else f"{stamp}-{clean}-{attempt}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise InputError(f"{root}: too many runs named {stamp}-{clean}")
