"""The outer (vision) loop's control law, pure: pose error on SE(3) and a delay-aware
correction of the commanded pose, with limits on its size, its steps and its rate.

The rig's real pose differs from the commanded one by a slowly varying error b (manufacturing
tolerances, leg offsets: a few mm): true = command displaced by b. The correction c is applied
to every desired pose (command = desired displaced by c) and should be b's inverse. Each
vision measurement, taken at exposure time t_e, gives that inverse directly: the displacement
from the measured pose to the command that was in effect at t_e, c* = command(t_e) ⊖
measured(t_e), whatever correction was applied then. The corrector moves c a share `gain`
of the way to c* (a first-order filter of the estimates: noise averaging). Because c* does not
depend on the present c, a delay between the image and the moment the new command acts (the
camera's latency, the setpoint lead) adds no loop dynamics: the loop is stable for any
latency, which a plain integral of desired - measured is not. Translations in m, rotations in
rad (rotation vectors, base frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from host.kinematics import euler_from_rotation, rotation


def pose_error(desired, measured) -> np.ndarray:
    """(6,) error desired ⊖ measured: translation difference (m) and the rotation vector
    (rad, base frame) of R_desired · R_measuredᵀ — on SE(3), not raw Euler differences."""
    desired, measured = np.asarray(desired, float), np.asarray(measured, float)
    relative = rotation(*desired[3:]) @ rotation(*measured[3:]).T
    return np.concatenate((desired[:3] - measured[:3], Rotation.from_matrix(relative).as_rotvec()))


def apply_correction(desired, correction) -> np.ndarray:
    """The commanded pose: `desired` displaced by `correction` (translation m, rotation
    vector rad applied on the left, base frame)."""
    desired, correction = np.asarray(desired, float), np.asarray(correction, float)
    turned = Rotation.from_rotvec(correction[3:]).as_matrix() @ rotation(*desired[3:])
    return np.array([*(desired[:3] + correction[:3]), *euler_from_rotation(turned)])


@dataclass(frozen=True)
class CorrectorSettings:
    """Share of the way to each new estimate per vision update (dimensionless, 0..1], the
    largest correction the loop may apply (m, rad) and the largest change per update (m, rad)
    — a guard against a bad measurement throwing the platform. Outliers: estimates further
    than `outlier_translation`/`outlier_rotation` from the present correction are rejected.
    The correction actually applied follows the filtered one at `max_rate_*` (m/s, rad/s), so
    a vision update never makes a leg jump between two setpoints."""

    gain: float = 0.6
    max_translation: float = 0.010
    max_rotation: float = 0.010
    max_step_translation: float = 0.002
    max_step_rotation: float = 0.002
    outlier_translation: float = 0.015
    outlier_rotation: float = 0.02
    max_rate_translation: float = 0.020  # m/s: how fast the applied correction may change
    max_rate_rotation: float = 0.020  # rad/s


def _clamp_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


@dataclass
class PoseCorrector:
    """The delay-aware correction of the commanded pose from vision measurements."""

    settings: CorrectorSettings = field(default_factory=CorrectorSettings)
    correction: np.ndarray = field(default_factory=lambda: np.zeros(6))  # the filtered estimate
    applied: np.ndarray = field(default_factory=lambda: np.zeros(6))  # what command() uses
    rejected: int = 0
    accepted: int = 0

    def update(self, commanded_at_image, measured) -> bool:
        """Take one measurement with the command that was in effect when its image was exposed;
        False (and nothing changes) when it is an outlier."""
        s = self.settings
        innovation = pose_error(commanded_at_image, measured) - self.correction
        if np.linalg.norm(innovation[:3]) > s.outlier_translation or np.linalg.norm(innovation[3:]) > s.outlier_rotation:
            self.rejected += 1
            return False
        step = s.gain * innovation
        step[:3] = _clamp_norm(step[:3], s.max_step_translation)
        step[3:] = _clamp_norm(step[3:], s.max_step_rotation)
        corrected = self.correction + step
        corrected[:3] = _clamp_norm(corrected[:3], s.max_translation)
        corrected[3:] = _clamp_norm(corrected[3:], s.max_rotation)
        self.correction = corrected
        self.accepted += 1
        return True

    def slew(self, period: float) -> None:
        """Move the applied correction towards the integrated one for one control period (s)."""
        s = self.settings
        change = self.correction - self.applied
        change[:3] = _clamp_norm(change[:3], s.max_rate_translation * period)
        change[3:] = _clamp_norm(change[3:], s.max_rate_rotation * period)
        self.applied = self.applied + change

    def command(self, desired) -> np.ndarray:
        """The pose to send through IK for this desired pose (with the applied correction)."""
        return apply_correction(desired, self.applied)

    def magnitude(self) -> tuple[float, float]:
        """(|translation| m, |rotation| rad) of the current correction."""
        return float(np.linalg.norm(self.correction[:3])), float(np.linalg.norm(self.correction[3:]))

