"""`stewart-calib register`: place the stereo cameras in the platform's base frame."""

from __future__ import annotations

import sys

import numpy as np

from calibration.images import image_pairs, read_grey
from calibration.poses import registration_poses
from calibration.register import (
    MAX_RESIDUAL,
    Registration,
    fit_registration,
    marker_correspondences,
    mean_markers,
    measure_markers,
    provisional_meter,
    registered_cameras,
)
from calibration.rig import (
    add_rig_arguments,
    camera_spec,
    rig_session,
    run_tour,
    true_geometry,
    visit_settings,
)
from host.geometry import load_geometry
from host.kinematics import POSE_AXES
from host.sim.world import is_world
from host.vision.cameras import load_cameras, save_cameras
from stewart_common.cli import print_json
from stewart_common.errors import InputError, JobError
from stewart_common.files import check_output_file, read_csv_table

NAME = "register"
POINT_COLUMNS = ("x", "y", "z", "cx", "cy", "cz")


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="place the cameras in the base frame (from commanded poses or known base points)",
        description="Rigidly fit points known in the base frame to where the cameras triangulate them, and "
        "rewrite the cameras file in the base frame (atomically). The points: the platform's markers at commanded "
        "poses, either driven there now (--can or --sim, as `collect`; poses from --poses or a default set) or "
        "recorded before (--poses with --left/--right image pairs, one pair per pose in sorted order), or points "
        "at known places (--points). The residual (RMS distance, m) includes how well the rig reached "
        f"the commanded poses; above {MAX_RESIDUAL * 1e3:g} mm RMS it is refused and nothing is written.",
    )
    parser.add_argument(
        "--cameras", required=True, metavar="C", help="cameras file from `stewart-calib stereo`"
    )
    parser.add_argument(
        "--geometry", metavar="G", help="geometry file (markers, home height); needed with --poses"
    )
    parser.add_argument(
        "--poses",
        metavar="P.csv",
        help="commanded poses, header x,y,z,alpha,beta,theta (m, rad); "
        "when driving, default: home and a small step along each axis",
    )
    parser.add_argument(
        "--points",
        metavar="P.csv",
        help="header x,y,z,cx,cy,cz: base-frame points and their positions in the cameras' frame (m)",
    )
    parser.add_argument("--left", metavar="GLOB", help="left images, one per commanded pose (with --poses)")
    parser.add_argument("--right", metavar="GLOB", help="right images, paired with --left in sorted order")
    parser.add_argument("--out", metavar="C2", help="cameras file to write (default: rewrite --cameras)")
    add_rig_arguments(parser, required=False)
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"residual": m, "points": n, "dropped": n, "unmeasured": n, "centres": [[x, y, z], [x, y, z]]}',
    )
    parser.set_defaults(handler=handle)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def correspondences(args, cameras) -> tuple[np.ndarray, np.ndarray]:
    """(base points, cameras'-frame points) from --points, from a drive, or from recorded images."""
    if args.points:
        table = read_csv_table(args.points, POINT_COLUMNS)
        return table[:, :3], table[:, 3:]
    driving = bool(args.can or args.sim)
    if not args.geometry or not (driving or (args.poses and args.left and args.right)):
        raise InputError(
            "register: give --points P.csv, or --geometry with --can/--sim (drive the rig), "
            "or --geometry with --poses, --left and --right (recorded pairs)"
        )
    geometry = load_geometry(args.geometry)
    if driving:
        poses = read_csv_table(args.poses, POSE_AXES) if args.poses else default_poses(geometry)
        measured = drive(args, geometry, cameras, poses)
    else:
        poses = read_csv_table(args.poses, POSE_AXES)
        measured = measure_markers(geometry, cameras, recorded_pairs(args, cameras, len(poses)), log=_log)
    _log(
        f"markers measured at {int(np.sum(np.any(np.isfinite(measured[..., 0]), axis=1)))} of {len(poses)} poses"
    )
    return marker_correspondences(geometry, poses, measured)


def default_poses(geometry) -> np.ndarray:
    """registration_poses, saying which were left out for being outside the workspace."""
    poses, outside = registration_poses(geometry)
    if outside:
        _log(f"default poses outside the workspace, left out: {', '.join(outside)} (m, rad)")
    return poses


def recorded_pairs(args, cameras, count: int) -> list:
    pairs = image_pairs(args.left, args.right)
    if len(pairs) != count:
        raise InputError(f"{args.poses}: {count} poses but {len(pairs)} image pairs; need one pair per pose")
    return [
        (read_grey(left, cameras.image_size), read_grey(right, cameras.image_size)) for left, right in pairs
    ]


def drive(args, geometry, cameras, poses: np.ndarray) -> np.ndarray:
    """(K, N, 3) mean marker centres (cameras' frame) measured at each pose the rig is driven to."""
    settings = visit_settings(args)
    camera = camera_spec(args)
    if camera.simulated and not args.true_cameras and not is_world(camera.argument):
        raise InputError(
            "--true-cameras: simulated cameras (sim:T) need their true placement in the base frame"
        )
    meter, rotation, translation = provisional_meter(geometry, cameras)
    count = len(geometry.markers)
    measured = np.full((len(poses), count, 3), np.nan)

    def on_pose(index: int, measurements: list) -> None:
        _log(f"[{index + 1}/{len(poses)}] {len(measurements)} measurement(s)")
        if len(measurements) >= settings.min_measurements:
            measured[index] = mean_markers(measurements, rotation, translation, count)
        else:
            _log(f"pose {index + 1}: markers not measured ({vision.last_failure or 'no frames'}); left out")

    with rig_session(args, meter) as (manager, vision, stop):
        run_tour(manager, geometry, poses, vision, on_pose, settings, stop, _log)
    if not np.any(np.isfinite(measured)):
        raise JobError("register: the markers were not measured at any pose")
    return measured


def handle(args) -> int:
    out = args.out or args.cameras
    check_output_file(out, "--out" if args.out else "--cameras")
    cameras = load_cameras(args.cameras)
    base, measured = correspondences(args, cameras)
    registration = fit_registration(base, measured, source=args.points or args.poses or "register")
    placed = registered_cameras(cameras, registration.R, registration.t)
    save_cameras(placed, out, header=_header(registration, args))
    measured_points = np.all(np.isfinite(measured), axis=1)
    dropped = int(np.count_nonzero(~registration.kept & measured_points))
    summary = {
        "residual": registration.residual,
        "points": int(np.count_nonzero(registration.kept)),
        "dropped": dropped,
        "unmeasured": int(np.count_nonzero(~measured_points)),
        "centres": [camera.centre.tolist() for camera in placed.views],
    }
    if args.json:
        print_json(summary)
    else:
        print(
            f"registered {summary['points']} of {len(measured)} points ({dropped} outliers dropped, "
            f"{summary['unmeasured']} not measured): residual {registration.residual * 1e3:.3f} mm RMS"
        )
        for camera in placed.views:
            print(
                f"{camera.name:>5} camera centre in the base frame: {np.round(camera.centre, 4).tolist()} m"
            )
        print(f"wrote {out}")
    return 0


def _header(registration: Registration, args) -> str:
    data = args.points or (
        f"{args.poses or 'default poses'} driven on {args.can or true_geometry(args)}"
        if args.can or args.sim
        else f"{args.poses} with {args.left} / {args.right}"
    )
    return (
        f"# Cameras from {args.cameras}, placed in the base frame by stewart-calib register from {data}:\n"
        f"# {int(np.count_nonzero(registration.kept))} points, residual {registration.residual * 1e3:.3f} mm RMS.\n"
    )
