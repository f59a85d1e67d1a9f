"""One sample of a study: the pure function (setup, k) -> one result row. Sample k's seed is
numpy's SeedSequence(master).spawn(n)[k], made directly, so the sample is the same whatever
the executor, the number of workers or the order; from it, the values of the varied
parameters and the simulation's seed (the rig's manufacturing errors, the cameras' errors,
the noise). The rig it describes, optionally commissioned by the calibration chain, runs the
paper's experiment (host.sim.experiment: open loop, then closed loop) in this process, no
child process, and writes no file but the chain's own in a temporary folder.

Errors are mean absolute TRUE errors per axis (m, rad), as Table 1: in the truth's own
coordinates where the host is given the truth's files with errors (commissioning `none`),
in the zero-pose convention of calibration.baseframe where the chain made the host's files
(`board`, `board+bundle`: they are in that frame, docs/calibration.md).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from host.geometry import Geometry, load_geometry
from host.kinematics import POSE_AXES
from host.loop.closed_loop import StopRequested
from host.sim.experiment import ExperimentResult, ExperimentSettings, experiment_trajectory, run_experiment
from host.sim.rig import perturbed_cameras, perturbed_geometry
from host.sim.world import Truth, World, load_world, truth_of
from host.vision.cameras import StereoCameras, load_cameras
from stewart_common.errors import InputError, JobError
from stewart_study.spec import BEHAVIOUR, CAMERA_ERRORS, StudySpec, relative_to_spec

#: The metrics of a row, after the sample, seed and varied parameters (SI units).
METRICS = (
    *(f"open_{axis}" for axis in POSE_AXES),
    *(f"closed_{axis}" for axis in POSE_AXES),
    "open_3d",
    "closed_3d",
    "limited_translation_s",
    "limited_rotation_s",
    "frame",
    "measurements",
    "failed",
    "run_time_s",
)


@dataclass(frozen=True)
class StudySetup:
    """What every sample of a study shares, read once by the program that runs it and sent to
    the workers with each sample, so that a sample reads no file: the spec, its world, the
    nominal geometry the host plans with, the true cameras, the host's cameras file of the
    world and the marker layouts (file name as written in the spec -> its geometry)."""

    spec: StudySpec
    world: World
    nominal: Geometry
    true_geometry: Geometry | None
    true_cameras: StereoCameras
    host_cameras: StereoCameras
    layouts: dict[str, Geometry]

    def columns(self) -> tuple[str, ...]:
        """The header of results.csv."""
        return ("sample", "seed", *self.spec.varied, *METRICS)


def load_setup(spec: StudySpec) -> StudySetup:
    """The files a study names, read (InputError naming a bad one), and its trajectory checked
    against the nominal geometry's limits (InputError naming the spec's duration)."""
    from host.packaged import paper_rig

    world = load_world(spec.world)
    nominal = load_geometry(paper_rig())
    try:
        experiment_trajectory(nominal, ExperimentSettings(duration=spec.duration))
    except InputError as exc:
        raise InputError(f"{spec.source}: duration {spec.duration:g}: {exc}") from None
    layouts = {}
    if "marker_layout" in spec.parameters:
        for name in spec.parameters["marker_layout"].values:
            layouts[name] = load_geometry(relative_to_spec(name, Path(spec.source)))
    return StudySetup(
        spec,
        world,
        nominal,
        load_geometry(world.true_geometry) if world.true_geometry is not None else None,
        load_cameras(world.true_cameras),
        load_cameras(world.host_cameras),
        layouts,
    )


def sample_seed(master: int, k: int) -> np.random.SeedSequence:
    """Sample k's SeedSequence: SeedSequence(master).spawn(n)[k] for any n > k."""
    return np.random.SeedSequence(master, spawn_key=(k,))


def draw(setup: StudySetup, k: int) -> tuple[dict, int]:
    """Sample k's parameter values (every parameter of the spec, fixed ones too) and its
    simulation seed (a whole number, as `stewart-host sim --seed` takes)."""
    values_sequence, simulation_sequence = sample_seed(setup.spec.seed, k).spawn(2)
    rng = np.random.default_rng(values_sequence)
    values = {name: dist.draw(rng) for name, dist in setup.spec.parameters.items()}
    return values, int(simulation_sequence.generate_state(1)[0])


