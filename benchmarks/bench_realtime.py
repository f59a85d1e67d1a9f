"""Real time across processes: the bench as a user runs it (docs/closed-loop.md, "A bench"),
each part its own process (python-can-remote server on 127.0.0.1, firmware_sim, stewart-host
run with its vision child), under CPU burners and freezes of the host, measured from what the
runs leave (the host's CAN log, telemetry and exit, firmware_sim --record). harness/bench.py
starts and stops the processes; harness/runlog.py reads the logs.

Rows (protocol/SPEC.md, version 2: the nodes keep the time; the host streams 100 ms ahead):
  a. the bench recipe 20 times in a row beside one CPU burner: successes, each failure's reason;
  b. a 10-minute closed-loop hold beside one burner (no stop expected), then beside two: SYNC
     periods from the CAN log, the nodes' DIAGNOSTIC lead_min and sync_gap, host stalls;
  c. the host frozen (SIGSTOP) for 50 ms in the middle of a 30 mm/s move: no stop expected; from
     the record, each leg's largest deviation from its node's setpoint path (goal <= 20 um) and
     whether that path followed the host's points (buffer lead never 0);
  d. frozen for 1 s: every node stops by itself within 15 ms of its buffer's last point (goal),
     the leg travel after it (2 m/s^2), the host's exit 1 and its one-line reason;
  e. the bus load of the hold's CAN log: steady state (budget 40 %) and per SYNC window (60 %);
  f. the CPU of each process over a 30 s hold, cameras at 50 Hz and at 1 Hz, with the SYNC periods.

Row a runs the recipe as docs/closed-loop.md gives it (stewart-relay, at SCHED_FIFO RELAY_PRIORITY where
allowed, below the host's and firmware_sim's own priority), and as often with python-can-remote's
own server at a normal priority in its place, to show what the relay's priority is worth; rows
b-f use stewart-relay.
Figures are measured, never asserted; every table names the machine's load (other jobs share it).
The processes' files and run directories go to a temporary directory, or are kept under
$STEWART_BENCH_DIR.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.timing import print_table
from firmware_sim.config import default_config
from harness.bench import (
    Bench,
    Run,
    cpu_seconds,
    load_average,
    policy,
    sigterm_exits,
    vision_child,
)
from harness.runlog import (
    CanLog,
    Record,
    deviation,
    path_versus_points,
    period_stats,
    self_stop,
)
from host.loop.link import DEFAULT_LEAD, STALL
from host.telemetry.csvlog import read_telemetry
from protocol import NodeState
from protocol.busload import BUDGET, PEAK_BUDGET
from stewart_common.canbus import RELAY_PRIORITY

POSE = "0.05,0,0,0,0,0"  # the bench recipe's --pose
#: A 30 mm/s move along x (trapezoid: 0.15 s to speed, 3.2 s at it), then a short hold.
MOVE = """profile: trapezoid
max_velocity: [0.03, 0.03, 0.03, 0.1, 0.1, 0.1]
max_acceleration: [0.2, 0.2, 0.2, 0.5, 0.5, 0.5]
moves:
  - pose: [0.10, 0.0, 0.0, 0.0, 0.0, 0.0]
    hold: 0.5
