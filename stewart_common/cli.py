"""The command-line dispatcher shared by stewart-host and stewart-calib, and the habits every
program shares: one sub-command per module (NAME, register(subparsers)), every StewartError
one line on stderr with its exit status (0 success, 1 the job failed, 2 bad usage or input).
With `--traceback` (any sub-command, firmware_sim, stewart-study) or STEWART_DEBUG=1 the
traceback behind the line comes first, the cause a `raise ... from None` hid from the line
included."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import re
import sys
import traceback

from stewart_common.errors import StewartError

_NEGATIVE_VALUE = re.compile(r"^-\.?\d")
DISTRIBUTION = "stewart-vision-can"


def project_version() -> str:
    """The installed version (setuptools_scm derives it from the git tags when installing)."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:  # a source tree run without installing
        return "unknown (not installed)"


def add_version_option(parser: argparse.ArgumentParser) -> None:
    """`--version`: the program's name and the installed version, then exit 0."""
    parser.add_argument("--version", action="version", version=f"%(prog)s {project_version()}")


def join_negative_values(argv: list[str]) -> list[str]:
    """`--pose -0.1,0,...` -> `--pose=-0.1,0,...`: argparse would take the value for an option."""
    joined: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if (
            token.startswith("--")
            and "=" not in token
            and i + 1 < len(argv)
            and _NEGATIVE_VALUE.match(argv[i + 1])
        ):
            joined.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        joined.append(token)
        i += 1
    return joined


def seed(text: str) -> int:
    """argparse type of a --seed: a whole number >= 0 (what numpy's and Python's generators take)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def build_parser(prog: str, description: str, commands) -> argparse.ArgumentParser:
    """A parser with one sub-command per module of `commands` (NAME, register(sub))."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_version_option(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in commands:
        module.register(sub)
    for command in sub.choices.values():
        add_traceback_option(command)
    return parser


def add_traceback_option(parser: argparse.ArgumentParser) -> None:
    """--traceback: for a bug report, the cause of an error as well as its line."""
    parser.add_argument(
        "--traceback",
        action="store_true",
        help="on an error, print the traceback and its cause before the one line (also STEWART_DEBUG=1)",
    )


def report_error(prog: str, exc: StewartError, args: argparse.Namespace) -> int:
    """`exc` as one line on stderr, after its traceback when `args.traceback` or STEWART_DEBUG=1
    asks for it; its exit status."""
    if args.traceback or os.environ.get("STEWART_DEBUG") == "1":
        print_cause(exc)
    print(f"{prog}: error: {exc}", file=sys.stderr)
    return exc.exit_status


def parse_cli(prog: str, description: str, commands, argv: list[str], default: str | None = None):
    """(parser, args) for `argv`, with `default` as the sub-command when the first word is an
    option; args is None when the first word names no sub-command (said on stderr). Bad usage
    exits 2 through argparse."""
    parser = build_parser(prog, description, commands)
    argv = join_negative_values(argv)
    names = [module.NAME for module in commands]
    if argv and not argv[0].startswith("-") and argv[0] not in names:
        print(
            f"{prog}: error: unknown command {argv[0]!r} (commands: {', '.join(names)}; {prog} --help)",
            file=sys.stderr,
        )
        return parser, None
    if default and argv and argv[0] not in names and argv[0] not in ("-h", "--help", "--version"):
        argv.insert(0, default)
    return parser, parser.parse_args(argv)


def run_cli(prog: str, description: str, commands, argv: list[str], default: str | None = None) -> int:
    """Parse `argv` (parse_cli) and run the handler; every StewartError ends as one line on
    stderr and its exit status."""
    parser, args = parse_cli(prog, description, commands, argv, default)
    if args is None:
        return 2
    if args.command is None:
        parser.print_help()
        return 2
    try:
        status = args.handler(args) or 0
        sys.stdout.flush()  # a closed pipe is found here, not in the interpreter's shutdown
        return status
    except StewartError as exc:
        return report_error(f"{parser.prog} {args.command}", exc, args)
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`| head`): nothing more to say to it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


def print_cause(exc: BaseException) -> None:
    """The traceback of `exc` on stderr with every exception behind it, also those that
    `raise ... from None` keeps out of the one-line error (still in __context__)."""
    link: BaseException | None = exc
    while link is not None:
        link.__suppress_context__ = False
        link = link.__cause__ or link.__context__
    traceback.print_exception(exc, file=sys.stderr)


def print_json(data: dict) -> None:
    """One JSON object on one line of stdout."""
    json.dump(data, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    sys.stdout.flush()
