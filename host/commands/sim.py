"""`stewart-host sim`: the whole system on this machine — six firmware_sim nodes in lockstep
on a virtual CAN bus, a simulated rig with manufacturing errors, simulated stereo cameras that
behave as a simulated world says (docs/world.md) — running the paper's trajectory open- and
closed-loop and printing the paper's Table 1."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from host.cliutil import corrector_settings, max_correction
from host.commands.run import add_correction_options
from host.geometry import load_geometry
from host.packaged import paper_rig
from stewart_common.cli import print_json, seed
from stewart_common.errors import InputError

NAME = "sim"
MAX_DURATION = 3600.0  # s of the paper's trajectory
MAX_LATENCY = (
    1.0  # s of simulated camera latency (the loop matches a measurement to the last 2 s of commands)
)
DEFAULT_WORLD = "lab"
WORLD_PRESETS = (
    "ideal",
    "lab",
    "paper",
)  # host.sim.world.PRESETS, without importing the simulator for --help
ENGINES = ("python", "c")  # firmware_sim.runtime.ENGINES, likewise


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="the whole system simulated on this machine (nothing to plug in)",
        description="Six simulated link controllers in lockstep on a virtual CAN bus, a simulated rig whose "
        "true geometry differs from the nominal one, simulated stereo cameras that behave as the world says "
        "(frame rate, exposure, latency, trigger skew, drift, ...; docs/world.md); runs the paper's trajectory "
        "(all six axes at uniform velocity to x, y 150 mm, z 50 mm, alpha, beta 5 deg, theta 10 deg, 20 s) "
        "open-loop and then closed-loop, prints the paper's Table 1 for this run beside the paper's, and "
        "writes telemetry, the CAN log, a summary and plots to a run directory. Errors are the TRUE pose "
        "minus the desired pose (mean absolute, m and rad in JSON).",
    )
    parser.add_argument(
        "--world",
        default=DEFAULT_WORLD,
        metavar="W",
        help=f"the simulated world: {', '.join(WORLD_PRESETS)} or a world file (default {DEFAULT_WORLD}): "
        "ideal = the host's cameras are the true ones and images are instant; lab = industrial "
        "cameras, board-calibrated; paper = the paper's 768x576 CCD cameras at 12.5 Hz",
    )
    parser.add_argument(
        "--geometry", metavar="G", help="nominal geometry the host plans with (default: the paper's rig)"
    )
    parser.add_argument(
        "--true-geometry",
        metavar="T",
        help="the rig's real geometry (default: the world's: G plus its seeded manufacturing errors)",
    )
    parser.add_argument(
        "--true-cameras",
        metavar="TC",
        help="where the cameras really are, a cameras file (default: the world's)",
    )
    parser.add_argument(
        "--cameras",
        metavar="C",
        help="the cameras file the host measures with (default: the world's board-calibrated one)",
    )
    parser.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the manufacturing errors, encoder and image noise (default 0)",
    )
    parser.add_argument(
        "--camera-rate", type=float, metavar="HZ", help="the cameras' frame rate (default: the world's)"
    )
    parser.add_argument(
        "--vision-latency",
        type=float,
        metavar="S",
        help=f"from the middle of an exposure to the pair's delivery, 0..{MAX_LATENCY:g} s (default: the world's)",
    )
    add_correction_options(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=20.0,
        metavar="S",
        help=f"the paper's trajectory done in S seconds, at most {MAX_DURATION:g} (default 20, the paper's)",
    )
    parser.add_argument(
        "--log",
        default="runs",
        metavar="DIR",
        help="write telemetry CSVs, CAN log, summary and plots in a run directory under DIR (default ./runs)",
    )
    parser.add_argument(
        "--out", dest="log", default=argparse.SUPPRESS, help=argparse.SUPPRESS
    )  # the old --log
    parser.add_argument(
        "--engine",
        choices=ENGINES,
        default="python",
        help="what runs the six nodes' logic: python (firmware_sim, the default) or c (the C firmware, "
        "built with `make -C firmware`; docs/firmware.md)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"open_loop": {...}, "closed_loop": {...}, "improvement": {...}, ...} (m, rad, fractions)',
    )
    parser.set_defaults(handler=handle)


def _check_numbers(args) -> None:
    """The numeric options, finite and in range, before anything is made; InputError naming
    the option. The world checks --camera-rate's range, corrector_settings --gain's."""
    for option in ("--duration", "--camera-rate", "--vision-latency", "--gain"):
        value = getattr(args, option[2:].replace("-", "_"))
        if value is not None and not math.isfinite(value):
            raise InputError(f"{option}: must be a finite number, got {value}")
    if not 0 < args.duration <= MAX_DURATION:
        raise InputError(f"--duration: must be in (0, {MAX_DURATION:g}] s, got {args.duration:g}")
    if args.vision_latency is not None and not 0 <= args.vision_latency <= MAX_LATENCY:
        raise InputError(f"--vision-latency: must be in [0, {MAX_LATENCY:g}] s, got {args.vision_latency:g}")


def handle(args) -> int:
    # Imported here: the simulator pulls in OpenCV, firmware_sim and matplotlib, which the
    # other sub-commands do not need.
    from host.sim.experiment import ExperimentSettings, experiment_trajectory, run_experiment
    from host.sim.rig import check_engine
    from host.sim.table1 import format_table1
    from host.sim.world import load_world, truth_of, with_camera_overrides
    from host.telemetry.rundir import make_run_directory
    from host.telemetry.status import StatusLine
    from host.vision.cameras import load_cameras

    _check_numbers(args)
    check_engine(args.engine)
    world = with_camera_overrides(load_world(args.world), args.camera_rate, args.vision_latency)
    nominal = load_geometry(args.geometry or paper_rig())
    true_geometry = load_geometry(args.true_geometry) if args.true_geometry else None
    true_cameras = load_cameras(args.true_cameras) if args.true_cameras else None
    truth = truth_of(world, nominal, args.seed, true_geometry, true_cameras)
    cameras = load_cameras(args.cameras or world.host_cameras)
    labels = {"world": world.name, "world_description": world.description}
    settings = ExperimentSettings(
        duration=args.duration,
        corrector=corrector_settings(args.gain),
        max_correction=max_correction(args.max_correction),
        plots=not args.no_plots,
        labels=labels,
        engine=args.engine,
    )
    try:
        # too short a duration is found before the run directory is made
        experiment_trajectory(nominal, settings, cameras)
    except InputError as exc:
        raise InputError(f"--duration {args.duration:g}: {exc}") from None
    run_directory = make_run_directory(Path(args.log), "sim")
    print(f"stewart-host sim: world {world.name}, run directory {run_directory}", file=sys.stderr)
    status = StatusLine(sys.stderr)
    try:
        result = run_experiment(nominal, truth, cameras, run_directory, args.seed, settings, status)
    finally:
        status.finish()
    if result.correction_warning:
        print(f"stewart-host sim: warning: {result.correction_warning}", file=sys.stderr)
    if args.json:
        print_json(
            {
                "ended": result.ended,
                **result.table.to_json(),
                "run_directory": str(run_directory),
                **labels,
                "host_cameras": cameras.source,
                "host_geometry": nominal.source,
                "wall_time_s": result.wall_time,
                "correction": result.correction,
            }
        )
    else:
        behaviour = truth.behaviour
        setting = (
            f"world {world.name}: cameras {behaviour.rate:g} Hz, latency {behaviour.latency * 1e3:g} ms; "
            f"host cameras {cameras.source}; host geometry {nominal.source}; true cameras {truth.cameras.source}"
        )
        print(format_table1(result.table, setting))
        written = "telemetry and CAN log" if args.no_plots else "telemetry, CAN log and plots"
        print(
            f"\n{result.simulated_time:.0f} s simulated in {result.wall_time:.1f} s; "
            f"vision measurements {result.measurements}; {written} in {run_directory}"
        )
    return 0