"""
#: When to freeze the host, from its "moving from" line (s): the lead, then 1.7 s of the move,
#: in the middle of its constant-speed part.
FREEZE_AT = DEFAULT_LEAD + 1.7
DECELERATION = 2.0  # m/s^2, firmware_sim's controlled stop
DIAGNOSTIC_PERIOD = default_config().timing.diagnostic_period  # s, how much time a DIAGNOSTIC report covers
SELF_STOP_GOAL = 0.015  # s
DEVIATION_GOAL = 20e-6  # m
#: The relay of every row (stewart-relay, harness.bench.start_bus), named in the titles.
RELAY = f"stewart-relay at SCHED_FIFO {RELAY_PRIORITY}"
#: The bench recipe's `--lead` (s): four processes on two cores need more than the default.
RECIPE_LEAD = "0.25"
ATTEMPTS = 3  # row f: a hold that stops by itself inside the CPU window is run again


@dataclass(frozen=True)
class Settings:
    repeats: int  # a
    hold: float  # b, s
    cpu_window: float  # f, s


FULL, QUICK = (
    Settings(repeats=20, hold=600.0, cpu_window=30.0),
    Settings(repeats=2, hold=10.0, cpu_window=5.0),
)


def _um(value: float) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value * 1e6:.1f}"


def _ms(value, digits: int = 1) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _stats(p: dict) -> str:
    return "-" if not p["n"] else f"{p['mean']:.3f} / {p['std']:.3f} / {p['p99']:.2f} / {p['max']:.2f}"


def _streaming(run: Run, log: CanLog | None = None) -> dict:
    """Figures of a run's streaming span (first to last setpoint in its CAN log)."""
    if run.run_directory is None or not (run.run_directory / "can.log").exists():
        return {}
    log = log or CanLog(run.run_directory / "can.log")
    span = log.setpoint_span()
    if span is None:
        return {"log": log}
    periods = log.sync_periods(*span)
    # A report gives the least lead of the period before it: the first ones of the span also
    # cover the node ENABLED before its first point arrived (lead 0, by definition).
    diagnostics = log.diagnostics(span[0] + DIAGNOSTIC_PERIOD, span[1])
    leads = [d.lead_min for d in diagnostics.values() if d.lead_min is not None]
    gaps = [d.sync_gap for d in diagnostics.values() if d.sync_gap is not None]
    return {
        "log": log,
        "span": span,
        "seconds": span[1] - span[0],
        "sync": period_stats(periods),
        "stalls": int((periods > STALL * 1e3).sum()),
        "diagnostics": diagnostics,
        "lead_min": min(leads) if leads else None,
        "sync_gap": max(gaps) if gaps else None,
        "status_gap": log.status_gap(*span),
        "enable": log.enable_to_stream(),
        "latency": period_stats(log.reply_latency(*span)),
    }


def _vision_rate(run: Run) -> float:
    try:
        telemetry = read_telemetry(run.run_directory / "telemetry.csv")
    except Exception:  # a run that ended before writing rows
        return math.nan
    t = telemetry["t_s"]
    return (
        float(np.isfinite(telemetry["measured_x_m"]).sum() / t[-1]) if len(t) > 1 and t[-1] > 0 else math.nan
    )


def _outcome(run: Run) -> str:
    if run.status == 0:
        return "ok"
    return (
        f"exit {run.status}: {run.last_line}"
        if run.status is not None
        else f"killed after the timeout: {run.last_line}"
    )


# -- a. the recipe 20 times ---------------------------------------------------------------------


def row_a(settings: Settings, directory: Path) -> None:
    """The bench recipe `repeats` times beside one burner, and as often with python-can-remote's
    own server at a normal priority as the relay, the two in alternating runs so that both meet
    the same load from other jobs."""
    variants = {"stewart-relay": False, "python -m can_remote": True}  # name: plain
    before = load_average()
    results = {name: [] for name in variants}
    notes = set()
    with Bench(directory / "a-burner") as burners:
        burners.start_burners(1)
        for index in range(settings.repeats):
            for name, plain in variants.items():
                with Bench(directory / f"a-{'plain' if plain else 'relay'}{index:02d}") as bench:
                    try:
                        bench.start_bus(plain=plain)
                        if not plain and not bench.server_realtime:
                            notes.add(
                                "SCHED_FIFO not permitted here: stewart-relay ran at a normal priority too"
                            )
                        bench.start_firmware()
                        run = bench.finish_host(
                            bench.start_host("--pose", POSE, "--lead", RECIPE_LEAD), timeout=120.0
                        )
                    except RuntimeError as exc:  # the bench itself did not come up
                        results[name].append((index, None, f"bench: {exc}", {}))
                        continue
                results[name].append((index, run, _outcome(run), _streaming(run)))
    after = load_average()
    for name, runs in results.items():
        ok = sum(1 for _, run, _, _ in runs if run is not None and run.status == 0)
        rows = []
        for index, run, outcome, figures in runs:
            sync, latency = figures.get("sync", {"n": 0}), figures.get("latency", {"n": 0})
            lead, gap = figures.get("lead_min"), figures.get("sync_gap")
            rows.append(
                (
                    index + 1,
                    f"{run.wall:.1f}" if run else "-",
                    _ms(figures.get("enable"), 0),
                    _ms(sync.get("max")) if sync["n"] else "-",
                    _ms(figures.get("status_gap")),
                    f"{latency['p50']:.1f} / {latency['max']:.1f}" if latency["n"] else "-",
                    "-" if lead is None else lead,
                    "-" if gap is None else gap,
                    outcome[:150],
                )
            )
        how = (
            f"the recipe's: {RELAY}, firmware_sim and stewart-host at their own SCHED_FIFO 10"
            if not variants[name]
            else "NOT the recipe's: python-can-remote's own server at a normal priority as the relay"
        )
        print_table(
            f"a. the bench recipe (relay, firmware_sim, stewart-host --pose {POSE} --lead {RECIPE_LEAD}, "
            "default 2 s hold) beside one "
            f"CPU burner, {how}: {ok}/{settings.repeats} succeeded [{before} -> {after}; the two series alternate]",
            (
                "run",
                "wall s",
                "ENABLE -> 1st point ms",
                "SYNC max ms (host)",
                "STATUS gap max ms",
                "SYNC -> STATUS p50 / max ms",
                "lead_min ms",
                "sync_gap ms (nodes)",
                "outcome (host's last stderr line)",
            ),
            rows,
        )
        print()
    for note in sorted(notes):
        print(f"  ({note})")
    print(
        "  SYNC -> STATUS: from the host's SYNC to node 1's reply as the relay put it on its bus; a backlog on the "
        "way there\n  shows as a growing latency, not as a gap, so the host's silence checks do not see it while "
        "the nodes' buffers drain.\n"
    )


