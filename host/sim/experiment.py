"""The paper's experiment, simulated: the paper's trajectory run open-loop, then closed-loop
with vision feedback, on a rig whose true geometry differs from the one the host plans with;
errors are the TRUE pose (ground truth) minus the desired pose, as Table 1.

The world decides what the host is not told: the true geometry and cameras, and how the
cameras behave (host.sim.world.Truth); the host measures with the cameras it believes.

Both runs start at home with a settling hold (`preroll`, s) that is not counted: the closed
loop uses it to converge on the rig's static error before the trajectory starts, as one
would on a real rig; the open loop holds just the same so both are measured over the same
20 s trajectory.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.geometry import Geometry
from host.kinematics import POSE_AXES
from host.loop.closed_loop import (
    ClosedLoop,
    LoopSettings,
    correction_report,
    correction_warning,
    vision_timeout,
)
from host.loop.correction import CorrectorSettings
from host.loop.session import RigSession, RigTarget
from host.sim.cameras import SimulatedCameras
from host.sim.render import one_opencv_thread
from host.sim.table1 import Table1, table1
from host.sim.world import Truth
from host.telemetry.canlog import open_can_log
from host.telemetry.csvlog import TelemetryCsv
from host.telemetry.plots import plot_error_comparison, plot_pose_tracking
from host.telemetry.summary import write_summary
from host.trajectory import check_motion, concatenate, hold, paper_trajectory
from host.vision.cameras import StereoCameras
from host.vision.meter import PoseMeter

RUNS = (("open_loop", False), ("closed_loop", True))


@dataclass(frozen=True)
class ExperimentSettings:
    """duration: the paper's trajectory (s); preroll: settling hold at home before it (s);
    the corrector's settings and size limits (m, rad; None: from the nominal geometry's
    tolerance); `labels`: what the summary says the run used (world, files); `engine`: what
    runs the nodes' logic (firmware_sim.runtime.ENGINES)."""

    duration: float = 20.0
    preroll: float = 1.0
    corrector: CorrectorSettings = CorrectorSettings()
    max_correction: tuple[float, float] | None = None
    plots: bool = True
    labels: dict = field(default_factory=dict)
    engine: str = "python"


@dataclass
class ExperimentResult:
    table: Table1
    run_directory: Path | None  # None: nothing was written
    wall_time: float  # s, both runs
    simulated_time: float  # s, both runs
    measurements: dict  # run label -> vision measurements taken
    vision_failures: dict
    true_errors: dict  # run label -> (samples, 6) desired - true pose every control period (m, rad)
    ended: str  # how it ended, as summary.json says ("completed": a stop or a fault raises)
    correction: dict | None  # the closed loop's correction at its end (closed_loop.correction_report)
    correction_warning: str  # one line when it ended limited or still converging, else ''


def experiment_trajectory(
    nominal: Geometry, settings: ExperimentSettings, cameras: StereoCameras | None = None
):
    """The settling hold and the paper's trajectory, checked against `nominal`'s limits and,
    when given, the host's `cameras`' views (InputError: too short a duration breaks the legs'
    speed limits)."""
    trajectory = concatenate(hold(np.zeros(6), settings.preroll), paper_trajectory(settings.duration))
    check_motion(nominal, trajectory, cameras=cameras)
    return trajectory


