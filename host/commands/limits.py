"""`stewart-host limits`: how far the platform can travel along one axis, and is a pose reachable."""

from __future__ import annotations

import math

from host.commands.clientcli import add_client_options, connect, pose_option, report
from host.kinematics import POSE_AXES

NAME = "limits"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="travel to the first limit along an axis, or whether a pose is reachable",
        description="With --axis: the travel both ways along that axis (the other five held) from "
        "--from (default the desired pose now) to the first limit (leg length, joint cone, "
        "singularity margin, a marker leaving a camera's view), and which limit. With --pose: "
        "whether the platform can be there, and every limit it breaks and by how much.",
    )
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--axis", choices=POSE_AXES)
    what.add_argument("--pose", metavar="x,y,z,alpha,beta,theta", help="a pose to check (m, rad)")
    parser.add_argument(
        "--from", dest="start", metavar="x,y,z,alpha,beta,theta", help="with --axis: the start pose"
    )
    parser.add_argument("--frame", default="home", help="the frame of the poses and the axis (default home)")
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    rig = connect(args)
    if args.pose:
        found = rig.reachable(pose_option(args.pose, "--pose", args.frame))
        report(
            args,
            found,
            [
                "reachable" if found["reachable"] else "not reachable",
                *(f"  {v['text']}" for v in found["violations"]),
            ],
        )
        return 0
    start = pose_option(args.start, "--from", args.frame) if args.start else None
    found = rig.limits(args.axis, start, args.frame)
    unit, scale = ("mm", 1e3) if args.axis in ("x", "y", "z") else ("deg", math.degrees(1.0))
    lines = [f"{args.axis} {found['low'] * scale:+.3f} .. {found['high'] * scale:+.3f} {unit} ({args.frame})"]
    for side in ("negative", "positive"):
        stop = found[side]["stop"]
        lines.append(
            f"  {side}: {found[side]['distance'] * scale:.3f} {unit}, "
            + (stop["text"] if stop else "no limit within the travel searched")
        )
    report(args, found, lines)
    return 0