# -- b. the long hold, e. its bus load ------------------------------------------------------------


def _hold(directory: Path, burners: int, hold: float) -> tuple[Run, dict, str]:
    before = load_average()
    with Bench(directory) as bench:
        bench.start_bus()
        bench.start_firmware()
        bench.start_burners(burners)
        run = bench.finish_host(bench.start_host("--pose", POSE, "--hold", f"{hold:g}"), timeout=hold + 180.0)
    return run, _streaming(run), f"{before} -> {load_average()}"


def row_b_e(settings: Settings, directory: Path, burner_counts: tuple[int, ...] = (1, 2)) -> None:
    """The long hold beside each count of burners (one hold can be re-run alone), then its bus load."""
    held = {}
    for burners in burner_counts:
        run, figures, load = _hold(directory / f"b{burners}", burners, settings.hold)
        held[burners] = (run, figures, load)
        title = (
            f"b. closed-loop hold of {settings.hold:g} s (--pose {POSE} --hold {settings.hold:g}) beside "
            f"{burners} CPU burner{'s' if burners > 1 else ''}, {RELAY} [{load}]"
        )
        if not figures.get("span"):
            print(f"{title}\n  no streaming: {_outcome(run)}\n")
            continue
        stopped = run.status != 0
        log = figures["log"]
        emcy = log.first_emcy()
        when = (
            f"after {figures['seconds']:.1f} s of streaming (first EMCY {emcy - figures['span'][0]:.1f} s in)"
            if stopped and emcy
            else f"after {figures['seconds']:.1f} s of streaming"
            if stopped
            else ""
        )
        d = figures["diagnostics"]
        rows = [
            ("outcome", "no stop" if not stopped else f"STOPPED {when}: {_outcome(run)}", "no stop"),
            (
                "streamed (first to last setpoint)",
                f"{figures['seconds']:.1f} s",
                f"{settings.hold:g} s + move",
            ),
            (
                "SYNC period mean / std / p99 / max (host CAN log)",
                f"{_stats(figures['sync'])} ms",
                "5 ms; < lead",
            ),
            (
                "SYNC -> STATUS latency p50 / p99 / max (node 1, see row a)",
                f"{figures['latency']['p50']:.1f} / {figures['latency']['p99']:.1f} / {figures['latency']['max']:.1f} ms"
                if figures["latency"]["n"]
                else "-",
                "< lead (100 ms)",
            ),
            (
                "host stalls (SYNC gaps > 15 ms, the host's STALL rule)",
                f"{figures['stalls']} (longest {figures['sync']['max']:.1f} ms)",
                "0",
            ),
            (
                "DIAGNOSTIC lead_min per node, min over the run",
                " ".join(f"{n}:{v.lead_min if v.lead_min is not None else '-'}" for n, v in d.items())
                + " ms",
                "> 0",
            ),
            (
                "DIAGNOSTIC sync_gap per node, max over the run",
                " ".join(f"{n}:{v.sync_gap if v.sync_gap is not None else '-'}" for n, v in d.items())
                + " ms",
                "",
            ),
            ("vision measurements (telemetry)", f"{_vision_rate(run):.1f} Hz", "50 Hz"),
        ]
        print_table(title, ("figure", "measured", "goal"), rows)
        print(
            "  (the host keeps a stall count, LinkManager.counters['stalls'], but neither prints nor records it:"
            " the figure above applies its rule to the SYNCs in its CAN log)\n"
        )
    for burners, (_, figures, load) in held.items():
        if not figures.get("span"):
            continue
        load_figures = figures["log"].bus_load(*figures["span"])
        rows = [
            (
                "steady state, all frames over the streaming span",
                f"{load_figures.bits_per_second:,.0f} bit/s = {load_figures.load * 100:.2f} %",
                f"<= {BUDGET * 100:.0f} % (SPEC.md: 35.16 %)",
            ),
            ("SYNC windows (one host cycle + the replies to the SYNC before)", f"{load_figures.windows}", ""),
            (
                "busiest window, all (log order)",
                f"{load_figures.busiest() * 100:.1f} % of 5 ms",
                f"<= {PEAK_BUDGET * 100:.0f} %",
            ),
            ("windows above 60 %, all", f"{load_figures.above()}", "0"),
            (
                "windows holding late replies (> 6 STATUS: delivered in a burst by the remote bench)",
                f"{load_figures.bunched}",
                "",
            ),
            (
                "busiest window without such a burst",
                f"{load_figures.busiest(unbunched=True) * 100:.1f} %",
                f"<= {PEAK_BUDGET * 100:.0f} % (SPEC.md steady: 38.5 %)",
            ),
            ("windows above 60 % without a burst", f"{load_figures.above(unbunched=True)}", "0"),
            (
                "window p50 / p99 / p99.9",
                f"{load_figures.percentile(50) * 100:.1f} / "
                f"{load_figures.percentile(99) * 100:.1f} / {load_figures.percentile(99.9) * 100:.1f} %",
                "",
            ),
        ]
        print_table(
            f"e. bus load of the b-row hold beside {burners} burner(s) ({RELAY}), from its CAN log (worst-case bit "
            f"stuffing, 1 Mbit/s; remote-bench time stamps are host receive times, so windows are taken "
            f"between SYNCs in log order) [{load}]",
            ("figure", "measured", "budget"),
            rows,
        )
        print()


