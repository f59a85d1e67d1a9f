"""`stewart-host serve`: bring the rig up, hold the platform in closed loop and run the
commands local clients send (host.client, `stewart-host move/where/stop/limits/enable`, the
dashboard) until told to stop (docs/serve.md)."""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from host.cliutil import corrector_settings, max_correction
from host.commands.run import add_rig_options, check_lead
from stewart_common.cli import seed
from stewart_common.errors import InputError, StewartError

if TYPE_CHECKING:  # imported when serve runs: --help stays light
    from host.geometry import Geometry
    from host.loop.closed_loop import LoopSettings
    from host.loop.session import RigTarget
    from host.vision.cameras import StereoCameras
    from host.vision.sources import CameraSpec

NAME = "serve"
DEFAULT_WORLD = "lab"
#: Seconds the web process may take to finish its answers when serve ends.
WEB_EXIT_TIMEOUT = 3.0


def register(sub) -> None:
    parser = sub.add_parser(
        NAME,
        help="hold the platform and take commands from local clients; a dashboard in the browser",
        description="Bring the six link nodes up and hold the platform where it is, in closed loop, then run the "
        "moves local clients ask for one after another, each planned from the pose the platform comes to rest at, "
        "smooth, and checked against the workspace, the cameras' views and the leg limits before anything moves. "
        "Every protection of `run` stays: a fault, a lost node or camera stops the legs in a controlled way and "
        "the server reports why (stewart-host where); nothing moves again before `stewart-host enable` and a new "
        "move. A client that goes away moves or stops nothing. Prints the dashboard's address on stderr; the "
        "server file (port and token, mode 0600) tells clients where it is. Ends on `stewart-host stop` or "
        "SIGINT/SIGTERM. Example: stewart-host serve --sim",
    )
    add_rig_options(parser, required=False)
    parser.add_argument(
        "--sim",
        action="store_true",
        help="the whole rig simulated in this process (as `stewart-host sim`), in real time",
    )
    parser.add_argument(
        "--world",
        default=DEFAULT_WORLD,
        metavar="W",
        help=f"with --sim: the simulated world, a preset or file (default {DEFAULT_WORLD}; docs/world.md)",
    )
    parser.add_argument(
        "--seed", type=seed, default=0, help="with --sim: seed of the rig's errors and the noise (default 0)"
    )
    parser.add_argument(
        "--frames",
        metavar="F",
        help="frames file (pivot, work, tool; docs/serve.md): poses in frame 'work' are in these",
    )
    parser.add_argument("--port", type=int, default=0, help="the port on 127.0.0.1 (default: any free one)")
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    from host.frames import load_frames
    from host.loop.closed_loop import ClosedLoop
    from host.loop.session import RigSession
    from host.reach import Reachability
    from host.serve.channel import Channel
    from host.serve.controller import Controller
    from host.serve.pictures import SCALE as PICTURE_SCALE
    from host.serve.pictures import FrameTap, MeasurementTap
    from host.serve.serverfile import (
        claim,
        new_token,
        remove_server_file,
        server_file,
        write_server_file,
    )
    from host.serve.web import WebSettings, web_main
    from host.telemetry.offthread import LogWriter, OffThreadCanLog, OffThreadTelemetry
    from host.telemetry.rotation import RotatingCanLog, RotatingTelemetry
    from host.telemetry.rundir import make_run_directory
    from host.telemetry.summary import write_summary
    from host.vision.feed import ProcessVision
    from host.vision.meter import PoseMeter
    from stewart_common.canbus import ordinary_scheduling, prepare_realtime

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port: expected 0..65535, got {args.port}")
    check_lead(args.lead)  # before the nodes are brought up: a lead out of range trips them all
    if args.frames:
        load_frames(args.frames)  # a bad file is found before anything starts
    rig = _simulated_rig(args) if args.sim else _real_rig(args)
    path = server_file()
    lock = claim(path)
    token = new_token()
    run_directory = make_run_directory(args.log, "serve") if args.log else None
    writer = can_log = telemetry = None
    if run_directory is not None:  # the files are written off the SYNC loop's thread
        writer = LogWriter()
        can_log = OffThreadCanLog(RotatingCanLog(run_directory, channel="can0"), writer)
        telemetry = OffThreadTelemetry(RotatingTelemetry(run_directory, has_truth=args.sim), writer)
    if not (args.sim or args.lockstep) and not prepare_realtime():
        print(
            "stewart-host serve: note: no real-time scheduling (not permitted); a loaded machine may delay SYNC",
            file=sys.stderr,
        )

    channel = Channel()
    web = multiprocessing.get_context("spawn").Process(
        target=web_main,
        name="stewart-host-web",
        daemon=True,
        args=(channel, WebSettings(args.port, token, rig.geometry_path, rig.cameras_path, args.frames)),
    )

    def listening(port: int) -> None:
        write_server_file(path, port, token)
        print(
            f"stewart-host serve: dashboard http://127.0.0.1:{port}/#token={token} (server file {path})",
            file=sys.stderr,
            flush=True,
        )

    session = RigSession(
        rig.target, listeners=[can_log] if can_log else [], clear_faults=args.clear_faults, lead=args.lead
    )
    outcome: dict = {"ended": None, "faults": []}
    failure: StewartError | None = None
    try:
        with ordinary_scheduling():
            web.start()
        with session:
            frames_tap = FrameTap(None)
            meter = PoseMeter(rig.geometry, rig.cameras)
            simulated_cameras = rig.simulated_cameras
            if simulated_cameras is not None:  # --sim

                def tapped_cameras(extensions, clock):
                    frames_tap.source = simulated_cameras(extensions, clock)
                    return frames_tap

                feed = session.open_vision(None, meter, rig.rate, simulated_cameras=tapped_cameras)
            else:
                feed = session.open_vision(
                    rig.camera,
                    meter,
                    rig.rate,
                    files=(rig.geometry_path, rig.cameras_path),
                    true_cameras=rig.true_cameras,
                    true_cameras_path=args.true_cameras,
                    picture_scale=PICTURE_SCALE,
                )
            loop = ClosedLoop(
                session.manager,
                rig.geometry,
                MeasurementTap(feed),
                telemetry,
                truth=_truth(session) if args.sim else None,
                settings=rig.loop_settings,
                cameras=rig.cameras,
            )
            pictures = frames_tap if args.sim else (feed if isinstance(feed, ProcessVision) else None)
            controller = Controller(
                loop,
                channel,
                Reachability(rig.geometry, cameras=rig.cameras),
                pace=session.lockstep,
                frames=pictures,
                on_listening=listening,
                web_alive=web.is_alive,
            )
            outcome["ended"] = controller.run(session.stop)
            print(f"stewart-host serve: {outcome['ended']}", file=sys.stderr)
            if session.manager.legs_may_move:
                session.manager.disable()
    except StewartError as exc:
        failure = exc
    finally:
        remove_server_file(path)
        lock.close()  # the next server may start from here on
        if web.is_alive():
            channel.publish("exit", True)  # the web process sends the answers in flight, then ends
            web.join(WEB_EXIT_TIMEOUT)
        if web.is_alive():
            web.terminate()
            web.join(5)
        channel.abandon()
        if telemetry is not None:
            telemetry.close()
        if can_log is not None:
            can_log.stop()
        if failure is not None:
            outcome["faults"].append(str(failure))
        if writer is not None and writer.failure:
            outcome["faults"].append(writer.failure)
        if run_directory:
            write_summary(run_directory / "summary.json", outcome)
    if failure is not None:
        raise failure
    return 0


