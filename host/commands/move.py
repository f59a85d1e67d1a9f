"""`stewart-host move`: move the platform held by the running server."""

from __future__ import annotations

import math

from host.commands.clientcli import (
    add_client_options,
    connect,
    measured_fresh,
    measured_line,
    pose_option,
    report,
    show_pose,
)
from stewart_common.errors import InputError, JobError

NAME = "move"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="move the platform (a running stewart-host serve)",
        description="Plan a smooth move from where the platform comes to rest to --pose, checked "
        "against the workspace, the cameras' views and the leg limits before anything moves, after "
        "the moves already asked for; wait until it is done and vision has measured the platform at rest "
        "(unless --no-wait). In closed loop a measurement older than the rest is an error (exit 1); in open "
        "loop it is printed as stale.",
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
    status = {
        **rig.status(args.frame),
        **{key: done[key] for key in ("measured_age", "at_rest_for", "vision_failure")},
    }
    fresh = measured_fresh(status)
    if not fresh and status["loop"] == "closed":
        raise JobError(
            f"the move ended, but vision has not measured the platform since it came to rest "
            f"(newest measurement {status['measured_age']:.2f} s old; vision: {status['vision_failure'] or 'no pair'})"
        )
    report(
        args,
        {
            **accepted,
            "desired": status["desired"],
            "measured": status["measured"],
            "measured_age": status["measured_age"],
            "measured_fresh": fresh,
            "commanded": status["commanded"],
            "state": done["state"],
            "loop": status["loop"],
        },
        [show_pose("desired", status["desired"]), measured_line(status)],
    )
    return 0
