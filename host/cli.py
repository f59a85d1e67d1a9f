"""`stewart-host`: one entry point, one module per sub-command in host/commands/.

`run` is the default sub-command, so `stewart-host --can can0 ...` works.
"""

from __future__ import annotations

import sys

from host.commands import COMMANDS
from stewart_common.cli import run_cli

DEFAULT_COMMAND = "run"
DESCRIPTION = (
    "Vision-guided closed-loop control of a Stewart platform over CAN. "
    "Without a sub-command, `run` is assumed (stewart-host --can can0 ...)."
)


def main(argv: list[str] | None = None) -> int:
    return run_cli(
        "stewart-host",
        DESCRIPTION,
        COMMANDS,
        list(sys.argv[1:] if argv is None else argv),
        default=DEFAULT_COMMAND,
    )
