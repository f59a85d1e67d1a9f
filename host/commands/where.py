"""`stewart-host where`: the state of the running server (and whether in open loop) and the
desired, measured (with its age) and commanded poses."""

from __future__ import annotations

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
        ],
    )
    return 0
