"""`stewart-host move`: move the platform held by the running server."""

from __future__ import annotations

import math

from host.commands.clientcli import (
    add_client_options,
    connect,
    pose_option,
    report,
    show_pose,
)
from stewart_common.errors import InputError

NAME = "move"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="move the platform (a running stewart-host serve)",
        description="Plan a smooth move from where the platform comes to rest to --pose, checked "
        "against the workspace, the cameras' views and the leg limits before anything moves, after "
        "the moves already asked for; wait until it is done (unless --no-wait).",
    )
    parser.add_argument(
        "--pose", required=True, metavar="x,y,z,alpha,beta,theta", help="target pose (m, rad)"
    )
    parser.add_argument(
        "--frame", default="home", help="the frame of --pose (default home: relative to the home pose)"
    )
    parser.add_argument(
        "--relative", action="store_true", help="--pose is added to the pose the platform comes to rest at"
    )
    parser.add_argument(
        "--velocity",
        type=float,
        metavar="V",
        help="largest speed per translation axis, m/s (default and most 0.05; rotations scale with it)",
    )
    parser.add_argument("--no-wait", action="store_true", help="return once the move is accepted")
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    pose = pose_option(args.pose, "--pose", args.frame)
    if args.velocity is not None and not (math.isfinite(args.velocity) and args.velocity > 0):
        raise InputError(f"--velocity: must be a finite speed > 0 m/s, got {args.velocity}")
    rig = connect(args)
    moving = (
        rig.move_relative(pose, velocity=args.velocity)
        if args.relative
        else rig.move(pose, velocity=args.velocity)
    )
    accepted = moving.last_move
    if args.no_wait:
        report(
            args, accepted, [f"accepted  {accepted['duration']:.2f} s", show_pose("goal", accepted["goal"])]
        )
        return 0
    done = rig.wait()
    status = rig.status(args.frame)
    report(
        args,
        {
            **accepted,
            "desired": status["desired"],
            "measured": status["measured"],
            "commanded": status["commanded"],
            "state": done["state"],
        },
        [show_pose("desired", status["desired"]), show_pose("measured", status["measured"])],
    )
    return 0
