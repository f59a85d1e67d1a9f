"""What the client sub-commands (where, move, wave, record, stop, enable, limits) share: the
options that find the server, --record, the output (--json: one JSON object on stdout; else
lines for people), the state and the measured pose as people read them."""

from __future__ import annotations

import math

from host.cliutil import format_pose, parse_pose
from host.kinematics import POSE_AXES
from stewart_common.cli import print_json
from stewart_common.errors import InputError
from stewart_common.files import atomic_write_text, check_output_file


def add_client_options(parser) -> None:
    parser.add_argument(
        "--wait-for-server",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for a server to appear (default: none)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def add_record_option(parser, what: str) -> None:
    parser.add_argument(
        "--record",
        metavar="R",
        help=f"record {what} (every signal at the control rate) to the CSV R: t_s and run's telemetry columns",
    )


def check_record_file(path: str | None, option: str = "--record") -> None:
    """A recording's file can be written (checked before anything moves), when one is asked."""
    if path:
        check_output_file(path, option)


def save_recording(data: dict, path: str) -> None:
    """A recording the client read back, as a CSV written atomically (host.telemetry.csvlog)."""
    from host.telemetry.csvlog import recording_csv

    atomic_write_text(path, recording_csv(data))


def connect(args):
    """The Hexapod of the one server on this machine (JobError naming the server file if none;
    InputError for a --wait-for-server that is not a finite number >= 0)."""
    from host.client import Hexapod

    if not (math.isfinite(args.wait_for_server) and args.wait_for_server >= 0):
        raise InputError(
            f"--wait-for-server: must be a finite number of seconds >= 0, got {args.wait_for_server}"
        )
    return Hexapod(wait_for_server=args.wait_for_server)


def pose_option(text: str, option: str, frame: str) -> dict:
    """--pose x,y,z,alpha,beta,theta (m, rad) -> a pose dict in `frame`."""
    return {**dict(zip(POSE_AXES, parse_pose(text, option).tolist())), "frame": frame}


def show_pose(label: str, pose: dict | None) -> str:
    """One line for people: the label, the pose in mm and degrees, its frame."""
    if pose is None:
        return f"{label:<10}unknown"
    return f"{label:<10}{format_pose([pose[axis] for axis in POSE_AXES])}  ({pose['frame']})"


def state_line(status: dict) -> str:
    """'state     holding', or with the reason: 'state     fault: node 3: ...'; an open loop
    is said: 'state     holding (open loop: no vision correction)'."""
    loop = " (open loop: no vision correction)" if status.get("loop") == "open" else ""
    return f"state     {status['state']}{loop}" + (f": {status['reason']}" if status["reason"] else "")


def measured_line(status: dict) -> str:
    """The measured pose with how old it is ('measured  ...  (home)  0.04 s old'), and why
    when vision has measured nothing since the platform came to rest."""
    line = show_pose("measured", status["measured"])
    age = status.get("measured_age")
    if age is not None:
        line += f"  {age:.2f} s old"
    if status["state"] == "holding" and not measured_fresh(status):
        line += f" (none since the platform came to rest; vision: {status['vision_failure'] or 'no pair'})"
    return line


def measured_fresh(status: dict) -> bool:
    """Whether the measurement of a holding status was exposed after the platform came to rest."""
    age = status.get("measured_age")
    return age is not None and age < status["at_rest_for"]


def report(args, data: dict, lines: list[str]) -> None:
    """--json: `data`; else `lines`."""
    if args.json:
        print_json(data)
    else:
        print("\n".join(lines))
