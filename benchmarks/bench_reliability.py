"""Reliability: the fault matrix with its figures (simulated time, lockstep), fuzzing of the
decoder and the node's frame handler, the soak with random faults, and rows across processes
(wall time: firmware_sim and stewart-host run as their own processes on a python-can-remote
bus, harness/bench.py): the firmware process killed mid-run, a stray device on the bus.

Reference: every row ends with all legs stopped within 3 control periods
(15 ms) of the detection, or keeps running where that is the documented behaviour; zero
unhandled exceptions in the soak; zero frames with a bad CRC accepted; fuzzing >= 10 000
examples per property; soak >= 1 000 000 control cycles, no telemetry row lost, memory flat.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import signal
import time
from collections import Counter
from pathlib import Path

from benchmarks.timing import print_table
from harness.bench import Bench, load_average, sigterm_exits
from harness.matrix import (
    KEEP_RUNNING,
    SELF_STOP_BOUND,
    SELF_STOPPING,
    STOP_BOUND,
    scenarios,
)
from harness.runlog import REFUSAL_FIELDS, CanLog
from harness.soak import soak
from host.telemetry.csvlog import read_telemetry
from stewart_common.canbus import RELAY_PRIORITY

FUZZ_EXAMPLES = 10_000
SOAK_CYCLES = 1_000_000
POSE = "0.05,0,0,0,0,0"
KILL_AFTER = 3.0  # s after the host's "moving from" line
EXIT_GOAL = 3.0  # s from the kill to the host's exit
STRAY_RATES = (100, 1000)  # frames/s


def _ms(value) -> str:
    return "-" if value is None else f"{value:.0f}"


def _matrix(quick: bool) -> None:
    print(
        f"fault matrix (lockstep, simulated time; goal: stop <= {STOP_BOUND * 1e3:.0f} ms after detection, "
        f"or, for a leg the host cannot reach, <= {SELF_STOP_BOUND * 1e3:.0f} ms after its last buffered point)"
    )
    print(
        f"{'row':38s} {'outcome':14s} {'detect ms':>9s} {'stop ms':>7s} {'still ms':>8s} "
        f"{'stop mm':>7s} {'rejected':>8s}  reason / notes"
    )
    worst = worst_self_stop = 0.0
    for name, scenario in scenarios(quick):
        row = scenario()
        outcome = "keeps running" if row.kept_running else "stops"
        expected = (name in KEEP_RUNNING) == row.kept_running
        if name in SELF_STOPPING:
            worst_self_stop = max(
                worst_self_stop, row.extra.get("self-stop after the last buffered point, ms (worst)", 0.0)
            )
        elif row.stop_ms is not None and not row.kept_running:
            worst = max(worst, row.stop_ms)
        distance = "-" if row.stop_distance_mm is None else f"{row.stop_distance_mm:.2f}"
        notes = "; ".join(
            f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
            for k, v in row.extra.items()
            if k != "check_motion"
        )
        reason = row.outcome if not row.kept_running else ""
        print(
            f"{row.name:38s} {outcome + ('' if expected else ' (!)'):14s} {_ms(row.detection_ms):>9s} "
            f"{_ms(row.stop_ms):>7s} {_ms(row.standstill_ms):>8s} {distance:>7s} {row.rejected:>8d}  "
            f"{reason[:90]}{' | ' + notes if notes else ''}"
        )
    print(
        f"worst stop after detection: {worst:.0f} ms (goal <= {STOP_BOUND * 1e3:.0f} ms); worst self-stop after "
        f"the last buffered point: {worst_self_stop:.0f} ms (goal <= {SELF_STOP_BOUND * 1e3:.0f} ms)"
    )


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
    print(
        f"\nsoak ({cycles} control cycles, open loop, a random fault injected and cleared in every 4 s segment)"
    )
    report = soak(cycles, seed=2026, trace_memory=quick)
    print(
        f"  cycles {report.cycles} in {report.wall_time:.0f} s ({report.rate:.0f} cycles/s, "
        f"{report.cycles * 0.005 / report.wall_time:.1f}x real time); segments {report.segments}, stops {report.stops}"
    )
    print(f"  faults injected: {', '.join(f'{k} {v}' for k, v in sorted(report.faults_injected.items()))}")
    print(f"  stop reasons: {', '.join(f'{k} {v}' for k, v in sorted(report.stop_reasons.items()))}")
    print(f"  unhandled exceptions: {len(report.unhandled)} {report.unhandled[:3]}")
    print(
        f"  telemetry rows: {report.telemetry_rows} written, {report.telemetry_expected} expected "
        f"({report.telemetry_expected - report.telemetry_rows} lost)"
    )
    print(f"  bad-CRC frames accepted: {report.bad_crc_accepted}")
    growth = report.rss_end - report.rss_start
    print(
        f"  RSS {report.rss_start / 2**20:.1f} MiB after the first segment -> {report.rss_end / 2**20:.1f} MiB "
        f"at the end ({growth / 2**20:+.2f} MiB, {growth / max(report.cycles, 1) * 1e5 / 2**10:+.1f} KiB per 100k cycles)"
    )
    if report.heap_end:
        print(f"  traced Python heap: {report.heap_start / 2**20:.2f} -> {report.heap_end / 2**20:.2f} MiB")


# -- across processes (wall time) ---------------------------------------------------------------


def _logs_complete(run) -> tuple[bool, str]:
    """summary.json written and naming the failure, can.log and telemetry.csv readable."""
    if run.run_directory is None:
        return False, "no run directory"
    notes, ok = [], True
    try:
        summary = json.loads((run.run_directory / "summary.json").read_text())
        named = any(run.last_line.split("error: ", 1)[-1] in fault for fault in summary.get("faults", []))
        notes.append(f"summary.json ok{'' if named else ' (reason NOT in faults)'}")
        ok &= named
    except (OSError, ValueError) as exc:
        notes.append(f"summary.json: {exc}")
        ok = False
    try:
        notes.append(f"can.log {len(CanLog(run.run_directory / 'can.log')):,} frames")
    except Exception as exc:  # a truncated last line, an unreadable file
        notes.append(f"can.log: {exc}")
        ok = False
    try:
        rows = len(read_telemetry(run.run_directory / "telemetry.csv")["t_s"])
        notes.append(f"telemetry.csv {rows:,} rows")
        ok &= rows > 0
    except Exception as exc:
        notes.append(f"telemetry.csv: {exc}")
        ok = False
    return ok, ", ".join(notes)


def _kill_firmware(directory: Path, lockstep: bool, hold: float) -> tuple:
    """(run, s from the kill to the host's exit, whether the host was still streaming
    setpoints at the kill: a real-time run on a loaded machine may have stopped by itself)."""
    with Bench(directory) as bench:
        bench.start_bus()
        firmware = bench.start_firmware(lockstep=lockstep)
        host = bench.start_host("--pose", POSE, "--hold", f"{hold:g}", lockstep=lockstep)
        seen = bench.wait_for_text(host, "moving from", 120.0)
        if seen is None:
            return bench.finish_host(host, 60.0), math.nan, False
        time.sleep(max(0.0, seen + KILL_AFTER - time.monotonic()))
        killed, killed_wall = time.monotonic(), time.time()
        firmware.send(signal.SIGKILL)
        run = bench.finish_host(host, timeout=60.0)
    log = CanLog(run.run_directory / "can.log") if run.run_directory else None
    span = log.setpoint_span() if log is not None else None
    streaming = span is not None and span[1] >= killed_wall - 0.1
    return run, (run.ended - killed) if run.ended else math.nan, streaming, _after_kill(log, killed_wall)


def _after_kill(log: CanLog | None, killed: float) -> str:
    """What the host sent after the kill (log time from the kill, s): its rounds of
    QUICK_STOP commands, how long it repeated ESTOP, its last frame."""
    if log is None:
        return ""
    commands = log.t[log.of("command") & (log.t > killed)] - killed
    estops = log.t[log.of("estop") & (log.t > killed)] - killed
    rounds = (
        [commands[0]] + [b for a, b in itertools.pairwise(commands) if b - a > 0.05] if len(commands) else []
    )
    spans, start = [], None
    for a, b in zip(estops, list(estops[1:]) + [None]):
        start = a if start is None else start
        if b is None or b - a > 0.1:
            spans.append(f"{start:.2f}-{a:.2f}")
            start = None
    last = float(log.t[log.t > killed].max() - killed) if (log.t > killed).any() else math.nan
    return (
        f"QUICK_STOP rounds at {', '.join(f'{r:.2f}' for r in rounds) or '-'} s; ESTOP repeated "
        f"{', '.join(spans) or '-'} s; last frame {last:.2f} s"
    )


ATTEMPTS = 3  # a real-time run that stops by itself before the kill is tried again
#: How a real-time run ends when the machine held it up (the host's own stalls, the relay's):
#: such a run of row h is tried again; a stop for any other reason is the stray device's doing.
LOAD_SYMPTOMS = (
    "SETPOINT_TIMEOUT",
    "no status for",
    "no STATUS from any node",
    "no valid vision measurement",
    "no heartbeat for",
)


def _kills(quick: bool, directory: Path) -> None:
    rows, details = [], []
    before = load_average()
    for label, lockstep in (("lockstep", True), ("real time", False)):
        failed = []
        for attempt in range(ATTEMPTS):
            run, wall, streaming, sent = _kill_firmware(
                directory / f"g-{label.replace(' ', '-')}-{attempt}", lockstep, 20.0
            )
            if streaming:
                break
            failed.append(run.last_line.split("error: ", 1)[-1][:80])
        complete, notes = _logs_complete(run)
        rows.append(
            (
                label,
                f"{attempt + 1}" + (f" (before: {'; '.join(failed)})" if failed else ""),
                f"{wall:.2f}" if streaming else "-",
                run.status,
                run.last_line[:110],
                ("complete: " if complete else "INCOMPLETE: ") + notes,
            )
        )
        details.append(
            f"  {label}: after the kill (s): {sent}; exit {wall:.2f} s (the rest: closing the bus, the "
            f"summary, tracking.png)"
        )
    print_table(
        f"\ng. firmware_sim killed (SIGKILL) {KILL_AFTER:g} s into `stewart-host run --pose {POSE} --hold 20` "
        f"(wall time; goal: exit 1 within {EXIT_GOAL:g} s, one-line reason, logs complete) "
        f"[{before} -> {load_average()}]",
        (
            "clocks",
            "attempt (runs that stopped by themselves before the kill)",
            "kill -> host exit s",
            "exit",
            "reason (host's last stderr line)",
            "logs",
        ),
        rows,
    )
    print("\n".join(details))


#: What a frame of each kind would do to an ENABLED node if taken (CRC matched by chance and
#: the alive counter within its window), and which of them count as harmful.
HARM = {
    "setpoint": "position beyond the soft stroke: trips STROKE_LIMIT at once (checked before plausibility)",
    "command": "DISABLE, HOME or QUICK_STOP: obeyed (the run stops, or the leg homes)",
    "sync": "a time 0.1-0.5 s ahead (400 of 4096 values): the node's clock jumps past its buffer, "
    "which runs dry",
    "param_request": "none while ENABLED (writable in DISABLED and FAULT only)",
    "host_heartbeat": "none (keeps the node's heartbeat watchdog fed)",
}
ALIVE_WINDOW = 3 / 15  # the alive counter takes a jump of 1..3 of its 15 values
SYNC_AHEAD = 400 / 4096


def _forgery_rates(frames: int) -> list[tuple]:
    """How often StrayDevice frames would be obeyed: of `frames` random frames, those the codec
    decodes (their CRC-8 matches by chance), and of those the ones that would harm an ENABLED
    node if the alive counter took them."""
    from firmware_sim.config import default_config
    from harness.faults import StrayDevice
    from protocol import Command, ProtocolError, default_codec

    limits = default_config().limits
    codec, device = default_codec(), StrayDevice(1000, seed=12345)
    decoded, harmful = Counter(), Counter()
    for _ in range(frames):
        msg = device.frame()
        try:
            frame = codec.decode(msg)
        except ProtocolError:
            continue
        decoded[frame.kind] += 1
        signals = frame.signals
        if frame.kind == "setpoint" and not limits.stroke_min <= signals["position"] <= limits.stroke_max:
            harmful[frame.kind] += 1
        elif frame.kind == "command" and signals["command"] in (
            Command.DISABLE,
            Command.HOME,
            Command.QUICK_STOP,
        ):
            harmful[frame.kind] += 1
    rows = []
    for kind in sorted(HARM):
        count = decoded[kind]
        bad = harmful[kind] if kind != "sync" else count * SYNC_AHEAD
        per_frame = bad / frames * ALIVE_WINDOW
        rows.append(
            (
                kind,
                count,
                f"{count / frames:.1e}",
                HARM[kind],
                f"{bad:.1f}" if kind == "sync" else bad,
                " / ".join(f"{per_frame * rate * 3600:.1f}" for rate in STRAY_RATES) if bad else "0",
            )
        )
    return rows


def _strays(quick: bool, directory: Path) -> None:
    hold = 3.0 if quick else 20.0
    rows, counts = [], []
    before = load_average()
    for rate, lockstep in [(rate, lockstep) for lockstep in (False, True) for rate in STRAY_RATES]:
        earlier = []
        for attempt in range(ATTEMPTS):
            with Bench(directory / f"h-{rate}-{'lockstep' if lockstep else 'realtime'}-{attempt}") as bench:
                bench.start_bus()
                bench.start_firmware(lockstep=lockstep)
                stray = bench.start_stray(rate, seed=rate + attempt)
                run = bench.finish_host(
                    bench.start_host("--pose", POSE, "--hold", f"{hold:g}", lockstep=lockstep),
                    timeout=hold + 120.0,
                )
                stray.stop()
            if run.status == 0 or not any(symptom in run.last_line for symptom in LOAD_SYMPTOMS):
                break
            earlier.append(run.last_line.split("error: ", 1)[-1][:70])
        clocks = ("lockstep" if lockstep else "real time") + (
            f" (attempt {attempt + 1}; before: {'; '.join(earlier)})" if earlier else ""
        )
        try:
            sent = json.loads(stray.summary.read_text())
        except (OSError, ValueError):
            sent = {"sent": "?", "decodable_by_kind": {}}
        if run.run_directory is None:
            rows.append((rate, clocks, sent["sent"], f"exit {run.status}: {run.last_line[:100]}", ""))
            continue
        log = CanLog(run.run_directory / "can.log")
        diagnostics = log.diagnostics()
        per_node = " ".join(f"{n}:{d.refused_total}" for n, d in diagnostics.items())
        reasons = Counter()
        for d in diagnostics.values():
            reasons.update(d.refused)
        rows.append(
            (
                rate,
                clocks,
                sent["sent"],
                "ok" if run.status == 0 else f"exit {run.status}: {run.last_line[:100]}",
                ", ".join(f"{k} {v}" for k, v in sorted(sent["decodable_by_kind"].items())) or "none",
            )
        )
        counts.append(
            (
                rate,
                clocks,
                per_node,
                ", ".join(f"{k} {reasons[k]}" for k in REFUSAL_FIELDS),
                ", ".join(f"{k} {v}" for k, v in sorted(log.host_refusals.items())) or "0",
            )
        )
    print_table(
        f"\nh. a stray device (harness.faults.StrayDevice, its own process and bus connection) from before "
        f"bring-up to the end of a closed-loop run (--pose {POSE} --hold {hold:g}; in lockstep the stray "
        f"still sends per second of wall time) [{before} -> {load_average()}]",
        ("frames/s", "clocks", "stray frames sent", "run", "stray frames whose CRC matched, by kind"),
        rows,
    )
    print_table(
        "   refused frames",
        (
            "frames/s",
            "clocks",
            "refused per node (DIAGNOSTIC sums)",
            "the nodes' by reason",
            "the host's (replayed from its CAN log)",
        ),
        counts,
    )
    print(
        "  The host does not print or record its own counts; the figure above replays its CAN log through the"
        " host's receive rule.\n  On a real bus a foreign sender on the host's identifiers also causes bit errors"
        " and error frames whenever both transmit at once (CAN arbitration does not resolve two senders of one id);"
        " the loopback bench, which has no bit timing, cannot show those."
    )
    frames = 100_000 if quick else 1_000_000
    print_table(
        f"  what such frames can do: of {frames:,} StrayDevice frames, those whose CRC-8 matches by chance, "
        f"and what an ENABLED node does with one the alive counter takes (1 in 5)",
        (
            "decoded as",
            "frames",
            "share",
            "harm if taken",
            "harmful",
            f"expected harmful per hour at {' / '.join(map(str, STRAY_RATES))} frames/s",
        ),
        _forgery_rates(frames),
    )


def _processes(quick: bool) -> None:
    print(
        "\nacross processes (wall time: firmware_sim and stewart-host run as processes on a python-can-remote bus "
        f"on 127.0.0.1, stewart-relay at SCHED_FIFO {RELAY_PRIORITY} where allowed)"
    )
    from benchmarks.bench_realtime import bench_directory

    with sigterm_exits(), bench_directory("bench-reliability-") as tmp:
        _kills(quick, Path(tmp))
        _strays(quick, Path(tmp))


def run(quick: bool) -> None:
    logging.getLogger("firmware_sim").setLevel(logging.ERROR)  # thousands of fault lines otherwise
    _processes(quick)
    _matrix(quick)
    _fuzz(quick)
    _soak(quick)
