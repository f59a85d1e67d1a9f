"""`stewart-host fk`: the pose for six leg lengths (Newton-Raphson from a guess)."""

from __future__ import annotations

import sys

from host.cliutil import format_pose, parse_pose, parse_vector, pose_to_dict
from host.geometry import load_geometry
from host.kinematics import forward_kinematics, leg_vectors
from host.workspace import length_violations
from stewart_common.cli import print_json

NAME = "fk"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="forward kinematics: leg lengths -> pose",
        description="The pose (relative to home) whose leg lengths are the given ones, by Newton-Raphson "
        "started from --guess (default: home). Warns on stderr when a length is outside "
        "[leg_length_min, leg_length_max] and when the pose found has the platform below the base. "
        "Exit 1 when it does not converge.",
    )
    parser.add_argument("--geometry", required=True, metavar="G", help="geometry YAML file (docs/files.md)")
    parser.add_argument("--lengths", required=True, metavar="l1,..,l6", help="six leg lengths, metres")
    parser.add_argument(
        "--guess", metavar="x,y,z,alpha,beta,theta", help="start pose (default: home, all zeros)"
    )
    parser.add_argument(
        "--json", action="store_true", help='print {"pose": {...}, "iterations": n, "residual": r}'
    )
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    geometry = load_geometry(args.geometry)
    lengths = parse_vector(args.lengths, 6, "--lengths")
    guess = parse_pose(args.guess, "--guess") if args.guess else None
    for violation in length_violations(geometry, lengths):
        print(f"stewart-host fk: warning: leg length outside the workspace: {violation}", file=sys.stderr)
    solution = forward_kinematics(geometry, lengths, guess)
    down = [leg + 1 for leg, vector in enumerate(leg_vectors(geometry, solution.pose)) if vector[2] <= 0]
    if down:
        print(
            f"stewart-host fk: warning: solved pose outside the workspace: legs {','.join(map(str, down))} point "
            "below the base (the mirror image of the assembly); give a --guess near the real pose",
            file=sys.stderr,
        )
    if args.json:
        print_json(
            {
                "pose": pose_to_dict(solution.pose),
                "iterations": solution.iterations,
                "residual": solution.residual,
            }
        )
        return 0
    print(f"pose  {format_pose(solution.pose)}")
    print(f"      {solution.iterations} Newton iterations, leg length residual {solution.residual:.3g} m")
    return 0
