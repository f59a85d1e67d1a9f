"""`stewart-host stop`: stop the platform and end the running server."""

from __future__ import annotations

from host.commands.clientcli import add_client_options, connect, report, state_line

NAME = "stop"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="stop the platform and end stewart-host serve",
        description="Stop the platform in a controlled way (legs decelerate and are disabled) and "
        "end the server; with --keep-serving the server stays up, refusing moves until "
        "`stewart-host enable`.",
    )
    parser.add_argument("--keep-serving", action="store_true", help="stop the platform only")
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    result = connect(args).stop(shutdown=not args.keep_serving)
    report(args, result, [state_line(result)])
    return 0
