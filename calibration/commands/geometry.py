"""`stewart-calib geometry`: fit the 42 kinematic parameters to D.csv, write the fitted geometry."""

from __future__ import annotations

import numpy as np

from calibration.dataset import read_dataset
from calibration.geometry_fit import (
    DEFAULT_HOLDOUT,
    PARAMETERS,
    GeometryFit,
    fit_geometry,
    parameter_names,
)
from host.geometry import load_geometry, save_geometry
from stewart_common.cli import print_json, seed
from stewart_common.files import check_output_file

NAME = "geometry"
#: Parameters listed in the human report, largest standard deviation first.
SHOWN_STD = 6


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="fit the 42 kinematic parameters (joints, leg zeros) to calibration data",
        description="Fit base joints, platform joints and leg_length_at_zero (42 parameters) so that the "
        "extensions predicted by inverse kinematics of the measured poses match the recorded ones "
        "(scipy least_squares). RMS values are of these leg-extension residuals, in metres. A held-out "
        "part of the rows validates a fit made without them; the written geometry is fitted on all rows. "
        "Nothing is written when the data or the fit is bad.",
    )
    parser.add_argument(
        "--nominal", required=True, metavar="G", help="nominal geometry YAML file (docs/files.md)"
    )
    parser.add_argument(
        "--data",
        required=True,
        metavar="D.csv",
        help="calibration data: header s1..s6,x,y,z,alpha,beta,theta (m, rad)",
    )
    parser.add_argument(
        "--out", required=True, metavar="G2", help="fitted geometry file to write (same schema)"
    )
    add_fit_arguments(parser, "rows")
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"rms_before": m, "rms_after": m, "parameters": 42, ...} '
        "(leg-extension residual RMS in metres; also hold-out RMS, condition number, std)",
    )
    parser.set_defaults(handler=handle)


def add_fit_arguments(parser, rows: str) -> None:
    """--robust, --holdout and --seed, shared by the fitting commands (`rows`: what is held out)."""
    parser.add_argument(
        "--robust",
        action="store_true",
        help="soft-L1 loss (scale from the residuals' median absolute deviation) against outliers",
    )
    parser.add_argument(
        "--holdout",
        type=float,
        default=DEFAULT_HOLDOUT,
        metavar="F",
        help=f"fraction of {rows} held out for validation (default {DEFAULT_HOLDOUT}; 0: none)",
    )
    parser.add_argument("--seed", type=seed, default=0, help="seed of the hold-out split (default 0)")


def handle(args) -> int:
    check_output_file(args.out, "--out")
    nominal = load_geometry(args.nominal)
    data = read_dataset(args.data)
    fit = fit_geometry(nominal, data, robust=args.robust, holdout=args.holdout, seed=args.seed)
    save_geometry(fit.geometry, args.out, header=_header(fit, args))
    if args.json:
        print_json(summary(fit))
    else:
        print(report(fit))
    return 0


def summary(fit: GeometryFit) -> dict:
    """The JSON object: the documented keys first, then validation and uncertainty (SI)."""
    std = fit.std
    return {
        "rms_before": fit.rms_before,
        "rms_after": fit.rms_after,
        "parameters": PARAMETERS,
        "poses": fit.rows,
        "holdout_poses": fit.holdout_rows,
        "rms_holdout_before": fit.holdout_rms_before,
        "rms_holdout_after": fit.holdout_rms_after,
        "condition_number": fit.condition_number,
        "tolerance": fit.tolerance,
        "loss": fit.loss,
        "outliers": fit.outliers,
        "std": {
            "base_joints": std[:18].reshape(6, 3).tolist(),
            "platform_joints": std[18:36].reshape(6, 3).tolist(),
            "leg_length_at_zero": std[36:].tolist(),
        },
    }


def report(fit: GeometryFit) -> str:
    """A report for people, in mm."""
    lines = [
        f"leg-extension residual RMS over {fit.rows} poses: nominal {fit.rms_before * 1e3:.4f} mm -> "
        f"fitted {fit.rms_after * 1e3:.4f} mm ({fit.loss} loss, {fit.outliers} outliers)",
    ]
    if fit.holdout_rms_before is not None and fit.holdout_rms_after is not None:
        lines.append(
            f"held-out validation on {fit.holdout_rows} poses not used in the fit: nominal "
            f"{fit.holdout_rms_before * 1e3:.4f} mm -> fitted {fit.holdout_rms_after * 1e3:.4f} mm"
        )
    lines.append(f"condition number (column-normalised identification Jacobian): {fit.condition_number:.1f}")
    lines.append(
        f"tolerance written (the vision correction's limits follow it): {fit.tolerance * 1e3:.4f} mm"
    )
    names = parameter_names()
    lines.append("largest parameter standard deviations:")
    for index in np.argsort(-fit.std)[:SHOWN_STD]:
        lines.append(f"  {names[index]:<24} {fit.std[index] * 1e3:8.4f} mm")
    for name, std in (
        ("base_joints", fit.std[:18]),
        ("platform_joints", fit.std[18:36]),
        ("leg_length_at_zero", fit.std[36:]),
    ):
        lines.append(f"  {name:<24} median std {np.median(std) * 1e3:8.4f} mm")
    return "\n".join(lines)


def _header(fit: GeometryFit, args) -> str:
    if fit.holdout_rms_before is not None and fit.holdout_rms_after is not None:
        held = (
            f"# held out {fit.holdout_rows} poses: {fit.holdout_rms_before * 1e3:.4f} mm nominal, "
            f"{fit.holdout_rms_after * 1e3:.4f} mm fitted\n"
        )
    else:
        held = ""
    return (
        f"# Fitted by stewart-calib geometry from {args.nominal} and {args.data} ({fit.rows} poses, {fit.loss} loss).\n"
        f"# Leg-extension residual RMS: {fit.rms_before * 1e3:.4f} mm nominal, {fit.rms_after * 1e3:.4f} mm fitted.\n"
        f"{held}# Condition number {fit.condition_number:.1f}; largest parameter std {fit.std.max() * 1e3:.4f} mm.\n"
        f"# tolerance: the fit's leg-length uncertainty and residual (docs/calibration.md).\n"
    )