# -- c, d. freezes ----------------------------------------------------------------------------


def _frozen_run(directory: Path, duration: float, *options: str):
    """A 30 mm/s move with the host SIGSTOPped for `duration` in its middle; (run, freeze,
    record, wraps, load)."""
    before = load_average()
    move = directory / "move.yaml"
    directory.mkdir(parents=True, exist_ok=True)
    move.write_text(MOVE)
    record_path = directory / "record.npz"
    with Bench(directory) as bench:
        bench.start_bus()
        firmware = bench.start_firmware(record=record_path)
        host = bench.start_host("--trajectory", str(move), *options)
        seen = bench.wait_for_text(host, "moving from", 120.0)
        freeze = bench.freeze(host, after=FREEZE_AT, duration=duration, start=seen) if seen else None
        run = bench.finish_host(host, timeout=120.0)
        firmware.stop()
    record = Record(record_path) if record_path.exists() else None
    wraps = record.wraps(firmware.stop_sent) if record is not None and firmware.stop_sent else 0.0
    return run, freeze, record, wraps, f"{before} -> {load_average()}"


#: A stream alive at the SIGSTOP sent its last point at most this long before it (s): a few
#: SYNC periods (a frozen host sends nothing more, and after a long freeze nothing at all).
STREAMING_AT_FREEZE = 0.050


def _stopped_before(run: Run, freeze) -> bool:
    """Did the run's streaming end before the freeze began (a failure of its own)?"""
    if run.run_directory is None or not (run.run_directory / "can.log").exists():
        return True
    span = CanLog(run.run_directory / "can.log").setpoint_span()
    return (
        span is None or span[1] - (time.time() - time.monotonic()) < freeze.stopped_at - STREAMING_AT_FREEZE
    )


