"""`stewart-host ik`: leg lengths and actuator extensions for a pose."""

from __future__ import annotations

import sys

from host.cliutil import format_pose, parse_pose
from host.geometry import load_geometry
from host.kinematics import extensions, leg_lengths
from host.workspace import check_pose
from stewart_common.cli import print_json

NAME = "ik"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="inverse kinematics: pose -> leg lengths and extensions",
        description="Leg lengths and actuator extensions (m) for a pose. Warns on stderr when the "
        "pose is outside the workspace.",
    )
    parser.add_argument("--geometry", required=True, metavar="G", help="geometry YAML file (docs/files.md)")
    parser.add_argument(
        "--pose",
        required=True,
        metavar="x,y,z,alpha,beta,theta",
        help="pose relative to home, metres and radians (negative values: --pose=-0.1,... or --pose -0.1,...)",
    )
    parser.add_argument("--json", action="store_true", help='print {"leg_lengths": [6], "extensions": [6]}')
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    geometry = load_geometry(args.geometry)
    pose = parse_pose(args.pose)
    lengths = leg_lengths(geometry, pose)
    ext = extensions(geometry, pose)
    for violation in check_pose(geometry, pose):
        print(f"stewart-host ik: warning: pose outside the workspace: {violation}", file=sys.stderr)
    if args.json:
        print_json({"leg_lengths": lengths.tolist(), "extensions": ext.tolist()})
        return 0
    print(f"pose  {format_pose(pose)}")
    print("leg   length [mm]   extension [mm]")
    for i, (length, s) in enumerate(zip(lengths, ext)):
        print(f"{i + 1:>3}   {length * 1e3:11.4f}   {s * 1e3:+14.4f}")
    return 0
