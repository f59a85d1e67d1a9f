"""`stewart-host sim`: the whole system on this machine — six firmware_sim nodes in lockstep
on a virtual CAN bus, a simulated rig with manufacturing errors, simulated stereo cameras —
running the paper's trajectory open- and closed-loop and printing the paper's Table 1."""

from __future__ import annotations

import sys
from pathlib import Path

from common.cli import print_json
from common.errors import InputError
from host.geometry import load_geometry
from host.packaged import paper_cameras, paper_rig
from protocol.frames import SYNC_RATE

MANUFACTURING_ERROR_MM = 2.0  # host.simulation.MANUFACTURING_ERROR, without importing the simulator for --help

NAME = "sim"


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="the whole system simulated on this machine (nothing to plug in)",
        description="Six simulated link controllers in lockstep on a virtual CAN bus, a simulated rig whose "
        "true geometry differs from the nominal one, simulated stereo cameras; runs the paper's trajectory "
        "(all six axes at uniform velocity to x, y 150 mm, z 50 mm, alpha, beta 5 deg, theta 10 deg, 20 s) "
        "open-loop and then closed-loop, prints the paper's Table 1 for this run beside the paper's, and "
        "writes telemetry, the CAN log, a summary and plots to a run directory. Errors are the TRUE pose "
        "minus the desired pose (mean absolute, m and rad in JSON).",
    )
    parser.add_argument("--geometry", metavar="G", help="nominal geometry the host plans with (default: the paper's rig)")
    parser.add_argument("--true-geometry", metavar="T",
                        help=f"the rig's real geometry (default: G plus seeded errors up to ±{MANUFACTURING_ERROR_MM:g} mm "
                        "per joint coordinate and per leg zero)")
    parser.add_argument("--cameras", metavar="C", help="stereo cameras file (default: the paper's set-up, 768x576)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the manufacturing errors, encoder and image noise (default 0)")
    parser.add_argument("--camera-rate", type=float, default=50.0, metavar="HZ",
                        help="vision measurements per second, a divisor of the 200 Hz SYNC (default 50)")
    parser.add_argument("--out", default="runs", metavar="DIR", help="where the run directory is made (default ./runs)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--json", action="store_true",
                        help='print {"open_loop": {...}, "closed_loop": {...}, "improvement": {...}, ...} (m, rad, fractions)')
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    # Imported here: the simulator pulls in OpenCV, firmware_sim and matplotlib, which the
    # other sub-commands do not need.
    from host.sim.experiment import ExperimentSettings, run_experiment
    from host.sim.rig import perturbed_geometry
    from host.sim.table1 import format_table1
    from host.telemetry.rundir import make_run_directory
    from host.telemetry.status import StatusLine
    from host.vision.cameras import load_cameras

    nominal = load_geometry(args.geometry or paper_rig())
    true = load_geometry(args.true_geometry) if args.true_geometry else perturbed_geometry(nominal, args.seed)
    cameras = load_cameras(args.cameras or paper_cameras())
    if not 0 < args.camera_rate <= SYNC_RATE:
        raise InputError(f"--camera-rate: must be in (0, {SYNC_RATE:g}] Hz, got {args.camera_rate}")
    run_directory = make_run_directory(Path(args.out), "sim")
    settings = ExperimentSettings(camera_rate=args.camera_rate, plots=not args.no_plots)
    print(f"stewart-host sim: run directory {run_directory}", file=sys.stderr)
    status = StatusLine(sys.stderr)
    result = run_experiment(nominal, true, cameras, run_directory, args.seed, settings, status)
    status.finish()
    if args.json:
        print_json({**result.table.to_json(), "run_directory": str(run_directory)})
    else:
        print(format_table1(result.table))
        print(f"\n{result.simulated_time:.0f} s simulated in {result.wall_time:.1f} s; "
              f"vision measurements {result.measurements}; telemetry, CAN log and plots in {run_directory}")
    return 0
