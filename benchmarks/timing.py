"""Timing helpers shared by the benchmarks: best-of-N wall time per call."""

from __future__ import annotations

import time
from collections.abc import Callable


def per_call_seconds(function: Callable[[], object], calls: int, repeats: int = 5) -> float:
    """Best (least disturbed) mean seconds per call over `repeats` rounds of `calls` calls."""
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        for _ in range(calls):
            function()
        best = min(best, (time.perf_counter() - started) / calls)
    return best


def paired_per_call_seconds(
    first: Callable[[], object], second: Callable[[], object], calls: int, repeats: int = 9
) -> tuple[float, float]:
    """per_call_seconds of two functions in alternating rounds, so that both meet the same
    load from other jobs: best mean seconds per call of each, (first, second)."""
    best = [float("inf"), float("inf")]
    for _ in range(repeats):
        for slot, function in enumerate((first, second)):
            started = time.perf_counter()
            for _ in range(calls):
                function()
            best[slot] = min(best[slot], (time.perf_counter() - started) / calls)
    return best[0], best[1]


def print_table(title: str, header: tuple[str, ...], rows: list[tuple]) -> None:
    """A plain aligned text table."""
    cells = [tuple(str(c) for c in header)] + [tuple(str(c) for c in row) for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    print(title)
    for n, row in enumerate(cells):
        print(
            "  "
            + "  ".join(
                cell.ljust(w) if i == 0 or n == 0 else cell.rjust(w)
                for i, (cell, w) in enumerate(zip(row, widths))
            )
        )
        if n == 0:
            print("  " + "  ".join("-" * w for w in widths))
