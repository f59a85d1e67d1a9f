"""The self-calibration chain in simulation, step by step as docs/calibration.md runs it, with
the TRUE pose error after each step (`stewart-calib evaluate`'s figures):

  board views rendered by the world's true cameras (render-board) -> stereo -> register --sim
  -> collect --sim -> bundle -> the closed loop (stewart-host sim) with the board-calibrated
  files and with the self-calibrated ones.

Without the board step (`board=False`) the chain starts `collect` and `bundle` from the true
cameras with a good board calibration's errors (host.sim.rig.perturbed_cameras: principal
point 0.5 px, 0.2 mrad, focal 0.1 %, baseline 0.1 mm). The truth (the world's rig for the
seed) is written to true.yaml for the simulated rig's `--sim`/`--true-geometry` only; every
host-side step plans with the nominal geometry. Used by benchmarks/bench_selfcal.py and the
tests. Lengths m, angles rad, times s.
"""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from calibration.cli import main as calib
from calibration.evaluate import TrueErrors, model_errors, trajectory_poses
from host.geometry import load_geometry, save_geometry
from host.packaged import paper_rig
from host.vision.cameras import load_cameras, save_cameras
from stewart_common.errors import JobError

Log = Callable[[str], None]


@dataclass(frozen=True)
class ChainSettings:
    """board: the board step (render-board, stereo, register) or, False, starting cameras with
    seeded board-calibration errors; views: board views; poses: collected poses; settle and
    measure: collect's holds at each pose (s); duration: the paper's trajectory (s)."""

    board: bool = True
    views: int = 20
    poses: int = 40
    settle: float = 1.0
    measure: float = 0.5
    duration: float = 20.0


@dataclass
class ChainResult:
    """TRUE errors per step (`models`: stereo, register or start, bundle; `closed_loop`: the
    host's starting files, the fitted ones), bundle's JSON summary and the files written."""

    models: dict[str, TrueErrors] = field(default_factory=dict)
    closed_loop: dict[str, TrueErrors] = field(default_factory=dict)
    bundle: dict = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)


def step(argv: list[str], log: Log, program=calib) -> str:
    """Run one command line of stewart-calib (or `program`) in this process; its stdout.
    JobError naming the step (with its last error line) when it fails."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = program(argv)
    if status != 0:
        lines = err.getvalue().strip().splitlines()
        raise JobError(f"{argv[0]} failed: {lines[-1] if lines else '(no message)'}")
    log(f"{argv[0]}: done")
    return out.getvalue()


def closed_loop(
    world_name: str,
    true_geometry: Path,
    cameras: Path,
    geometry: Path,
    folder: Path,
    seed: int,
    duration: float,
    log: Log,
) -> TrueErrors:
    """`stewart-host sim` on the world with the host's (cameras, geometry) and the rig
    `true_geometry`, run into `folder`; the closed loop's TRUE errors."""
    from calibration.commands.evaluate import run_directory_errors
    from host.cli import main as host

    step(
        [
            "sim",
            "--world",
            world_name,
            "--true-geometry",
            str(true_geometry),
            "--cameras",
            str(cameras),
            "--geometry",
            str(geometry),
            "--seed",
            str(seed),
            "--duration",
            f"{duration!r}",
            "--no-plots",
            "--out",
            str(folder),
        ],
        log,
        program=host,
    )
    return run_directory_errors(load_geometry(true_geometry), folder, "zero-pose")


