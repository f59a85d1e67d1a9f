"""`stewart-host measure`: the platform's pose from one stereo pair of images."""

from __future__ import annotations

import numpy as np

from host.cliutil import format_pose, parse_pose, pose_to_dict
from host.geometry import load_geometry
from host.vision.cameras import load_cameras
from host.vision.markers import ESTIMATORS
from host.vision.meter import PoseMeter
from host.vision.pose_fit import METHODS
from host.vision.sources import read_image
from stewart_common.cli import print_json

NAME = "measure"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="measure the platform's pose from a stereo pair of images",
        description="Finds the circular markers in both images, matches and names them, triangulates them, "
        "corrects the eccentricity bias and fits the pose (relative to home). Exit 1 with a one-line reason "
        "when the pair shows no trustworthy pose (blank or unreadable image, a missing marker, an "
        "inconsistent pair); exit 2 for a bad geometry or cameras file.",
    )
    parser.add_argument("--geometry", required=True, metavar="G", help="geometry YAML file (docs/files.md)")
    parser.add_argument(
        "--cameras", required=True, metavar="C", help="stereo cameras YAML file (docs/files.md)"
    )
    parser.add_argument("--left", required=True, metavar="L.png", help="left camera image")
    parser.add_argument("--right", required=True, metavar="R.png", help="right camera image")
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="lsq",
        help="lsq: least squares over all markers (default); paper: the paper's §3.3 method",
    )
    parser.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default="centroid",
        help="sub-pixel marker centre: background-subtracted intensity centroid (default, fastest) or "
        "ellipse fit on sub-pixel edges (a little more accurate, slower)",
    )
    parser.add_argument(
        "--guess",
        metavar="x,y,z,alpha,beta,theta",
        help="roughly where the platform is (m, rad; default: home): names the markers of a symmetric "
        "layout, which their distances cannot",
    )
    parser.add_argument(
        "--no-bias-correction",
        action="store_true",
        help="skip the eccentricity (perspective) bias correction",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"pose": {...}, "markers": [[x,y,z],...], "residual": r} (SI, markers in the base frame)',
    )
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    prior = parse_pose(args.guess, "--guess") if args.guess else np.zeros(6)
    geometry = load_geometry(args.geometry)
    cameras = load_cameras(args.cameras)
    left, right = read_image(args.left), read_image(args.right)
    meter = PoseMeter(
        geometry, cameras, args.method, estimator=args.estimator, bias_correction=not args.no_bias_correction
    )
    meter.prior = prior
    result = meter.measure(left, right)
    markers = [None if not np.all(np.isfinite(p)) else [float(v) for v in p] for p in result.markers_base]
    if args.json:
        print_json(
            {
                "pose": pose_to_dict(result.pose),
                "markers": markers,
                "residual": result.residual,
                "reprojection_error": result.reprojection_error,
            }
        )
        return 0
    print(f"pose  {format_pose(result.pose)}")
    for k, point in enumerate(markers, start=1):
        text = (
            "not seen in both images"
            if point is None
            else "  ".join(f"{axis} {v * 1e3:+10.3f} mm" for axis, v in zip("xyz", point))
        )
        print(f"marker {k}  {text}")
    print(
        f"rigid-fit residual {result.residual * 1e3:.4f} mm, reprojection error {result.reprojection_error:.3f} px, "
        f"method {args.method}"
    )
    return 0