def run_experiment(
    nominal: Geometry,
    truth: Truth,
    cameras: StereoCameras,
    run_directory: Path | None,
    seed: int = 0,
    settings: ExperimentSettings = ExperimentSettings(),
    status_line=None,
) -> ExperimentResult:
    """Both runs on one simulated rig of `truth`, planned with `nominal` and measured with
    the host's `cameras`; telemetry, CAN log, summary and plots in `run_directory`, or
    nothing written when it is None (a study's sample: only the result is wanted). The
    summary is written however the experiment ends: "ended" says how, with what was measured."""
    behaviour = truth.behaviour

    def cameras_of_the_rig(extensions, clock):
        return SimulatedCameras(
            truth.geometry,
            truth.cameras,
            extensions,
            clock,
            seed,
            behaviour,
            truth.leg_growth,
            truth.since_calibration,
        )

    started = time.perf_counter()
    trajectory = experiment_trajectory(nominal, settings, cameras)
    errors, measurements, failures, simulated = {}, {}, {}, 0.0
    correction, warning = None, ""
    table, ended = None, "completed"
    can_log = open_can_log(run_directory / "can.log", channel="vcan0") if run_directory else None
    try:
        try:
            with (
                one_opencv_thread(),
                RigSession(
                    RigTarget(
                        simulated=truth.geometry,
                        seed=seed,
                        leg_growth=truth.leg_growth,
                        engine=settings.engine,
                    ),
                    listeners=[can_log] if can_log else [],
                ) as session,
            ):
                manager = session.manager
                manager.enable()

                def true_pose():
                    return session.simulated_rig.true_pose(manager.clock.now())

                for label, closed in RUNS:
                    vision = session.open_vision(
                        None,
                        PoseMeter(nominal, cameras),
                        behaviour.rate,
                        simulated_cameras=cameras_of_the_rig,
                    )
                    loop_settings = LoopSettings(
                        closed_loop=closed,
                        corrector=settings.corrector,
                        max_correction=settings.max_correction,
                        vision_timeout=vision_timeout(behaviour.rate, behaviour.latency),
                    )
                    with (
                        TelemetryCsv(run_directory / f"{label}.csv", has_truth=True)
                        if run_directory
                        else contextlib.nullcontext()
                    ) as telemetry:
                        if status_line is not None:
                            status_line.stream.write(
                                f"{label.replace('_', ' ')}: {trajectory.duration:.0f} s of the paper's trajectory\n"
                            )
                        loop = ClosedLoop(
                            manager,
                            nominal,
                            vision,
                            telemetry,
                            truth=true_pose,
                            settings=loop_settings,
                            status_line=status_line,
                            cameras=cameras,
                        )
                        try:
                            loop.run(trajectory, record_from=settings.preroll, stop_signals=session.stop)
                        finally:  # what was measured so far, also when the run was stopped
                            result = loop.result
                            if result is not None:
                                errors[label] = np.array(result.true_errors).reshape(-1, 6)
                                measurements[label] = result.measurements
                                failures[label] = result.vision_failures
                                if closed:
                                    correction = correction_report(loop, result)
                                    warning = correction_warning(loop, result)
                    if status_line is not None:
                        status_line.finish()
                    simulated += trajectory.duration
                manager.controlled_stop()
        finally:
            if can_log:
                can_log.stop()
        table = table1(errors["open_loop"], errors["closed_loop"])
        if settings.plots and run_directory:
            plot_pose_tracking(run_directory / "closed_loop.csv", run_directory / "closed_loop_tracking.png")
            plot_error_comparison(
                run_directory / "open_loop.csv",
                run_directory / "closed_loop.csv",
                run_directory / "error_open_vs_closed.png",
                since=settings.preroll,
            )
    except BaseException as exc:  # a stop, a fault: the summary says so and what was measured
        ended = str(exc) or type(exc).__name__
        raise
    finally:
        wall = time.perf_counter() - started
        if run_directory:
            measured = table.to_json() if table is not None else _so_far(errors)
            write_summary(
                run_directory / "summary.json",
                {
                    "ended": ended,
                    **measured,
                    "seed": seed,
                    "wall_time_s": wall,
                    "simulated_time_s": simulated,
                    "preroll_s": settings.preroll,
                    "vision_measurements": measurements,
                    "vision_failures": failures,
                    "correction": correction,
                    "correction_warning": warning,
                    "nominal_geometry": nominal.source,
                    "true_geometry": truth.geometry.source,
                    "true_cameras": truth.cameras.source,
                    "host_cameras": cameras.source,
                    "camera_rate_hz": behaviour.rate,
                    "vision_latency_s": behaviour.latency,
                    "corrector_gain": settings.corrector.gain,
                    **settings.labels,
                },
            )
    return ExperimentResult(
        table, run_directory, wall, simulated, measurements, failures, errors, ended, correction, warning
    )


def _so_far(errors: dict) -> dict:
    """An unfinished experiment's mean absolute errors (m, rad) of each run begun, and samples."""
    return {
        **{label: dict(zip(POSE_AXES, np.abs(e).mean(axis=0))) for label, e in errors.items() if len(e)},
        "samples": {label: len(e) for label, e in errors.items()},
    }
