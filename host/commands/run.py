"""`stewart-host run` (the default sub-command): move the rig on a CAN bus, closed-loop on
vision by default, to a pose or along a trajectory file."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from host.cliutil import corrector_settings, format_pose, max_correction, parse_pose, pose_to_dict
from host.loop.link import DEFAULT_LEAD, MAX_LEAD, MIN_LEAD
from host.vision.sources import camera_kinds_help
from protocol.frames import SYNC_RATE
from stewart_common.cli import print_json
from stewart_common.errors import InputError, StewartError

if TYPE_CHECKING:  # imported when run runs: --help stays light
    from host.geometry import Geometry
    from host.loop.closed_loop import LoopSettings
    from host.vision.cameras import StereoCameras
    from host.vision.sources import CameraSpec

NAME = "run"
DEFAULT_HOLD = 2.0  # s at the target pose
DEFAULT_CAMERA_RATE = 50.0  # Hz


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="run the closed loop on a CAN bus (the default sub-command)",
        description="Bring the six link nodes up, check the whole motion against the workspace before the first "
        "frame, move from where the platform is to --pose (then hold) or along --trajectory, correcting the "
        "command from the stereo cameras (unless --open-loop), then disable the legs. Any fault, a lost camera or "
        "SIGINT/SIGTERM stops all legs in a controlled way; nothing moves again without a new command. "
        "Example: stewart-host --can can0 --geometry rig.yaml --cameras cams.yaml --camera opencv:0,1 "
        "--pose 0,0,0.02,0,0,0",
    )
    add_rig_options(parser)
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument(
        "--pose", metavar="x,y,z,alpha,beta,theta", help="target pose relative to home (m, rad)"
    )
    target.add_argument(
        "--trajectory", metavar="F", help="trajectory file (YAML moves/waypoints or CSV t,x,..,theta)"
    )
    parser.add_argument(
        "--hold",
        type=float,
        default=DEFAULT_HOLD,
        metavar="S",
        help=f"with --pose: seconds to hold it, correcting (default {DEFAULT_HOLD:g})",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help='print {"pose_desired": {...}, "pose_measured": {...}, "extensions": [6], "faults": [...], '
        '"correction": {"limited": {...}, "residual": {...}, ...}, "vision": {"measurements", "failures", '
        '"last_failure"}, "link": {"late_points", "stalls", "longest_stall_s"}} at the end',
    )
    parser.set_defaults(handler=handle)


def add_bus_options(parser, can_group=None) -> None:
    """--can, --interface, --lockstep and --clear-faults: the bus and the nodes on it, for every
    command that drives the rig (run, serve, stewart-calib collect and register). `can_group`:
    the mutually exclusive group --can belongs to (calibration's --can or --sim)."""
    (can_group or parser).add_argument(
        "--can",
        metavar="CH",
        help="python-can channel: can0, vcan0, ws://127.0.0.1:PORT/ (remote), ... "
        "(default: python-can's config / CAN_CHANNEL)",
    )
    parser.add_argument(
        "--interface",
        metavar="I",
        help="python-can interface: socketcan (default on Linux), pcan, "
        "kvaser, vector, slcan, gs_usb, remote, virtual, ... (default: python-can's config / CAN_INTERFACE)",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="SYNC drives simulated time (only with firmware_sim --lockstep): deterministic, as fast as it computes",
    )
    parser.add_argument(
        "--clear-faults",
        action="store_true",
        help="clear latched node faults at bring-up (otherwise they stop the run)",
    )


def add_camera_options(parser, required: bool = True, default_note: str = "") -> None:
    """--camera, --camera-rate and --true-cameras, for every command that measures on the rig;
    `default_note` says what stands in for --camera when it is not required."""
    parser.add_argument("--camera", required=required, metavar="SRC", help=camera_kinds_help() + default_note)
    parser.add_argument(
        "--camera-rate",
        type=float,
        metavar="HZ",
        help=f"rate of simulated cameras (sim:...) and of lockstep vision (default: a sim:WORLD's own, "
        f"else {DEFAULT_CAMERA_RATE:g}); the vision timeout is three frame periods plus the latency, at least 0.5 s",
    )
    parser.add_argument(
        "--true-cameras",
        metavar="TC",
        help="with simulated cameras (sim:...): where they really are, a cameras file (default: "
        "a world's own, else --cameras)",
    )


def simulated_world(camera: CameraSpec):
    """The world of a `sim:WORLD` camera (host.sim.world.World), else None."""
    from host.sim.world import is_world, load_world

    return load_world(camera.argument) if camera.kind == "sim" and is_world(camera.argument) else None


def camera_rate(requested: float | None, world) -> float:
    """--camera-rate, else the world's own rate with a sim:WORLD camera, else
    DEFAULT_CAMERA_RATE (Hz); InputError outside (0, SYNC_RATE]."""
    rate = requested if requested is not None else (world.cameras.rate if world else DEFAULT_CAMERA_RATE)
    if not 0 < rate <= SYNC_RATE:
        raise InputError(f"--camera-rate: must be in (0, {SYNC_RATE:g}] Hz, got {rate}")
    return rate


def add_rig_options(parser, required: bool = True) -> None:
    """The bus, geometry, camera and loop options of every command that drives the rig
    (run, serve); `required` False when another option (serve --sim) can stand in for
    --geometry, --cameras and --camera."""
    add_bus_options(parser)
    parser.add_argument(
        "--geometry",
        required=required,
        metavar="G",
        help="geometry the host plans with (nominal or calibrated)",
    )
    parser.add_argument(
        "--cameras",
        metavar="C",
        help="stereo cameras file (stewart-calib stereo/register); required "
        "but with --camera sim:WORLD, where it defaults to the world's board-calibrated one",
    )
    add_camera_options(parser, required)
    parser.add_argument(
        "--open-loop", action="store_true", help="no vision correction (the cameras still measure)"
    )
    add_correction_options(parser)
    parser.add_argument(
        "--lead",
        type=float,
        default=DEFAULT_LEAD,
        metavar="S",
        help=f"how far ahead of the legs the host keeps their setpoint buffers, {MIN_LEAD:g}..{MAX_LEAD:g} s "
        f"(default {DEFAULT_LEAD:g}): a host pause shorter than this does not disturb the legs; longer "
        "makes vision corrections act later and a lost host's legs finish more of their path",
    )
    parser.add_argument(
        "--log",
        metavar="DIR",
        help="write telemetry CSV, CAN log (candump .log), summary and plots in a run directory under DIR",
    )


def add_correction_options(parser) -> None:
    """The vision correction's options, of every command that closes the loop (run, serve, sim)."""
    parser.add_argument(
        "--gain",
        type=float,
        metavar="G",
        help="the weight of each vision measurement in the online correction model, (0, 1] (default 0.02: it remembers about the last 50 measurements)",
    )
    parser.add_argument(
        "--max-correction",
        metavar="M,RAD",
        help="the largest correction vision may apply, translation m and rotation rad (default: what a rig "
        "within the geometry file's tolerance can need at each pose, times 1.5; docs/correction.md)",
    )


def check_lead(lead: float) -> None:
    """--lead of every command that drives the rig (run, serve): InputError outside its range."""
    if not MIN_LEAD <= lead <= MAX_LEAD:
        raise InputError(f"--lead: must be in [{MIN_LEAD:g}, {MAX_LEAD:g}] s, got {lead}")


@dataclass(frozen=True)
class RigOptions:
    """What add_rig_options' options say, checked: the geometry and cameras the host uses (and
    their files), the camera source, simulated cameras' true placement (or None), the camera
    rate (Hz) and the loop's settings."""

    geometry: Geometry
    cameras: StereoCameras
    cameras_path: str
    camera: CameraSpec
    true_cameras: StereoCameras | None
    rate: float
    loop_settings: LoopSettings


def rig_options(args) -> RigOptions:
    """The options add_rig_options adds, checked before any bus is opened; InputError naming
    the option. `--camera sim:WORLD` brings the world's cameras file, frame rate and latency."""
    from host.geometry import load_geometry
    from host.loop.closed_loop import LoopSettings, vision_timeout
    from host.vision.cameras import load_cameras
    from host.vision.sources import parse_camera_spec

    geometry = load_geometry(args.geometry)
    camera = parse_camera_spec(args.camera)  # a bad spec or true-geometry file is found before the bus opens
    world = simulated_world(camera)
    cameras_path = args.cameras or (str(world.host_cameras) if world is not None else None)
    if cameras_path is None:
        raise InputError(
            "--cameras: required (only --camera sim:WORLD has a default, the world's cameras file)"
        )
    cameras = load_cameras(cameras_path)
    check_lead(args.lead)
    rate = camera_rate(args.camera_rate, world)
    latency = world.cameras.latency if world is not None else 0.0
    if args.true_cameras and not camera.simulated:
        raise InputError(f"--true-cameras: only for simulated cameras (sim:...), not {args.camera}")
    true_cameras = load_cameras(args.true_cameras) if args.true_cameras else None
    loop_settings = LoopSettings(
        closed_loop=not args.open_loop,
        vision_timeout=vision_timeout(rate, latency),
        corrector=corrector_settings(args.gain),
        max_correction=max_correction(args.max_correction),
    )
    return RigOptions(geometry, cameras, cameras_path, camera, true_cameras, rate, loop_settings)


def handle(args) -> int:
    from host.kinematics import forward_kinematics
    from host.loop.closed_loop import ClosedLoop, StopRequested, correction_report, correction_warning
    from host.loop.session import RigSession, RigTarget
    from host.telemetry.canlog import open_can_log
    from host.telemetry.csvlog import TelemetryCsv
    from host.telemetry.offthread import LogWriter, OffThreadCanLog, OffThreadTelemetry
    from host.telemetry.plots import plot_run_directory
    from host.telemetry.rundir import make_run_directory
    from host.telemetry.status import StatusLine
    from host.telemetry.summary import write_summary
    from host.trajectory import check_motion, hold, lead_in, load_trajectory
    from host.vision.meter import PoseMeter
    from protocol.enums import describe_faults
    from stewart_common.canbus import prepare_realtime

    goal = load_trajectory(args.trajectory) if args.trajectory else None
    target = parse_pose(args.pose) if args.pose else None
    if not 0 <= args.hold < math.inf:
        raise InputError(f"--hold: must be a finite number of seconds >= 0, got {args.hold}")
    rig = rig_options(args)
    geometry = rig.geometry

    run_directory = make_run_directory(args.log, "run") if args.log else None
    writer = LogWriter() if run_directory else None  # the files are written off the SYNC loop's thread
    can_log = (
        OffThreadCanLog(open_can_log(run_directory / "can.log", channel="can0"), writer)
        if run_directory and writer
        else None
    )
    if not args.lockstep and not prepare_realtime():
        print(
            "stewart-host run: note: no real-time scheduling (not permitted); a loaded machine may delay SYNC",
            file=sys.stderr,
        )
    session = RigSession(
        RigTarget(args.can, args.interface, lockstep=args.lockstep),
        listeners=[can_log] if can_log else [],
        clear_faults=args.clear_faults,
        lead=args.lead,
    )
    telemetry = None
    outcome: dict = {
        "pose_desired": None,
        "pose_measured": None,
        "extensions": [],
        "faults": [],
        "correction": None,
        "vision": None,
        "link": None,
    }
    status = StatusLine(sys.stderr)
    failure: StewartError | None = None
    loop = None
    try:
        with session:
            manager = session.manager
            here = forward_kinematics(
                geometry, geometry.leg_length_at_zero + np.array(manager.extensions())
            ).pose
            trajectory = lead_in(here, goal if goal is not None else hold(target, args.hold))
            # closed loop needs every marker in view all the way (host.reach.Reachability)
            viewed = rig.cameras if rig.loop_settings.closed_loop else None
            check_motion(geometry, trajectory, cameras=viewed)
            vision = session.open_vision(
                rig.camera,
                PoseMeter(geometry, rig.cameras),
                rig.rate,
                files=(args.geometry, rig.cameras_path),
                true_cameras=rig.true_cameras,
                true_cameras_path=args.true_cameras,
            )
            if run_directory and writer:
                telemetry = OffThreadTelemetry(
                    TelemetryCsv(run_directory / "telemetry.csv", has_truth=False), writer
                )
            loop = ClosedLoop(
                manager,
                geometry,
                vision,
                telemetry,
                settings=rig.loop_settings,
                status_line=status,
                cameras=viewed,  # every point sent is checked as the plan was
            )
            print(
                f"stewart-host run: moving from {format_pose(here)} ({trajectory.duration:.1f} s)",
                file=sys.stderr,
            )
            if session.stop.received:
                raise StopRequested(
                    f"{session.stop.received} received before the legs were enabled: nothing was moved"
                )
            manager.enable()
            loop.run(trajectory, stop_signals=session.stop)
            manager.disable()
    except StewartError as exc:
        failure = exc
    finally:
        status.finish()
        if telemetry is not None:
            telemetry.close()
        if can_log is not None:
            can_log.stop()
        last = loop.result if loop is not None else None  # kept however the run ended: a stop, a fault
        if last is not None and last.last_desired is not None:
            outcome["pose_desired"] = pose_to_dict(last.last_desired)
        if last is not None and last.last_measured is not None:
            outcome["pose_measured"] = pose_to_dict(last.last_measured)
        if session.linked:
            manager = session.manager
            outcome["extensions"] = [e if np.isfinite(e) else None for e in manager.extensions()]
            outcome["faults"] = [
                f"node {v.node}: {describe_faults(v.faults)}" for v in manager.nodes.values() if v.faults
            ]
            outcome["link"] = {**manager.counters, "longest_stall_s": manager.longest_stall}
            if manager.counters["late_points"]:  # points the legs never got: not silent either
                print(
                    f"stewart-host run: warning: {manager.counters['late_points']} setpoint(s) not sent, "
                    f"already past their time: the host fell more than --lead {manager.lead:g} s behind "
                    f"(longest stall {manager.longest_stall:.3f} s)",
                    file=sys.stderr,
                )
        if failure is not None:
            outcome["faults"].append(str(failure))
        if loop is not None:
            outcome["correction"] = correction_report(loop, last)
            if last is not None:  # measurements that failed are not silent either
                outcome["vision"] = {
                    "measurements": last.measurements,
                    "failures": last.vision_failures,
                    "last_failure": loop.vision.last_failure or None,
                }
            warning = correction_warning(loop, last)
            if warning:
                print(f"stewart-host run: warning: {warning}", file=sys.stderr)
        if run_directory:
            write_summary(run_directory / "summary.json", outcome)
            if telemetry is not None and telemetry.rows:
                if (
                    failure is not None
                ):  # a stop or a fault: exit at once (bounded), not after seconds of plotting
                    print(
                        f"stewart-host run: plots left out to exit at once; draw them with: stewart-host plot "
                        f"{run_directory}",
                        file=sys.stderr,
                    )
                else:
                    plot_run_directory(run_directory)
    if args.json:
        print_json(outcome)
    elif outcome["pose_measured"] is not None:
        print(f"measured  {format_pose(list(outcome['pose_measured'].values()))}")
    if failure is not None:
        raise failure
    return 0
