"""How large the vision correction may be: what a rig within its tolerance can need at the pose
commanded (the default), or what the user set (`--max-correction`).

The geometry file's `tolerance` t (m) says that every joint coordinate and leg zero of the rig
is within ±t of the file's. To first order such errors move the platform, at fixed extensions,
by the twist dq = J⁻¹ δl (J the twist Jacobian, rows (u_i, q_i × u_i), host.kinematics), where
leg i's length error is δl_i = δl0_i + u_i·δb_i - (Rᵀu_i)·δp_i (leg zero l0_i, base joint b_i,
platform joint p_i, u_i the leg's unit vector). Leg i's error depends on its own 7 parameters
only, so over the tolerance box δl_i fills [-t h_i, +t h_i], h_i = 1 + |u_i|₁ + |Rᵀu_i|₁,
independently of the other legs: the box of leg errors is exact. The norms of dq's translation
and rotation parts are convex in δl, so their largest values over that box are at its 64
corners: `largest_correction` is exact to first order, at the pose. The need grows towards the
workspace's singular edges (the paper's rig, ±2 mm: 21 mm / 27 mrad at home, 23 mm / 29 mrad
at most over the paper trajectory, 333 mm / 852 mrad near the legs' limits: python -m
benchmarks correction), so one figure for the whole workspace would not limit anything where
it matters: the limit is taken at the pose commanded, MARGIN times the need there.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from host.geometry import Geometry
from host.kinematics import leg_directions, rotations

#: m: the tolerance of a geometry file that states none (ordinary machining and assembly; the
#: simulated rigs' manufacturing errors, host.sim.rig, are within it).
DEFAULT_TOLERANCE = 0.002
#: The limit is this many times the need: the bound covers the geometry's errors only, and the
#: loop also corrects the cameras' registration and the legs' growth (tenths of a millimetre),
#: and the limit is recomputed only every RECOMPUTE_STEP of motion (~1 % change of the need).
MARGIN = 1.5
#: m or rad: the pose may move this far on every axis before the limit is computed again.
RECOMPUTE_STEP = 0.005
#: The 64 corners of the box of leg-length errors, in units of its half-widths.
_CORNERS = np.array(list(itertools.product((-1.0, 1.0), repeat=6)))


def largest_correction(geometry: Geometry, poses) -> np.ndarray:
    """(N, 6) poses -> (N, 2): the largest |translation| (m) and |rotation vector| (rad) of the
    correction a rig needs at each pose per metre of tolerance (every joint coordinate and leg
    zero within ±1 m, to first order; see the module's docstring)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    moved, units = leg_directions(geometry, poses)
    jacobians = np.concatenate((units, np.cross(moved, units)), axis=2)
    in_platform = np.einsum("nji,nkj->nki", rotations(poses[:, 3:]), units)  # Rᵀu_i
    spans = 1.0 + np.abs(units).sum(axis=2) + np.abs(in_platform).sum(axis=2)  # (N, 6)
    twists = np.einsum("nij,nsj->nsi", np.linalg.inv(jacobians), _CORNERS[None] * spans[:, None, :])
    return np.stack(
        (
            np.linalg.norm(twists[..., :3], axis=2).max(axis=1),
            np.linalg.norm(twists[..., 3:], axis=2).max(axis=1),
        ),
        axis=1,
    )


class CorrectionLimits(Protocol):
    """What bounds the correction's size: FixedLimits or ToleranceLimits."""

    def at(self, pose) -> tuple[float, float]:
        """(translation m, rotation rad) the correction may reach at this desired pose."""
        ...

    def describe(self) -> str:
        """Where the limits come from, for a person."""
        ...

    def to_dict(self) -> dict:
        """The limits (SI) and where they come from, for JSON."""
        ...


@dataclass(frozen=True)
class FixedLimits:
    """Limits the user set (`--max-correction M,RAD`): translation m, rotation rad, at every pose."""

    translation: float
    rotation: float

    def at(self, pose) -> tuple[float, float]:
        return self.translation, self.rotation

    def describe(self) -> str:
        return f"--max-correction {self.translation * 1e3:.3g} mm / {self.rotation * 1e3:.3g} mrad"

    def to_dict(self) -> dict:
        return {"translation": self.translation, "rotation": self.rotation, "from": "--max-correction"}


#: No limit: the corrector on its own, as the pure tests use it.
UNLIMITED = FixedLimits(math.inf, math.inf)


class ToleranceLimits:
    """The default limits: MARGIN times `largest_correction` at the pose, for the geometry's
    tolerance (DEFAULT_TOLERANCE when its file states none); computed again only when the pose
    has moved RECOMPUTE_STEP on some axis since, so a hold costs nothing."""

    def __init__(self, geometry: Geometry) -> None:
        self.geometry = geometry
        self.stated = geometry.tolerance is not None
        self.tolerance: float = DEFAULT_TOLERANCE if geometry.tolerance is None else geometry.tolerance
        self._pose: np.ndarray | None = None
        self._limits = (0.0, 0.0)

    def at(self, pose) -> tuple[float, float]:
        """(translation m, rotation rad) the correction may reach at this desired pose."""
        pose = np.asarray(pose, dtype=float)
        if self._pose is None or np.max(np.abs(pose - self._pose)) > RECOMPUTE_STEP:
            need = largest_correction(self.geometry, pose)[0] * (MARGIN * self.tolerance)
            self._pose, self._limits = pose.copy(), (float(need[0]), float(need[1]))
        return self._limits

    def describe(self) -> str:
        told = "" if self.stated else ", the default: the file states none"
        return f"the rig's tolerance ±{self.tolerance * 1e3:g} mm ({self.geometry.source}{told})"

    def to_dict(self) -> dict:
        """The limits at the last pose asked about, and where they come from."""
        translation, rotation = self._limits
        return {
            "translation": translation,
            "rotation": rotation,
            "from": "tolerance" if self.stated else "default tolerance",
            "tolerance": self.tolerance,
        }
