"""`python -m calibration.presets [lab|paper ...]`: make a preset world's board-calibrated
cameras file, the cameras the host is given in that world, with the project's own tools.

For each world: render board views as its TRUE cameras see them (`stewart-calib
render-board`: a board whose printed squares are off by the ruler's error, the world's blur and
noise), calibrate the pair (`stewart-calib stereo`), place it in the base frame by driving the
simulated rig (`stewart-calib register --sim`, on the world's true geometry for seed 0), and
write the result as the world's host cameras file (host/data/worlds/, committed). The
registration plans its poses with the true geometry, as after `stewart-calib bundle`, so the
file carries the errors of the board calibration and the registration's vision, not the rig's
open-loop error. Deterministic for the settings below.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from calibration.cli import main as calib
from host.geometry import load_geometry, save_geometry
from host.packaged import paper_rig
from host.sim.world import load_world, truth_of
from host.vision.cameras import load_cameras, save_cameras
from stewart_common.errors import JobError


@dataclass(frozen=True)
class BoardSession:
    """How a world's cameras were calibrated: the board (inner corners, square as measured, m),
    how far the printed square is off (relative), the views and the seed."""

    board: str
    square: float
    ruler_error: float
    views: int
    seed: int = 0


#: The lab: a 9x6 chessboard of 100 mm squares on aluminium composite, measured with a steel
#: ruler (0.1 %), 20 views. The paper's time: a 9x6 board of 80 mm squares printed on paper
#: (the printer's scale, 0.3 %), 12 views.
SESSIONS = {
    "lab": BoardSession("9x6", 0.100, 1e-3, 20),
    "paper": BoardSession("9x6", 0.080, 3e-3, 12),
}


def board_steps(
    world, session, true_geometry: Path, planning: Path, folder: Path, seed: int, views: int
) -> list[list[str]]:
    """The board calibration of `world`'s true cameras as command lines: render-board (the
    board of `session`, a BoardSession), stereo (-> folder/stereo.yaml),
    register --sim on the rig `true_geometry` planned with `planning` (-> folder/registered.yaml)."""
    return [
        [
            "render-board",
            "--cameras",
            str(world.true_cameras),
            "--board",
            session.board,
            "--square",
            f"{session.square!r}",
            "--printed-square",
            f"{session.square * (1 + session.ruler_error)!r}",
            "--views",
            str(views),
            "--blur",
            f"{world.cameras.blur!r}",
            "--noise",
            f"{world.cameras.noise!r}",
            "--seed",
            str(seed),
            "--out",
            str(folder / "views"),
        ],
        [
            "stereo",
            "--left",
            str(folder / "views" / "left_*.png"),
            "--right",
            str(folder / "views" / "right_*.png"),
            "--board",
            session.board,
            "--square",
            f"{session.square!r}",
            # The committed worlds' cameras were calibrated holding each camera's own intrinsics
            # (the worse calibration: their errors go into the baseline); every world figure in
            # the docs is of those cameras, so they are made so again.
            "--no-refine",
            "--out",
            str(folder / "stereo.yaml"),
        ],
        [
            "register",
            "--cameras",
            str(folder / "stereo.yaml"),
            "--geometry",
            str(planning),
            "--sim",
            "--true-geometry",
            str(true_geometry),
            "--true-cameras",
            str(world.true_cameras),
            "--out",
            str(folder / "registered.yaml"),
        ],
    ]


def make_board_cameras(name: str, log=print) -> Path:
    """Calibrate world `name`'s true cameras as the host would; writes and returns its host
    cameras file."""
    world = load_world(name)
    session = SESSIONS[name]
    truth = truth_of(world, load_geometry(paper_rig()), seed=0)
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(temporary)
        true_path = folder / "true-geometry.yaml"
        save_geometry(truth.geometry, true_path)
        steps = board_steps(world, session, true_path, true_path, folder, session.seed, session.views)
        for step in steps:
            log(f"stewart-calib {step[0]} ...")
            if calib(step) != 0:
                raise JobError(f"{name}: stewart-calib {step[0]} failed")
        registered = load_cameras(folder / "registered.yaml")
    out = world.host_cameras
    save_cameras(
        registered,
        out,
        header=(
            f"# The {name} world's host cameras (docs/world.md): what a board calibration of {world.true_cameras.name}\n"
            f"# leaves. Made by `python -m calibration.presets {name}`: {session.views} rendered views of a "
            f"{session.board} board, squares {session.square * 1e3:g} mm as measured,\n"
            f"# {session.ruler_error * 100:g} % larger as printed; stewart-calib stereo; stewart-calib register --sim "
            "on the world's true geometry (seed 0).\n"
        ),
    )
    log(f"wrote {out}")
    return out


def main(argv: list[str] | None = None) -> int:
    names = list(sys.argv[1:] if argv is None else argv) or list(SESSIONS)
    unknown = [name for name in names if name not in SESSIONS]
    if unknown:
        print(
            f"python -m calibration.presets: unknown world {unknown[0]!r} (worlds: {', '.join(SESSIONS)})",
            file=sys.stderr,
        )
        return 2
    for name in names:
        make_board_cameras(name)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
