"""`stewart-calib bundle`: one joint fit of both cameras, the platform's 42 kinematic
parameters (optionally the marker layout) and every pose to the markers' images and the
legs' encoders in D.csv; writes the fitted geometry and cameras files."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from calibration.baseframe import CONVENTIONS, DEFAULT_CONVENTION
from calibration.bundle import (
    DEFAULT_ENCODER_NOISE,
    DEFAULT_FREE_INTRINSICS,
    DEFAULT_IMAGE_NOISE,
    BundleFit,
    BundleSettings,
    describe,
    fit_bundle,
)
from calibration.commands.geometry import add_fit_arguments
from calibration.dataset import read_bundle_dataset
from host.geometry import load_geometry, save_geometry
from host.kinematics import POSE_AXES
from host.vision.cameras import load_cameras, save_cameras
from stewart_common.cli import print_json
from stewart_common.errors import InputError, JobError
from stewart_common.files import check_output_file

NAME = "bundle"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="fit cameras and geometry together to the markers' images and the legs' encoders (bundle adjustment)",
        description="Fit both cameras (intrinsics named by --intrinsics, the right camera relative to the left, the "
        "pair relative to the base), the 42 kinematic parameters (and with --fit-markers the marker layout's shape) "
        "and every pose at once, minimising the markers' reprojection error (px, the area centroid of each projected "
        "circle) with the encoders' extensions as measurements. The base frame is a convention of docs/calibration.md "
        "(--frame). D.csv needs s1..s6, x..theta and the image "
        "columns m{j}_left_u, m{j}_left_v, m{j}_right_u, m{j}_right_v (nan where not seen), as `collect` writes them. "
        "A held-out part of the poses validates a fit made without them. Nothing is written when the data or the fit "
        "is bad. Progress goes to stderr.",
    )
    parser.add_argument(
        "--nominal", required=True, metavar="G", help="nominal geometry YAML file (the starting point)"
    )
    parser.add_argument(
        "--cameras", required=True, metavar="C", help="cameras file in the base frame (stereo + register)"
    )
    parser.add_argument("--data", required=True, metavar="D.csv", help="calibration data with image columns")
    parser.add_argument("--out", required=True, metavar="G2", help="fitted geometry file to write")
    parser.add_argument("--out-cameras", required=True, metavar="C2", help="fitted cameras file to write")
    parser.add_argument(
        "--intrinsics",
        default=",".join(DEFAULT_FREE_INTRINSICS),
        metavar="LIST",
        help="intrinsics fitted in both cameras, from fx,fy,cx,cy,k1,k2,p1,p2,k3, or none (default "
        f"{','.join(DEFAULT_FREE_INTRINSICS)}: the markers cover about a fifth of each image, too little "
        "for p1, p2, k3, which keep their board-calibration values)",
    )
    parser.add_argument(
        "--fit-markers",
        action="store_true",
        help="also fit the marker layout's shape (its in-plane coordinates, less an in-plane rigid motion)",
    )
    parser.add_argument(
        "--image-noise",
        type=float,
        default=DEFAULT_IMAGE_NOISE,
        metavar="PX",
        help=f"standard deviation of a marker image coordinate (px, default {DEFAULT_IMAGE_NOISE:g})",
    )
    parser.add_argument(
        "--encoder-noise",
        type=float,
        default=DEFAULT_ENCODER_NOISE,
        metavar="M",
        help=f"standard deviation of an encoder's extension (m, default {DEFAULT_ENCODER_NOISE:g})",
    )
    parser.add_argument(
        "--frame",
        choices=CONVENTIONS,
        default=DEFAULT_CONVENTION,
        help="base-frame convention of the results: zero-pose (default: the platform frame where every "
        "leg reads 0 is home, the base frame that lowered by home_height; as well determined as a pose) "
        "or base-joints (centroid and plane of the six base joints, x towards joints 1 and 2; for a rig "
        "whose base joints are surveyed; uncertain by the base joints' heights)",
    )
    add_fit_arguments(parser, "poses")
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"rms_px_before": px, "rms_px_after": px, "parameters": n, "rms_holdout_px_after": px, '
        '"condition_number": c, ...} (std in SI units)',
    )
    parser.set_defaults(handler=handle)


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _intrinsics(text: str) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    return () if names == ("none",) else names


def _check_outputs(args) -> None:
    """InputError before any work when the two result files cannot both be written."""
    if Path(args.out).resolve() == Path(args.out_cameras).resolve():
        raise InputError(f"--out-cameras: {args.out_cameras}: the same file as --out")
    check_output_file(args.out, "--out")
    check_output_file(args.out_cameras, "--out-cameras")


def handle(args) -> int:
    settings = BundleSettings(
        free_intrinsics=_intrinsics(args.intrinsics),
        fit_markers=args.fit_markers,
        image_noise=args.image_noise,
        encoder_noise=args.encoder_noise,
        robust=args.robust,
        holdout=args.holdout,
        seed=args.seed,
        frame=args.frame,
    )
    settings.check()
    _check_outputs(args)
    nominal = load_geometry(args.nominal)
    cameras = load_cameras(args.cameras)
    data = read_bundle_dataset(args.data, len(nominal.markers), cameras.image_size)
    fit = fit_bundle(nominal, cameras, data, settings, log=_log)
    _write(fit, args)
    if args.json:
        print_json(summary(fit))
    else:
        print(report(fit))
    return 0


def _write(fit: BundleFit, args) -> None:
    """Both files, or neither: the geometry is put back as it was when the cameras fail."""
    geometry_path = Path(args.out)
    previous = geometry_path.read_bytes() if geometry_path.is_file() else None
    header = _header(fit, args)
    save_geometry(fit.geometry, args.out, header=header)
    try:
        save_cameras(fit.cameras, args.out_cameras, header=header)
    except InputError as exc:  # atomic_write_text: the path and the reason
        if previous is None:
            geometry_path.unlink(missing_ok=True)
        else:
            geometry_path.write_bytes(previous)
        raise JobError(str(exc)) from None


def summary(fit: BundleFit) -> dict:
    """The JSON object (px, m, rad)."""
    found = fit.identifiability
    return {
        "rms_px_before": fit.rms_px_before,
        "rms_px_after": fit.rms_px_after,
        "rms_px_after_dof": fit.rms_px_after_dof,
        "rms_leg_before": fit.rms_leg_before,
        "rms_leg_after": fit.rms_leg_after,
        "parameters": fit.parameters,
        "parameter_counts": fit.parameter_counts,
        "poses": len(fit.poses),
        "observations": fit.observations,
        "holdout_poses": fit.holdout_poses,
        "rms_holdout_px_before": fit.holdout_rms_px_before,
        "rms_holdout_px_after": fit.holdout_rms_px_after,
        "rms_holdout_px_after_dof": fit.holdout_rms_px_after_dof,
        "condition_number": found.condition_number,
        "sigma0": fit.sigma0,
        "tolerance": fit.tolerance,
        "loss": fit.loss,
        "outliers": [
            {"pose": k, "camera": view, "marker": j, "residual_px": r} for k, view, j, r in fit.outliers
        ],
        "weakest": [
            {"singular_value_ratio": ratio, "parameters": dict(combination)}
            for ratio, combination in found.weakest
        ],
        "std": {key: value for key, value in fit.std.items() if key != "poses"},
        "frame": fit.frame,
        "pose_std_median": dict(zip(POSE_AXES, np.median(np.array(fit.std["poses"]), axis=0).tolist())),
        "seconds": fit.seconds,
    }


def report(fit: BundleFit) -> str:
    """A report for people: px, mm, mrad."""
    found = fit.identifiability
    lines = [
        f"reprojection RMS over {len(fit.poses)} poses ({fit.observations} image points): starting model "
        f"{fit.rms_px_before:.4f} px -> fitted {fit.rms_px_after:.4f} px ({fit.loss} loss, {len(fit.outliers)} outliers); "
        f"leg residual RMS {fit.rms_leg_before * 1e3:.4f} mm -> {fit.rms_leg_after * 1e3:.5f} mm"
    ]
    if fit.rms_px_after_dof is not None:
        lines.append(
            f"image noise estimate (the fitted RMS corrected for the parameters' degrees of freedom) "
            f"{fit.rms_px_after_dof:.4f} px"
        )
    if fit.holdout_poses:
        corrected = (
            ""
            if fit.holdout_rms_px_after_dof is None
            else f" ({fit.holdout_rms_px_after_dof:.4f} px corrected for each pose's own 6 unknowns)"
        )
        lines.append(
            f"held-out validation on {fit.holdout_poses} poses not used in the fit: starting model "
            f"{fit.holdout_rms_px_before:.4f} px -> fitted {fit.holdout_rms_px_after:.4f} px{corrected}"
        )
    lines.append(
        f"{fit.parameters} free parameters {fit.parameter_counts}; a-posteriori sigma0 {fit.sigma0:.3f}; "
        f"condition number {found.condition_number:.3g}; {fit.seconds:.1f} s"
    )
    lines.append(
        f"tolerance written (the vision correction's limits follow it): {fit.tolerance * 1e3:.4f} mm"
    )
    lines.append("least determined combinations (singular value / largest):")
    lines += [f"  {ratio:.2e}  {describe(combination)}" for ratio, combination in found.weakest]
    std = fit.std
    for view in ("left", "right"):
        free = {name: value for name, value in std["intrinsics"][view].items() if value > 0}
        lines.append(
            f"  {view} intrinsics std: " + ", ".join(f"{name} {value:.3g}" for name, value in free.items())
        )
    for name in ("base_joints", "platform_joints", "leg_length_at_zero"):
        lines.append(
            f"  {name:<20} median std {np.median(std[name]) * 1e3:.4f} mm, largest {np.max(std[name]) * 1e3:.4f} mm"
        )
    pose = np.median(np.array(std["poses"]), axis=0)
    lines.append(
        "  pose in the base frame, median std: "
        + ", ".join(
            f"{axis} {value * 1e3:.3f} {'mm' if i < 3 else 'mrad'}"
            for i, (axis, value) in enumerate(zip(POSE_AXES, pose))
        )
    )
    return "\n".join(lines)


def _header(fit: BundleFit, args) -> str:
    held = (
        f" held out {fit.holdout_poses} poses: {fit.holdout_rms_px_after:.4f} px."
        if fit.holdout_poses
        else ""
    )
    return (
        f"# Fitted by stewart-calib bundle from {args.nominal}, {args.cameras} and {args.data} ({len(fit.poses)} poses, "
        f"{fit.loss} loss).\n"
        f"# Reprojection RMS {fit.rms_px_before:.4f} px before, {fit.rms_px_after:.4f} px after;{held}\n"
        f"# Base frame: the {args.frame} convention of docs/calibration.md (calibration/baseframe.py).\n"
    )