def collect_and_bundle(
    true_geometry: Path,
    true_cameras: Path,
    nominal: Path,
    cameras: Path,
    folder: Path,
    seed: int,
    settings: ChainSettings,
    log: Log,
) -> tuple[dict, Path, Path]:
    """`collect --sim` on the rig (true_geometry, true_cameras) planned with `nominal` and
    measured with `cameras`, then `bundle`, in `folder` (D.csv, fitted.yaml,
    fitted-cameras.yaml): (bundle's JSON summary, the fitted geometry, the fitted cameras)."""
    data, fitted, fitted_cameras = folder / "D.csv", folder / "fitted.yaml", folder / "fitted-cameras.yaml"
    step(
        [
            "collect",
            "--sim",
            "--true-geometry",
            str(true_geometry),
            "--true-cameras",
            str(true_cameras),
            "--geometry",
            str(nominal),
            "--cameras",
            str(cameras),
            "--design",
            "bundle",
            "--poses",
            str(settings.poses),
            "--seed",
            str(seed),
            "--settle",
            f"{settings.settle!r}",
            "--measure",
            f"{settings.measure!r}",
            "--out",
            str(data),
        ],
        log,
    )
    summary = json.loads(
        step(
            [
                "bundle",
                "--nominal",
                str(nominal),
                "--cameras",
                str(cameras),
                "--data",
                str(data),
                "--out",
                str(fitted),
                "--out-cameras",
                str(fitted_cameras),
                "--seed",
                str(seed),
                "--json",
            ],
            log,
        )
    )
    log(
        f"bundle: {summary['rms_px_before']:.4f} px -> {summary['rms_px_after']:.4f} px, "
        f"held out {summary['rms_holdout_px_after']:.4f} px, {summary['seconds']:.0f} s"
    )
    return summary, fitted, fitted_cameras


def run_chain(
    world_name: str,
    seed: int,
    folder: Path,
    settings: ChainSettings = ChainSettings(),
    log: Log = lambda message: None,
) -> ChainResult:
    """The chain on world `world_name`'s rig for `seed` (its manufacturing errors; the seed of
    the board views, the starting cameras' errors, the pose plan and the noise), in `folder`."""
    from calibration.presets import SESSIONS, board_steps
    from host.sim.rig import perturbed_cameras
    from host.sim.world import load_world, truth_of

    world = load_world(world_name)
    folder = Path(folder)
    nominal_path = paper_rig()
    truth = truth_of(world, load_geometry(nominal_path), seed)
    true_path = folder / "true.yaml"
    save_geometry(truth.geometry, true_path)
    poses = trajectory_poses(settings.duration)
    result = ChainResult(files={"true_geometry": true_path})

    def evaluate(label: str, geometry_path: Path, cameras_path: Path, registered: bool = True) -> None:
        errors = model_errors(
            load_geometry(geometry_path),
            load_cameras(cameras_path),
            truth.geometry,
            truth.cameras,
            poses,
            registered=registered,
        )
        result.models[label] = errors
        log(f"{label}: {describe(errors)}")

    if settings.board:
        for argv in board_steps(
            world, SESSIONS[world_name], true_path, nominal_path, folder, seed, settings.views
        ):
            step(argv, log)
            if argv[0] == "stereo":
                evaluate("stereo", nominal_path, folder / "stereo.yaml", registered=False)
        start = folder / "registered.yaml"
        evaluate("register", nominal_path, start)
    else:
        start = folder / "start-cameras.yaml"
        save_cameras(perturbed_cameras(truth.cameras, seed), start)
        evaluate("start", nominal_path, start)
    result.bundle, fitted, fitted_cameras = collect_and_bundle(
        true_path, world.true_cameras, nominal_path, start, folder, seed, settings, log
    )
    data = folder / "D.csv"
    evaluate("bundle", fitted, fitted_cameras)
    for label, cameras, geometry in (("start", start, nominal_path), ("bundle", fitted_cameras, fitted)):
        errors = closed_loop(
            world_name, true_path, cameras, geometry, folder / f"runs-{label}", seed, settings.duration, log
        )
        result.closed_loop[label] = errors
        log(f"closed loop with the {label} files: {describe(errors)}")
    result.files.update(cameras=start, fitted_geometry=fitted, fitted_cameras=fitted_cameras, data=data)
    return result


def describe(errors: TrueErrors) -> str:
    """'worst axis absolute .. mm, .. mrad; relative .. mm, .. mrad' (the worst translation and angle)."""

    def worst(values) -> str:
        return f"{max(values[:3]) * 1e3:.3f} mm, {max(values[3:]) * 1e3:.3f} mrad"

    absolute = "-" if errors.absolute is None else worst(errors.absolute)
    return f"worst axis absolute {absolute}; relative {worst(errors.relative)}"
