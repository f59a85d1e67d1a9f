"""`stewart-calib`: one entry point, one module per sub-command in calibration/commands/.

Every failure ends as one line on stderr and an exit status: 0 success, 1 the job failed,
2 bad usage or input.
"""

from __future__ import annotations

import sys

from calibration.commands import COMMANDS
from stewart_common.cli import run_cli

DESCRIPTION = (
    "Calibration of a Stewart platform: stereo cameras (stereo), cameras to the base frame (register), "
    "data collection on the rig (collect), the 42 kinematic parameters (geometry), and cameras and geometry in one "
    "joint fit (bundle); in simulation, the TRUE error a calibration leaves (evaluate)."
)


def main(argv: list[str] | None = None) -> int:
    return run_cli("stewart-calib", DESCRIPTION, COMMANDS, list(sys.argv[1:] if argv is None else argv))
