"""`stewart-host record`: the running server's data recorder, for a time from now."""

from __future__ import annotations

import math

from host.commands.clientcli import add_client_options, check_record_file, connect, report, save_recording
from host.serve.recorder import columns_of, decimation
from protocol.frames import SYNC_RATE
from stewart_common.errors import InputError

NAME = "record"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="record the running stewart-host serve's signals for a time (CSV)",
        description="Record the control loop's signals from now for --duration s, at up to the control rate, "
        "and write them to --out as a CSV with t_s (timeline s) and the column names and units of run's "
        "telemetry (desired_x_m, measured_x_m and measured_t_s, commanded_*, correction_*, true_* with serve "
        "--sim, commanded_s1_m, reported_s1_m, following_error_s1_m, state1, ...). measured_* are nan in the rows "
        "without a new measurement; at a --rate below the control rate, measurements that came between two "
        "recorded rows are not in it.",
    )
    parser.add_argument("--duration", required=True, type=float, metavar="S", help="seconds to record")
    parser.add_argument("--out", required=True, metavar="R", help="the CSV to write (atomically)")
    parser.add_argument(
        "--signals",
        metavar="LIST",
        help="comma-separated columns or groups (desired, measured, commanded, correction, true, commanded_s, "
        "reported, following_error, state); default every one",
    )
    parser.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help=f"rows per second: {SYNC_RATE:g} (default) or a whole fraction",
    )
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration: must be a finite number of seconds > 0, got {args.duration}")
    signals = [name.strip() for name in args.signals.split(",") if name.strip()] if args.signals else None
    if args.signals is not None and not signals:
        raise InputError("--signals: expected comma-separated names, got none")
    columns_of(signals, has_truth=True, field="--signals")  # the server checks the true pose's
    decimation(args.rate, "--rate")
    check_record_file(args.out, "--out")
    data = connect(args).record(args.duration, signals, args.rate)
    save_recording(data, args.out)
    info = data.info
    report(
        args,
        {**info, "out": args.out, "columns": list(data)},
        [f"recorded  {info['rows']} rows at {info['rate']:g} Hz ({info['lost']} lost) to {args.out}"],
    )
    return 0
