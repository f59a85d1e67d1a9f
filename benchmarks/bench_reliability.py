"""Reliability: the fault matrix with its figures (simulated time, lockstep), fuzzing of the
decoder and the node's frame handler, and the soak with random faults.

Reference: every row ends with all legs stopped within 3 control periods
(15 ms) of the detection, or keeps running where that is the documented behaviour; zero
unhandled exceptions in the soak; zero frames with a bad CRC accepted; fuzzing >= 10 000
examples per property; soak >= 1 000 000 control cycles, no telemetry row lost, memory flat.
"""

from __future__ import annotations

import logging
import time

from harness.matrix import (
    KEEP_RUNNING,
    SELF_STOP_BOUND,
    SELF_STOPPING,
    STOP_BOUND,
    scenarios,
)
from harness.soak import soak

FUZZ_EXAMPLES = 10_000
SOAK_CYCLES = 1_000_000


def _ms(value) -> str:
    return "-" if value is None else f"{value:.0f}"


def _matrix(quick: bool) -> None:
    print(f"fault matrix (lockstep, simulated time; goal: stop <= {STOP_BOUND * 1e3:.0f} ms after detection, "
          f"or, for a leg the host cannot reach, <= {SELF_STOP_BOUND * 1e3:.0f} ms after its last buffered point)")
    print(f"{'row':38s} {'outcome':14s} {'detect ms':>9s} {'stop ms':>7s} {'still ms':>8s} "
          f"{'stop mm':>7s} {'rejected':>8s}  reason / notes")
    worst = worst_self_stop = 0.0
    for name, scenario in scenarios(quick):
        row = scenario()
        outcome = "keeps running" if row.kept_running else "stops"
        expected = (name in KEEP_RUNNING) == row.kept_running
        if name in SELF_STOPPING:
            worst_self_stop = max(worst_self_stop, row.extra.get("self-stop after the last buffered point, ms (worst)", 0.0))
        elif row.stop_ms is not None and not row.kept_running:
            worst = max(worst, row.stop_ms)
        distance = "-" if row.stop_distance_mm is None else f"{row.stop_distance_mm:.2f}"
        notes = "; ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.extra.items()
                          if k != "check_motion")
        reason = row.outcome if not row.kept_running else ""
        print(f"{row.name:38s} {outcome + ('' if expected else ' (!)'):14s} {_ms(row.detection_ms):>9s} "
              f"{_ms(row.stop_ms):>7s} {_ms(row.standstill_ms):>8s} {distance:>7s} {row.rejected:>8d}  "
              f"{reason[:90]}{' | ' + notes if notes else ''}")
    print(f"worst stop after detection: {worst:.0f} ms (goal <= {STOP_BOUND * 1e3:.0f} ms); worst self-stop after "
          f"the last buffered point: {worst_self_stop:.0f} ms (goal <= {SELF_STOP_BOUND * 1e3:.0f} ms)")


def _fuzz(quick: bool) -> None:
    examples = 500 if quick else FUZZ_EXAMPLES
    print(f"\nfuzzing (hypothesis, {examples} examples per property, random seed)")
    try:
        from harness.fuzz import fuzzers
    except ImportError:
        print("  skipped: fuzzing needs hypothesis, from the test extra (pip install -e '.[test]')")
        return
    for name, test in fuzzers(examples, derandomize=False).items():
        started = time.perf_counter()
        try:
            test()
            verdict = "pass"
        except AssertionError as exc:  # a falsifying example: print it, the run goes on
            verdict = f"FAIL: {str(exc).splitlines()[0][:120]}"
        wall = time.perf_counter() - started
        print(f"  {name:14s} {examples:6d} examples in {wall:6.1f} s ({examples / wall:6.0f}/s): {verdict}")


def _soak(quick: bool) -> None:
    cycles = 20_000 if quick else SOAK_CYCLES
    print(f"\nsoak ({cycles} control cycles, open loop, a random fault injected and cleared in every 4 s segment)")
    report = soak(cycles, seed=2026, trace_memory=quick)
    print(f"  cycles {report.cycles} in {report.wall_time:.0f} s ({report.rate:.0f} cycles/s, "
          f"{report.cycles * 0.005 / report.wall_time:.1f}x real time); segments {report.segments}, stops {report.stops}")
    print(f"  faults injected: {', '.join(f'{k} {v}' for k, v in sorted(report.faults_injected.items()))}")
    print(f"  stop reasons: {', '.join(f'{k} {v}' for k, v in sorted(report.stop_reasons.items()))}")
    print(f"  unhandled exceptions: {len(report.unhandled)} {report.unhandled[:3]}")
    print(f"  telemetry rows: {report.telemetry_rows} written, {report.telemetry_expected} expected "
          f"({report.telemetry_expected - report.telemetry_rows} lost)")
    print(f"  bad-CRC frames accepted: {report.bad_crc_accepted}")
    growth = report.rss_end - report.rss_start
    print(f"  RSS {report.rss_start / 2**20:.1f} MiB after the first segment -> {report.rss_end / 2**20:.1f} MiB "
          f"at the end ({growth / 2**20:+.2f} MiB, {growth / max(report.cycles, 1) * 1e5 / 2**10:+.1f} KiB per 100k cycles)")
    if report.heap_end:
        print(f"  traced Python heap: {report.heap_start / 2**20:.2f} -> {report.heap_end / 2**20:.2f} MiB")


def run(quick: bool) -> None:
    logging.getLogger("firmware_sim").setLevel(logging.ERROR)  # thousands of fault lines otherwise
    _matrix(quick)
    _fuzz(quick)
    _soak(quick)
