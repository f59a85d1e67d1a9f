"""What a lab scripting `stewart-host serve` sees (issue 28).

1. The platform's response as a user sees it: the wave generator (`Hexapod.wave`) on
   `serve --sim` in the lab world, 1 mm on x and 1 mrad on theta at 0.1, 0.5, 1, 2 and 5 Hz;
   amplitude ratio and phase lag of the fundamental, desired -> measured (the pose vision
   measures, at its images' exposure) and desired -> true (the simulated rig's), and the RMS
   tracking error; a Bode table and plot (lab-bode.png in $STEWART_BENCH_DIR, else here).
   serve --sim runs in real time: where each wave falls on the loop's cycles and the camera
   frames differs from run to run, and so do the measured figures (not the true ones).
2. On the real-time bench (python-can-remote relay, firmware_sim --record, serve open loop,
   lead 0.25 s as bench_serve): the stream-to-applied latency at 100 Hz, from the client's
   send() of a point that steps the target by 0.5 mm to the first changed setpoint a node
   applies, p50/p99 over the steps; the 200 Hz loop's rate and cycle period with a recorder
   and a stream running (the server's own statistics over its last 10 s).
3. On the real-time bench: the data recorder at the control rate for 10 minutes (1 with
   --quick), every signal: rows the control process took, rows received, rows lost (none
   expected), the loop's cycles late (a gap in t_s of more than 1.5 periods: the loop ran
   late, no row lost).
4. What each costs the control process a cycle: a row of every signal into a recording, and
   a stream's point taken and pose planned (each checked against the reachability model with
   the cameras' views; the follower; the legs' speed and acceleration): CPU time per call."""

from __future__ import annotations

import itertools
import math
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_serve import LEAD, OPEN_LOOP, latencies, recover
from benchmarks.timing import print_table
from harness.bench import CAMERAS, GEOMETRY, Bench, load_average
from harness.serving import served, served_on_bench
from host.loop.link import CONTROL_PERIOD
from stewart_common.errors import JobError

#: The waves of the Bode table: (axis, amplitude m or rad) at each frequency (Hz) with the
#: full cycles each runs (at least 2 s of them, and two cycles).
AXES = (("x", 1e-3), ("theta", 1e-3))
FREQUENCIES = (0.1, 0.5, 1.0, 2.0, 5.0)
#: The stream: its rate (Hz), the step of its target (m, on x), the time at each level (s),
#: its timeout (s): longer than the default 0.5 s, which a machine this loaded (load average
#: 15 on 2 cores) exceeds now and then, holding up the client or the web process.
STREAM_RATE = 100.0
STEP = 0.0005
LEVEL = 0.5
STREAM_TIMEOUT = 2.0


def cycles_at(frequency: float) -> int:
    return max(2, math.ceil(2.0 * frequency))


def bode(directory: Path, frequencies) -> list[dict]:
    """Each wave's response on serve --sim (the lab world)."""
    rows = []
    directory.mkdir()
    with served(directory) as server:
        rig = server.client
        rig.wait(timeout=60)
        for axis, amplitude in AXES:
            for frequency in frequencies:
                found = rig.wave(axis, amplitude, frequency, cycles_at(frequency))
                rows.append(found)
                print(
                    f"  {axis} {frequency:g} Hz: ratio {found['amplitude_ratio']:.4f}, "
                    f"lag {math.degrees(found['phase_lag']):.2f} deg",
                    flush=True,
                )
        status = rig.status()
    print(f"  serve --sim ran its loop at {status['rates']['loop']:.1f} Hz at the end ({load_average()})")
    return rows


