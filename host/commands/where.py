"""`stewart-host where`: the state of the running server (and whether in open loop) and the
desired, measured (with its age) and commanded poses."""

from __future__ import annotations

from host.cliutil import describe_residual
from host.commands.clientcli import (
    add_client_options,
    connect,
    measured_line,
    report,
    show_pose,
    state_line,
)

NAME = "where"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="where the platform is (a running stewart-host serve)",
        description="The state of `stewart-host serve` (holding, moving, stopped or fault, and why) "
        "and the desired, measured and commanded poses (m, rad in JSON; mm and degrees otherwise).",
    )
    parser.add_argument("--frame", default="home", help="the frame of the poses (default home)")
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    status = connect(args).status(args.frame)
    report(
        args,
        status,
        [
            state_line(status),
            show_pose("desired", status["desired"]),
            measured_line(status),
            show_pose("commanded", status["commanded"]),
            *correction_lines(status.get("correction")),
        ],
    )
    return 0


def correction_lines(correction: dict | None) -> list[str]:
    """A line when the vision correction is cut to its size limit or held back by its rate
    limits, with what it leaves uncorrected (mm, mrad); none otherwise."""
    if not correction or not correction.get("residual"):
        return []
    limited = [part for part, cut in correction["limited"].items() if cut]
    if not limited and not correction["converging"]:
        return []
    left = " / ".join(describe_residual(correction["residual"].values()))
    what = f"LIMITED ({' and '.join(limited)})" if limited else "converging"
    return [f"correction {what}: {left} left uncorrected"]
