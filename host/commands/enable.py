"""`stewart-host enable`: after a stop or a fault, clear the faults and hold the platform again."""

from __future__ import annotations

from host.commands.clientcli import add_client_options, connect, report, state_line

NAME = "enable"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="re-enable the legs after a stop or fault (a running stewart-host serve)",
        description="Clear the nodes' latched faults (refused while a cause is still there), enable "
        "the legs and hold the platform where it is; prints the state once the loop holds. Nothing moves "
        "until a new move. After a vision fault (no valid measurement), --open-loop holds and moves without "
        "the vision correction, so the platform can be driven back where vision sees it.",
    )
    parser.add_argument(
        "--open-loop",
        action="store_true",
        help="hold and move without the vision correction until the next enable (where says 'open loop')",
    )
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    result = connect(args).enable(open_loop=args.open_loop)
    report(args, result, [state_line(result)])
    return 0