def row_c(directory: Path) -> None:
    for label, options in (("open loop", ("--open-loop",)), ("closed loop", ())):
        run, freeze, record, wraps, load = _frozen_run(
            directory / f"c-{label.replace(' ', '-')}", 0.050, *options
        )
        title = f"c. host SIGSTOPped for 50 ms in the middle of a 30 mm/s move ({label}, {RELAY}) [{load}]"
        if freeze is None or freeze.stopped_at is None or record is None:
            print(f"{title}\n  not frozen (the run had ended): {_outcome(run)}\n")
            continue
        if run.status != 0 and _stopped_before(run, freeze):
            print(f"{title}\n  the run had stopped before the freeze: {_outcome(run)}\n")
            continue
        log = CanLog(
            run.run_directory / "can.log", points=True, wall_minus_bus=time.time() - time.monotonic()
        )
        s0, s1 = freeze.stopped_at - wraps, freeze.continued_at - wraps
        rows = []
        worst = 0.0
        for node in record.node_ids:
            window = record.window(node, s0, s1 + 0.1)
            lead = record.column("lead", node)[window]
            speed = (
                np.abs(np.diff(record.column("setpoint", node)[record.window(node, s0 - 0.01, s0)])).mean()
                / 0.001
            )
            here = deviation(record, node, s0, s1 + 0.1)
            before = deviation(record, node, s0 - 0.1 - (s1 - s0), s0 - 0.1)
            against, count = path_versus_points(record, log.points, node, s0 - 0.1, s1 + 0.2, wraps)
            worst = max(worst, here)
            rows.append(
                (
                    node,
                    f"{speed * 1e3:.1f}",
                    _um(here),
                    _um(before),
                    f"{lead.min() * 1e3:.0f}" if len(lead) else "-",
                    f"{_um(against)} ({count})",
                )
            )
        print_table(
            f"{title}\n  frozen {freeze.frozen_for * 1e3:.1f} ms (time.monotonic); host {_outcome(run)}; "
            f"worst deviation {worst * 1e6:.1f} um (goal <= {DEVIATION_GOAL * 1e6:.0f} um)",
            (
                "node",
                "leg speed mm/s",
                "|ext - setpoint| max um, freeze + 100 ms",
                "same, a window as long just before",
                "buffer lead min ms (record)",
                "path vs host points max um (points)",
            ),
            rows,
        )
        print()


def row_d(directory: Path) -> None:
    run, freeze, record, wraps, load = _frozen_run(directory / "d", 1.0)
    title = f"d. host SIGSTOPped for 1 s in the middle of a 30 mm/s move (closed loop, {RELAY}) [{load}]"
    if freeze is None or freeze.stopped_at is None or record is None:
        print(f"{title}\n  not frozen (the run had ended): {_outcome(run)}\n")
        return
    if _stopped_before(run, freeze):
        print(f"{title}\n  the run had stopped before the freeze: {_outcome(run)}\n")
        return
    s0 = freeze.stopped_at - wraps
    rows, worst = [], 0.0
    for node in record.node_ids:
        stop = self_stop(record, node, s0)
        if stop is None:
            rows.append((node, "stayed ENABLED", "", "", "", ""))
            continue
        worst = max(worst, stop.delay)
        rows.append(
            (
                node,
                f"{(stop.last_point - s0) * 1e3:.1f}",
                f"{stop.delay * 1e3:.2f}",
                f"{stop.speed * 1e3:.1f}",
                f"{stop.travel * 1e3:.3f} ({stop.speed**2 / (2 * DECELERATION) * 1e3:.3f})",
                NodeState(stop.final_state).name,
            )
        )
    resumed = (run.ended - freeze.continued_at) if run.ended and freeze.continued_at else math.nan
    print_table(
        f"{title}\n  frozen {freeze.frozen_for:.3f} s; host: exit {run.status} {resumed:.2f} s after SIGCONT: "
        f'"{run.last_line}"\n  worst self-stop delay {worst * 1e3:.2f} ms (goal <= '
        f"{SELF_STOP_GOAL * 1e3:.0f} ms)",
        (
            "node",
            "last point after SIGSTOP ms",
            "last point -> left ENABLED ms",
            "leg speed mm/s",
            "travel after mm (v^2/2a)",
            "final state",
        ),
        rows,
    )
    print()


# -- f. CPU ---------------------------------------------------------------------------------


