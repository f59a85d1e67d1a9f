"""The run's summary.json, written atomically."""

from __future__ import annotations

import json
import math
import os

from stewart_common.files import atomic_write_text, to_plain


def write_summary(path: str | os.PathLike, data: dict) -> None:
    """The run's summary as indented JSON, written atomically; numpy values become plain
    numbers and non-finite numbers become null (JSON has no NaN)."""
    atomic_write_text(path, json.dumps(_finite(to_plain(data)), indent=2, allow_nan=False) + "\n")


def _finite(value):
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_finite(item) for item in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
