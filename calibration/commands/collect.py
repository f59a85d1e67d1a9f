"""`stewart-calib collect`: drive the rig through planned calibration poses and record D.csv."""

from __future__ import annotations

import math
import sys

from calibration.collect import collect, completed_rows, read_collection
from calibration.poses import (
    DESIGNS,
    MAX_PLANNED_POSES,
    MIN_PLANNED_POSES,
    PoseRange,
    markers_visible,
    plan_calibration_poses,
)
from calibration.rig import add_rig_arguments, rig_session, visit_settings
from stewart_common.cli import print_json, seed
from stewart_common.errors import InputError
from stewart_common.files import check_output_file

NAME = "collect"
DEFAULT_POSES = 40


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="drive the rig through calibration poses, record extensions and vision poses (D.csv)",
        description="Plan a well-conditioned set of calibration poses (D-optimal for the 42 parameters, or with "
        "--design bundle for cameras and geometry together; inside the workspace, markers in view of both cameras), drive the rig to each one open-loop (every move checked "
        "against the workspace and leg speed limits first), let it settle, and record the extensions the legs "
        "report, the pose the cameras measure and each marker's image centroid in each camera (averaged; nan where not "
        "seen) as one row of --out, rewritten atomically after "
        "every pose. Run it again with the same plan to resume after an interruption. Any fault or "
        "SIGINT/SIGTERM stops the legs in a controlled way.",
    )
    add_rig_arguments(parser)
    parser.add_argument(
        "--geometry", required=True, metavar="G", help="geometry the moves are planned with (nominal)"
    )
    parser.add_argument(
        "--cameras", required=True, metavar="C", help="cameras file in the base frame (after register)"
    )
    parser.add_argument(
        "--out", required=True, metavar="D.csv", help="calibration data file (resumed if it exists)"
    )
    parser.add_argument(
        "--poses",
        type=int,
        default=DEFAULT_POSES,
        help=f"number of calibration poses, {MIN_PLANNED_POSES} to {MAX_PLANNED_POSES} (default {DEFAULT_POSES})",
    )
    parser.add_argument("--seed", type=seed, default=0, help="seed of the pose plan (default 0)")
    parser.add_argument(
        "--translation", type=float, metavar="M", help="x, y range ± (m; default 0.35 x platform radius)"
    )
    parser.add_argument(
        "--lift", type=float, metavar="M", help="z range ± (m; default a quarter of the stroke)"
    )
    parser.add_argument(
        "--tilt", type=float, default=0.2, metavar="RAD", help="angle range ± (rad, below pi/2; default 0.2)"
    )
    parser.add_argument(
        "--design",
        choices=DESIGNS,
        default="geometry",
        help="what the poses are chosen to determine: the 42 geometry parameters (default, for "
        "`geometry`) or cameras and geometry together (for `bundle`; spreads the markers over the images)",
    )
    parser.add_argument(
        "--plan-only", action="store_true", help="print the planned poses (CSV) and move nothing"
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"rows": n, "collected": n, "skipped": [...], "out": D.csv}',
    )
    parser.set_defaults(handler=handle)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def check_ranges(args) -> None:
    """InputError naming the option when --translation, --lift or --tilt is out of range
    (--poses: plan_calibration_poses)."""
    for option, value in (("--translation", args.translation), ("--lift", args.lift)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise InputError(f"{option}: must be a finite range >= 0 m, got {value}")
    if not 0 < args.tilt < math.pi / 2:
        raise InputError(f"--tilt: must be > 0 and < pi/2 rad, got {args.tilt}")


def handle(args) -> int:
    from host.geometry import load_geometry
    from host.vision.cameras import load_cameras
    from host.vision.meter import PoseMeter

    check_ranges(args)
    geometry = load_geometry(args.geometry)
    cameras = load_cameras(args.cameras)
    settings = visit_settings(args)
    if not args.plan_only:
        check_output_file(args.out, "--out")
        existing = read_collection(args.out, len(geometry.markers))
    where = PoseRange(args.translation, args.lift, args.tilt, accept=markers_visible(geometry, cameras))
    plan = plan_calibration_poses(geometry, args.poses, args.seed, where, args.design, cameras)
    if args.plan_only:
        from calibration.dataset import format_table
        from host.kinematics import POSE_AXES

        sys.stdout.write(format_table(POSE_AXES, plan))
        return 0
    done = completed_rows(plan, existing, args.out)
    if len(done):
        _log(f"resuming {args.out}: {len(done)} of {len(plan)} poses already recorded")
    session = rig_session(
        args, PoseMeter(geometry, cameras), seed=args.seed, files=(args.geometry, args.cameras)
    )
    with session as (manager, vision, stop):
        result = collect(
            manager, geometry, plan, vision, args.out, existing, settings, log=_log, stop_signals=stop
        )
    summary = {
        "rows": int(len(result.table)),
        "collected": result.collected,
        "skipped": [k + 1 for k in result.skipped],
        "out": args.out,
    }
    if args.json:
        print_json(summary)
    else:
        print(
            f"{args.out}: {summary['rows']} of {len(plan)} poses recorded ({result.collected} now"
            + (f"; skipped {summary['skipped']}, run again to retry them" if result.skipped else "")
            + ")"
        )
    return 0