def plot_bode(rows: list[dict], path: Path) -> None:
    """Amplitude ratio (dB) and phase lag (deg) against frequency, per axis, measured and true."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (gain, phase) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for (axis, _), colour in zip(AXES, ("tab:blue", "tab:red")):
        mine = [r for r in rows if r["axis"] == axis]
        f = [r["frequency"] for r in mine]
        for prefix, style, label in (("", "o-", "measured"), ("true_", "s--", "true")):
            gain.plot(f, [20 * math.log10(r[f"{prefix}amplitude_ratio"]) for r in mine], style, color=colour,
                      label=f"{axis}: desired -> {label}")  # fmt: skip
            phase.plot(f, [math.degrees(r[f"{prefix}phase_lag"]) for r in mine], style, color=colour)
    gain.set(
        ylabel="amplitude ratio (dB)",
        xscale="log",
        title="serve --sim, lab world: 1 mm on x, 1 mrad on theta",
    )
    phase.set(ylabel="phase lag (deg)", xlabel="frequency (Hz)", xscale="log")
    for axes in (gain, phase):
        axes.grid(True, which="both", alpha=0.3)
    gain.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    print(f"  plot: {path}")


def stream_steps(rig, count: int, sends: list[float], ended: list[str]) -> tuple[list[float], dict]:
    """A stream at STREAM_RATE whose target steps by STEP on x every LEVEL s, `count` times;
    the monotonic time each step's first point was posted, and the server's status at the end
    (its timing: the last 10 s, the stream and a recording running). Each point's round trip
    (s) goes to `sends`; a stream the server ended (a timeout) to `ended`, and another opens."""
    here = np.array([rig.status()["desired"][axis] for axis in ("x", "y", "z", "alpha", "beta", "theta")])
    calls = []
    stream = rig.stream(rate=STREAM_RATE, timeout=STREAM_TIMEOUT)
    for k in range(count):
        target = here + [STEP * (k % 2 == 0), 0, 0, 0, 0, 0]
        try:
            for n in range(int(LEVEL * STREAM_RATE)):
                stream.send(target.tolist())
                if n == 0:
                    calls.append(time.monotonic() - stream.round_trip)
                sends.append(stream.round_trip)
        except JobError as exc:
            ended.append(str(exc))
            rig.wait(timeout=30)
            stream = rig.stream(rate=STREAM_RATE, timeout=STREAM_TIMEOUT)
    status = rig.status()
    stream.close()
    return calls, status


def stream_latency(directory: Path, count: int, sends: list, ended: list) -> tuple[np.ndarray, dict, int]:
    """On the bench: the latencies (s), the status with a stream and a recorder running, and
    the steps sent (see stream_steps for `sends` and `ended`)."""
    with Bench(directory) as bench:
        record = directory / "steps.npz"
        with served_on_bench(bench, *OPEN_LOOP, record=record) as (host, firmware, rig, _):
            recover(rig)
            recorded = {}
            recorder = threading.Thread(
                target=lambda: recorded.update(rig.record(count * LEVEL + 5.0)), daemon=True
            )
            recorder.start()
            time.sleep(1.0)
            calls, status = stream_steps(rig, count, sends, ended)
            recorder.join(count * LEVEL + 120)
            rig.stop(shutdown=True)
            host.wait(30)
            firmware.stop()
        return np.array(latencies(record, calls)), status, len(calls)


def recorder_loss(directory: Path, seconds: float) -> dict:
    """On the bench: a recording of every signal at the control rate for `seconds`."""
    with Bench(directory) as bench, served_on_bench(bench, *OPEN_LOOP) as (host, _firmware, rig, _):
        recover(rig)
        started = time.monotonic()
        data = rig.record(seconds)
        took = time.monotonic() - started
        status = rig.status()
        rig.stop(shutdown=True)
        host.wait(30)
    gaps = np.diff(data["t_s"]) / CONTROL_PERIOD
    return {
        **data.info,
        "columns": len(data),
        "late": int(np.count_nonzero(gaps > 1.5)),
        "longest_gap": float(gaps.max() * CONTROL_PERIOD) if gaps.size else 0.0,
        "wall": took,
        "status": status,
    }


def cycle_costs() -> tuple[float, float]:
    """(s a recorded row of every signal, s a stream's point and planned pose) in the control
    process, CPU time per cycle."""
    from host.geometry import load_geometry
    from host.reach import Reachability
    from host.serve.recorder import Recorder
    from host.serve.stream import Stream
    from host.trajectory import DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY
    from host.vision.cameras import load_cameras

    recorder = Recorder(lambda kind, data: None, has_truth=True)
    recorder.start(None, None, 0.0, 100.0)
    pose, legs = np.full(6, 1e-3), [0.01] * 6
    row = (pose, pose, pose, pose, legs, legs, ["ENABLED"] * 6)

    def record() -> None:
        recorder.write(0.0, *row, true=pose, measured_at=0.0, following=legs)

    model = Reachability(load_geometry(GEOMETRY), cameras=load_cameras(CAMERAS))
    stream = Stream(1, np.zeros(6), model, DEFAULT_MAX_VELOCITY, DEFAULT_MAX_ACCELERATION)
    cycles = itertools.count(1)

    def plan() -> None:  # a point taken (checked) and the next pose planned (checked), each cycle
        k = next(cycles)
        stream.point(np.array([0.02, 0, 0.01, 0, 0, 0.02]) * math.sin(k / 400))
        stream.sample_many(np.array([k * CONTROL_PERIOD]))

    return cpu_per_call(record, 5000), cpu_per_call(plan, 1000)


def cpu_per_call(function, calls: int) -> float:
    """CPU seconds per call of this process (not the wall time: the machine is shared, and a
    descheduled call would count another job's time)."""
    started = time.process_time()
    for _ in range(calls):
        function()
    return (time.process_time() - started) / calls


def run(quick: bool = False) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-lab-") as scratch:
        scratch = Path(scratch)
        print(f"1. The wave generator on serve --sim ({load_average()} at the start)")
        rows = bode(scratch / "bode", FREQUENCIES[1::2] if quick else FREQUENCIES)
        print_table(
            "Bode table: desired -> measured (at the exposure) and desired -> true, serve --sim, lab world",
            ("axis", "amplitude", "Hz", "cycles", "ratio", "lag deg", "RMS error", "true ratio", "true lag deg",
             "true RMS"),
            [
                (
                    r["axis"],
                    "1 mm" if r["axis"] in ("x", "y", "z") else "1 mrad",
                    f"{r['frequency']:g}",
                    f"{r['cycles']}",
                    f"{r['amplitude_ratio']:.4f}",
                    f"{math.degrees(r['phase_lag']):.2f}",
                    f"{r['rms_error'] * 1e6:.1f} u",
                    f"{r['true_amplitude_ratio']:.4f}",
                    f"{math.degrees(r['true_phase_lag']):.2f}",
                    f"{r['true_rms_error'] * 1e6:.1f} u",
                )
                for r in rows
            ],
        )  # fmt: skip
        print("  (RMS errors in um or urad: the measured pose against the wave, noise and bias included)")
        plot_bode(rows, Path(os.environ.get("STEWART_BENCH_DIR", ".")) / "lab-bode.png")

        count = 10 if quick else 60
        print(f"2. A stream at {STREAM_RATE:g} Hz on the real-time bench ({load_average()} at the start)")
        sends, ended = [], []
        delays, status, steps = stream_latency(scratch / "stream", count, sends, ended)
        delays *= 1e3
        took = np.array(sends) * 1e3
        print(
            f"  a point's round trip (its POST answered; the wait for its period left out): p50 "
            f"{np.percentile(took, 50):.1f} ms, p99 {np.percentile(took, 99):.1f} ms, max {took.max():.0f} ms "
            f"over {took.size}"
        )
        for reason in ended:
            print(f"  a stream ended (another was opened): {reason}")
        if delays.size:
            print_table(
                f"stream-to-applied latency (send() -> first changed setpoint a node applies; lead {LEAD * 1e3:g} ms)",
                ("steps matched", "p50 ms", "p99 ms", "max ms", "beyond the lead p50 ms", "p99 ms"),
                [
                    (
                        f"{delays.size} of {steps}",
                        f"{np.percentile(delays, 50):.1f}",
                        f"{np.percentile(delays, 99):.1f}",
                        f"{delays.max():.1f}",
                        f"{np.percentile(delays - LEAD * 1e3, 50):.1f}",
                        f"{np.percentile(delays - LEAD * 1e3, 99):.1f}",
                    )
                ],
            )
        else:
            print("stream-to-applied latency: no step found in the nodes' record")
        timing = status["timing"]
        print(
            f"  the loop with a stream and a recorder running: {status['rates']['loop']:.1f} Hz, cycle period "
            f"p50 {timing['period_ms_p50']:.2f} ms, p99 {timing['period_ms_p99']:.2f} ms, "
            f"max {timing['period_ms_max']:.1f} ms; state {status['state']} {status['reason']}"
        )

        seconds = 60.0 if quick else 600.0
        print(f"3. The recorder for {seconds:g} s on the real-time bench ({load_average()} at the start)")
        found = recorder_loss(scratch / "recorder", seconds)
        print_table(
            f"data recorder, every signal ({found['columns']} columns) at {found['rate']:g} Hz",
            (
                "seconds",
                "rows taken",
                "rows received",
                "rows lost",
                "cycles late",
                "longest gap ms",
                "loop Hz",
            ),
            [
                (
                    f"{seconds:g}",
                    f"{found['rows'] + found['lost']}",
                    f"{found['rows']}",
                    f"{found['lost']}",
                    f"{found['late']}",
                    f"{found['longest_gap'] * 1e3:.1f}",
                    f"{found['status']['rates']['loop']:.1f}",
                )
            ],
        )
        print(f"  ({load_average()} at the end)")
    row, pose = cycle_costs()
    print(
        f"4. A cycle's cost in the control process (CPU): a row of every signal recorded {row * 1e6:.0f} us; "
        f"a stream's point and planned pose (reach with the cameras' views, follower, legs' limits) {pose * 1e6:.0f} us "
        f"({load_average()})"
    )
