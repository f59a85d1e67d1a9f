"""`stewart-host enable`: after a stop or a fault, clear the faults and hold the platform again."""

from __future__ import annotations

from host.commands.clientcli import add_client_options, connect, report, state_line

NAME = "enable"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="re-enable the legs after a stop or fault (a running stewart-host serve)",
        description="Clear the nodes' latched faults (refused while a cause is still there), enable "
        "the legs and hold the platform where it is. Nothing moves until a new move.",
    )
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    result = connect(args).enable()
    report(args, result, [state_line(result)])
    return 0