def _truth(session):
    """The simulated rig's true pose now (home convention, m and rad): the true_* columns of
    the telemetry and of the data recorder."""
    clock = session.manager.clock
    return lambda: session.rig.true_pose(clock.now())


@dataclass
class Rig:
    """What serve drives: the session's target, the geometry and cameras the host plans and
    measures with (and their files, for the web process), the loop's settings, the camera
    (or, simulated, a maker of the simulated rig's cameras) and its rate (Hz)."""

    target: RigTarget
    geometry: Geometry
    cameras: StereoCameras
    geometry_path: str
    cameras_path: str
    loop_settings: LoopSettings
    rate: float
    camera: CameraSpec | None = None
    true_cameras: StereoCameras | None = None
    simulated_cameras: Callable | None = None


def _real_rig(args) -> Rig:
    from host.commands.run import rig_options
    from host.loop.session import RigTarget

    missing = [option for option in ("geometry", "camera") if getattr(args, option) is None]
    if missing:
        raise InputError(f"--{missing[0]}: required (or --sim for the simulated rig)")
    rig = rig_options(args)
    return Rig(
        RigTarget(args.can, args.interface, lockstep=args.lockstep),
        rig.geometry,
        rig.cameras,
        args.geometry,
        rig.cameras_path,
        rig.loop_settings,
        rig.rate,
        rig.camera,
        rig.true_cameras,
    )


def _simulated_rig(args) -> Rig:
    """The embedded simulated rig of `stewart-host sim`: six firmware_sim nodes, a rig with
    the world's errors and its simulated cameras; the host plans with --geometry (default
    the paper's rig) and measures with the world's host cameras (or --cameras)."""
    from host.geometry import load_geometry
    from host.loop.closed_loop import LoopSettings, vision_timeout
    from host.loop.session import RigTarget
    from host.packaged import paper_rig
    from host.sim.cameras import SimulatedCameras
    from host.sim.world import load_world, truth_of
    from host.vision.cameras import load_cameras

    if args.camera or args.can or args.interface:
        raise InputError(
            "--sim: the simulated rig has its own bus and cameras (no --can, --interface, --camera)"
        )
    world = load_world(args.world)
    geometry_path = str(args.geometry or paper_rig())
    cameras_path = str(args.cameras or world.host_cameras)
    geometry = load_geometry(geometry_path)
    truth = truth_of(world, geometry, args.seed)
    behaviour = truth.behaviour

    def cameras_of_the_rig(extensions, clock):
        return SimulatedCameras(
            truth.geometry,
            truth.cameras,
            extensions,
            clock,
            args.seed,
            behaviour,
            truth.leg_growth,
            truth.since_calibration,
        )

    settings = LoopSettings(
        closed_loop=not args.open_loop,
        corrector=corrector_settings(args.gain),
        max_correction=max_correction(args.max_correction),
        vision_timeout=vision_timeout(behaviour.rate, behaviour.latency),
    )
    return Rig(
        RigTarget(simulated=truth.geometry, seed=args.seed, leg_growth=truth.leg_growth),
        geometry,
        load_cameras(cameras_path),
        geometry_path,
        cameras_path,
        settings,
        behaviour.rate,
        simulated_cameras=cameras_of_the_rig,
    )
