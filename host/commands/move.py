"""`stewart-host move`: move the platform held by the running server to a pose, or along a
trajectory file; optionally record it (--record)."""

from __future__ import annotations

import math

from host.commands.clientcli import (
    add_client_options,
    add_record_option,
    check_record_file,
    connect,
    measured_fresh,
    measured_line,
    pose_option,
    report,
    save_recording,
    show_pose,
)
from stewart_common.errors import InputError, JobError

NAME = "move"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="move the platform (a running stewart-host serve)",
        description="Plan a smooth move from where the platform comes to rest to --pose, or along "
        "--trajectory led in from there, checked whole against the workspace, the cameras' views and the leg "
        "limits before anything moves, after the moves already asked for; wait until it is done and vision has "
        "measured the platform at rest (unless --no-wait). In closed loop a measurement older than the rest is "
        "an error (exit 1); in open loop it is printed as stale.",
    )
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--pose", metavar="x,y,z,alpha,beta,theta", help="target pose (m, rad)")
    target.add_argument(
        "--trajectory",
        metavar="F",
        help="trajectory file, as `run --trajectory` reads (YAML moves/waypoints or CSV t,x,..,theta; SI)",
    )
    parser.add_argument(
        "--frame",
        default="home",
        help="the frame of --pose or of the trajectory's poses (default home: relative to the home pose)",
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
    add_record_option(parser, "the move")
    add_client_options(parser)
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    if args.trajectory is not None:
        for option, given in (("--relative", args.relative), ("--velocity", args.velocity is not None)):
            if given:
                raise InputError(f"{option}: not with --trajectory (the file says its speeds)")
    else:
        pose = pose_option(args.pose, "--pose", args.frame)
    if args.record and args.no_wait:
        raise InputError("--record: not with --no-wait (it is read back once the motion is done)")
    if args.velocity is not None and not (math.isfinite(args.velocity) and args.velocity > 0):
        raise InputError(f"--velocity: must be a finite speed > 0 m/s, got {args.velocity}")
    check_record_file(args.record)
    rig = connect(args)
    record = True if args.record else None
    if args.trajectory is not None:
        moving = rig.run_trajectory(args.trajectory, frame=args.frame, record=record)
    elif args.relative:
        moving = rig.move_relative(pose, velocity=args.velocity, record=record)
    else:
        moving = rig.move(pose, velocity=args.velocity, record=record)
    accepted = moving.last_move
    shown = (
        [f"accepted  {accepted['duration']:.2f} s, {accepted['lead_in']:.2f} s of lead-in"]
        if args.trajectory is not None
        else [f"accepted  {accepted['duration']:.2f} s", show_pose("goal", accepted["goal"])]
    )
    if args.no_wait:
        report(args, accepted, shown)
        return 0
    done = rig.wait()
    if args.record:
        save_recording(rig.recording(), args.record)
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
        [show_pose("desired", status["desired"]), measured_line(status)]
        + ([f"recorded  {args.record}"] if args.record else []),
    )
    return 0
