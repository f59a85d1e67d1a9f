"""`stewart-calib evaluate`: in simulation, the TRUE pose error a calibration leaves, against
the simulated rig's truth: of a model (geometry + cameras) measuring the paper's trajectory, or
of a closed-loop run of `stewart-host sim`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from calibration.baseframe import CONVENTIONS, DEFAULT_CONVENTION
from host.kinematics import POSE_AXES
from stewart_common.cli import print_json
from stewart_common.errors import InputError

NAME = "evaluate"
#: Poses along the paper's trajectory a model is evaluated at (the first is home).
TRAJECTORY_POSES = 41


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="in simulation: the TRUE pose error of a model or of a closed-loop run (needs the truth)",
        description="Compare with a simulated rig's truth, in mm and mrad per axis (mean absolute): with --cameras, "
        "the poses of the paper's trajectory rendered noise-free and measured as the host does (PoseMeter) with the "
        "model (--geometry, --cameras); with --run, the true pose of a `stewart-host sim` run's closed loop "
        "(closed_loop.csv). "
        "Absolute: against the truth expressed in the base-frame convention (--frame, docs/calibration.md); "
        "relative: the motion from home against the true motion (no frame needed).",
    )
    parser.add_argument(
        "--true-geometry", required=True, metavar="T", help="the simulated rig's true geometry"
    )
    parser.add_argument("--true-cameras", metavar="TC", help="where the cameras really are (with --cameras)")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--cameras", metavar="C", help="the model's cameras file")
    what.add_argument(
        "--run",
        metavar="DIR",
        help="a run directory of stewart-host sim, or the folder of them "
        "(its --out: the newest run is taken)",
    )
    parser.add_argument(
        "--geometry", metavar="G", help="the model's geometry (with --cameras; default: the paper's rig)"
    )
    parser.add_argument(
        "--unregistered",
        action="store_true",
        help="the cameras are in the left camera's frame (stereo's result, before register): "
        "relative error only",
    )
    parser.add_argument(
        "--frame",
        choices=CONVENTIONS,
        default=DEFAULT_CONVENTION,
        help=f"base-frame convention of the absolute error (default {DEFAULT_CONVENTION})",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"absolute": {x..theta} or null, "relative": {x..theta}, "samples": n} (m, rad)',
    )
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    from calibration.evaluate import model_errors, trajectory_poses
    from host.geometry import load_geometry
    from host.packaged import paper_rig
    from host.vision.cameras import load_cameras

    truth = load_geometry(args.true_geometry)
    if args.run:
        errors = run_directory_errors(truth, Path(args.run), args.frame)
    else:
        if not args.true_cameras:
            raise InputError("--true-cameras: needed with --cameras (where the simulated cameras really are)")
        errors = model_errors(
            load_geometry(args.geometry or paper_rig()),
            load_cameras(args.cameras),
            truth,
            load_cameras(args.true_cameras),
            trajectory_poses(count=TRAJECTORY_POSES),
            args.frame,
            registered=not args.unregistered,
        )
    if args.json:
        print_json(errors.to_json())
    else:
        print(report(errors, args.frame))
    return 0


def run_directory_errors(truth, run: Path, frame: str, label: str = "closed_loop"):
    """TrueErrors of the closed loop (or of the run `label`: open_loop) of run directory `run`
    (LABEL.csv, summary.json), or of the newest run directory in the folder `run`; which one,
    and any incomplete row of its CSV (left out), is said on stderr."""
    from calibration.evaluate import run_errors
    from host.telemetry.csvlog import incomplete_rows, read_telemetry

    if not (run / "summary.json").exists():
        runs = sorted(path.parent for path in run.glob("*/summary.json"))
        if runs:
            run = runs[-1]
            _log(f"evaluating {run}" + (f", the newest of {len(runs)} runs" if len(runs) > 1 else ""))
    summary_path = run / "summary.json"
    try:
        preroll = json.loads(summary_path.read_text(encoding="utf-8"))["preroll_s"]
    except FileNotFoundError:
        raise InputError(f"{summary_path}: file not found (a run directory of stewart-host sim?)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{summary_path}: preroll_s: cannot read ({exc})") from None
    telemetry = run / f"{label}.csv"
    data = read_telemetry(telemetry)
    for line in incomplete_rows(telemetry):
        _log(f"warning: {telemetry}: line {line}: incomplete row left out (the file was cut off?)")
    if "true" not in data:
        raise InputError(f"{telemetry}: no true_* columns (not a simulated run)")
    try:
        return run_errors(truth, data["t_s"], data["desired"], data["true"], float(preroll), frame)
    except ValueError as exc:
        raise InputError(f"{telemetry}: {exc}") from None


def _log(message: str) -> None:
    print(f"stewart-calib evaluate: {message}", file=sys.stderr, flush=True)


def report(errors, frame: str) -> str:
    """Two lines for people, mm and mrad."""

    def line(values) -> str:
        return "  ".join(
            f"{axis} {value * 1e3:.4f} {'mm' if i < 3 else 'mrad'}"
            for i, (axis, value) in enumerate(zip(POSE_AXES, values))
        )

    absolute = "not in the base frame (stereo's result)" if errors.absolute is None else line(errors.absolute)
    return (
        f"TRUE pose error, mean absolute over {errors.samples} poses\n"
        f"  absolute ({frame} frame): {absolute}\n  relative (motion from home): {line(errors.relative)}"
    )