def _cpu_case(directory: Path, rate: str, options: tuple, window: float) -> dict:
    """One hold: the CPU each process used over `window` s of it, and the SYNC periods then."""
    with Bench(directory) as bench:
        bench.start_bus()
        firmware = bench.start_firmware()
        hold = window + 8.0
        host = bench.start_host("--pose", POSE, "--hold", f"{hold:g}", "--camera-rate", rate, *options)
        seen = bench.wait_for_text(host, "moving from", 120.0)
        pids = {
            "server": bench.server.pid,
            "firmware_sim": firmware.pid,
            "host": host.pid,
            "vision": vision_child(host.pid),
        }
        policies = ", ".join(f"{k} {policy(p) if p else '-'}" for k, p in pids.items())
        if seen is None:
            return {"run": bench.finish_host(host, timeout=60.0), "early": True}
        time.sleep(max(0.0, seen + 3.0 - time.monotonic()))
        first, start, wall_start = (
            {k: cpu_seconds(p) if p else None for k, p in pids.items()},
            time.monotonic(),
            time.time(),
        )
        time.sleep(window)
        early = not host.alive()
        last, end, wall_end = (
            {k: cpu_seconds(p) if p else None for k, p in pids.items()},
            time.monotonic(),
            time.time(),
        )
        run = bench.finish_host(host, timeout=hold + 120.0)
    share = {
        k: (last[k] - first[k]) / (end - start) if first[k] is not None and last[k] is not None else math.nan
        for k in pids
    }
    figures = _streaming(run)
    sync = period_stats(figures["log"].sync_periods(wall_start, wall_end)) if figures.get("log") else {"n": 0}
    return {
        "run": run,
        "early": early or run.status != 0,
        "share": share,
        "policies": policies,
        "sync": sync,
        "vision_hz": _vision_rate(run),
    }


def row_f(settings: Settings, directory: Path) -> None:
    rows, sync_rows, policies = [], [], ""
    cases = (
        ("50 Hz, closed loop", "50", ()),
        ("50 Hz, open loop", "50", ("--open-loop",)),
        ("1 Hz, open loop", "1", ("--open-loop",)),
    )
    load = load_average()
    for label, rate, options in cases:
        failed = []
        for attempt in range(ATTEMPTS):
            case = _cpu_case(
                directory / f"f-{rate}-{len(options)}-{attempt}", rate, options, settings.cpu_window
            )
            if not case["early"]:
                break
            failed.append(_outcome(case["run"]).split("error: ", 1)[-1][:60])
        note = (f"attempt {attempt + 1}" if not case["early"] else "NO RUN LASTED THE WINDOW") + (
            f" (before: {'; '.join(failed)})" if failed else ""
        )
        if "share" not in case:
            rows.append((label, *["-"] * 6, note))
            continue
        share = case["share"]
        policies = case["policies"]
        total = sum(v for v in share.values() if math.isfinite(v))
        without = total - (share["vision"] if math.isfinite(share["vision"]) else 0.0)
        rows.append(
            (
                label,
                *(f"{share[k] * 100:.1f}" for k in ("server", "firmware_sim", "host", "vision")),
                f"{total * 100:.1f}",
                f"{without * 100:.1f}",
                note,
            )
        )
        sync_rows.append(
            (label, _stats(case["sync"]) if case["sync"]["n"] else "-", f"{case['vision_hz']:.1f}")
        )
    print_table(
        f"f. CPU per process over {settings.cpu_window:g} s of a hold, {RELAY} (utime+stime from /proc/PID/stat; % of one "
        f"core; the machine has 2, so 200 % is all of it) [{load} -> {load_average()}]",
        (
            "cameras",
            "server %",
            "firmware_sim %",
            "host %",
            "vision child %",
            "all four %",
            "without vision %",
            "run",
        ),
        rows,
    )
    print(f"  scheduling: {policies}")
    print_table(
        "   the SYNC periods over the same windows (host CAN log)",
        ("cameras", "SYNC mean / std / p99 / max ms", "vision Hz"),
        sync_rows,
    )
    print(
        "  (1 Hz runs open loop: the closed loop stops after 0.5 s without a valid measurement, by design; the "
        "cameras still measure;\n  a run that stops by itself inside the window is run again, "
        f"{ATTEMPTS} times at most)\n"
    )


def bench_directory(prefix: str):
    """Where the benches' files go: $STEWART_BENCH_DIR (kept, to look into a failure), else a
    temporary directory (removed)."""
    kept = os.environ.get("STEWART_BENCH_DIR")
    if kept:
        path = Path(kept) / f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}"
        path.mkdir(parents=True, exist_ok=True)
        return contextlib.nullcontext(str(path))
    return tempfile.TemporaryDirectory(prefix=prefix)


def run(quick: bool = False) -> None:
    settings = QUICK if quick else FULL
    with sigterm_exits(), bench_directory("bench-realtime-") as tmp:
        directory = Path(tmp)
        for name, step in (
            ("a", lambda: row_a(settings, directory)),
            ("b, e", lambda: row_b_e(settings, directory)),
            ("c", lambda: row_c(directory)),
            ("d", lambda: row_d(directory)),
            ("f", lambda: row_f(settings, directory)),
        ):
            started = time.monotonic()
            step()
            print(f"  (row {name}: {time.monotonic() - started:.0f} s)\n")
