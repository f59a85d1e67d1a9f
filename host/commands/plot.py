"""`stewart-host plot RUN_DIR`: draw (again) the plots of a run directory from its telemetry,
e.g. after a run stopped by Ctrl-C, which leaves them out to exit at once."""

from __future__ import annotations

import sys

NAME = "plot"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="draw the plots of a run directory from its telemetry",
        description="Draw the plots of a run directory written by `run --log` (tracking.png) or `sim` "
        "(closed_loop_tracking.png, error_open_vs_closed.png) from the telemetry CSV files in it, replacing "
        "those plots. Example: stewart-host plot logs/20261215T091500Z-run",
    )
    parser.add_argument(
        "directory", metavar="RUN_DIR", help="a run directory (logs/<time>-run, runs/<time>-sim)"
    )
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    from pathlib import Path

    from host.telemetry.plots import plot_run_directory
    from stewart_common.errors import InputError

    if not Path(args.directory).is_dir():
        raise InputError(f"{args.directory}: not a directory")

    def warn(message: str) -> None:
        print(f"stewart-host plot: warning: {message}", file=sys.stderr)

    for path in plot_run_directory(args.directory, warn):
        print(path, file=sys.stderr)
    return 0