def rig_of(setup: StudySetup, values: dict, seed: int) -> tuple[Geometry, Truth, StereoCameras]:
    """(the nominal geometry the host plans with, the truth, the host's cameras) of a sample:
    the marker layout on both geometries; the joints and leg zeros off within their
    tolerances (where neither is given, the world's true geometry); the cameras behaving as
    the values say; the host's cameras the true ones with a board calibration's errors
    within the camera-error bounds given (0 for those not given), else the world's file."""
    nominal = setup.nominal
    layout = setup.layouts.get(values.get("marker_layout", ""))
    if layout is not None:
        nominal = nominal.with_changes(markers=layout.markers, marker_radius=layout.marker_radius)
    true_geometry = setup.true_geometry
    if "joint_tolerance" in values or "leg_zero_tolerance" in values:
        error = setup.world.manufacturing_error
        true_geometry = perturbed_geometry(
            nominal, seed, values.get("joint_tolerance", error), values.get("leg_zero_tolerance", error)
        )
    elif true_geometry is not None and layout is not None:
        true_geometry = true_geometry.with_changes(markers=layout.markers, marker_radius=layout.marker_radius)
    truth = truth_of(setup.world, nominal, seed, true_geometry, setup.true_cameras)
    behaviour = replace(truth.behaviour, **{name: values[name] for name in BEHAVIOUR if name in values})
    cameras = setup.host_cameras
    if any(name in values for name in CAMERA_ERRORS):
        bounds = {name: values.get(name, 0.0) for name in CAMERA_ERRORS}
        cameras = perturbed_cameras(
            setup.true_cameras,
            seed,
            principal=bounds["principal_point"],
            rotation=bounds["camera_rotation"],
            focal=bounds["focal"],
            baseline=bounds["baseline"],
        )
    return nominal, replace(truth, behaviour=behaviour), cameras


def run_sample(setup: StudySetup, k: int) -> dict:
    """Sample k of the study: one row, column -> value (results.csv's columns). A rig that
    faults (the loop's JobError: vision lost, a leg's protection) is a result too: its row
    says why in `failed`, its errors NaN."""
    started = time.perf_counter()
    values, seed = draw(setup, k)
    nominal, truth, cameras = rig_of(setup, values, seed)
    commissioning = values.get("commissioning", "none")
    settings = ExperimentSettings(duration=setup.spec.duration, plots=False)
    errors, frame, failed = {}, "truth", ""
    result: ExperimentResult | None = None
    try:
        if commissioning == "none":
            result = run_experiment(nominal, truth, cameras, None, seed, settings)
            errors = {
                "open": (result.table.open_errors, result.table.open_translation_3d),
                "closed": (result.table.closed_errors, result.table.closed_translation_3d),
            }
        else:
            errors, result = commissioned_errors(setup, nominal, truth, commissioning, seed, settings)
            frame = "zero-pose"
    except StopRequested:
        raise
    except JobError as exc:
        failed = str(exc) or type(exc).__name__
    row = {"sample": k, "seed": seed, **{name: values[name] for name in setup.spec.varied}}
    for run in ("open", "closed"):
        axes, norm = errors.get(run, (np.full(6, np.nan), np.nan))
        row.update({f"{run}_{axis}": float(value) for axis, value in zip(POSE_AXES, axes)})
        row[f"{run}_3d"] = float(norm)
    limited = result.correction["limited_s"] if result is not None and result.correction else {}
    row.update(
        limited_translation_s=float(limited.get("translation", np.nan)),
        limited_rotation_s=float(limited.get("rotation", np.nan)),
        frame=frame,
        measurements=result.measurements["closed_loop"] if result is not None else 0,
        failed=failed,
    )
    row["run_time_s"] = time.perf_counter() - started
    return row


def commissioned_errors(
    setup: StudySetup,
    nominal: Geometry,
    truth: Truth,
    commissioning: str,
    seed: int,
    settings: ExperimentSettings,
) -> tuple[dict, ExperimentResult]:
    """The rig commissioned as the chain does (docs/calibration.md: the board step, then
    collect and bundle for `board+bundle`), in a temporary folder, then the experiment with the
    files it made: ({"open"|"closed": (errors (6,), mean 3D error)} in the zero-pose
    convention, the experiment's result)."""
    from calibration.commands.evaluate import run_directory_errors
    from calibration.presets import SESSIONS, board_steps
    from calibration.selfcal import ChainSettings, collect_and_bundle, step
    from host.geometry import save_geometry
    from host.vision.cameras import save_cameras

    given = setup.spec.calibration
    chain = ChainSettings(
        views=int(given["views"]),
        poses=int(given["poses"]),
        settle=given["settle"],
        measure=given["measure"],
        duration=setup.spec.duration,
    )
    quiet = lambda message: None  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="stewart-study-") as name:
        folder = Path(name)
        true_path, true_cameras, nominal_path = (folder / f for f in ("true.yaml", "tc.yaml", "nominal.yaml"))
        save_geometry(truth.geometry, true_path)
        save_cameras(truth.cameras, true_cameras)
        save_geometry(nominal, nominal_path)
        world = replace(setup.world, cameras=truth.behaviour, true_cameras=true_cameras)
        session = SESSIONS.get(setup.spec.world, SESSIONS["lab"])
        for argv in board_steps(world, session, true_path, nominal_path, folder, seed, chain.views):
            step(argv, quiet)
        cameras_path, geometry_path = folder / "registered.yaml", nominal_path
        if commissioning == "board+bundle":
            _, geometry_path, cameras_path = collect_and_bundle(
                true_path, true_cameras, nominal_path, cameras_path, folder, seed, chain, quiet
            )
        run = folder / "run"
        run.mkdir()
        result = run_experiment(
            load_geometry(geometry_path), truth, load_cameras(cameras_path), run, seed, settings
        )
        errors = {}
        for label, key in (("open_loop", "open"), ("closed_loop", "closed")):
            found = run_directory_errors(truth.geometry, run, "zero-pose", label)
            errors[key] = (found.absolute, found.translation_3d)
    return errors, result
