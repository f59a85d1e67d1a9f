"""The outer (vision) loop's control law, pure: pose error on SE(3) and a delay-aware,
pose-dependent correction of the commanded pose, with limits on its size and its rate.

The rig's real pose differs from the commanded one by an error b (manufacturing tolerances,
leg offsets: a few mm) that varies slowly over the workspace: true = command displaced by b.
The correction c applied to a desired pose (command = desired displaced by c) should be b's
inverse there. Each vision measurement, taken at exposure time t_e, gives that inverse
directly, c* = command(t_e) ⊖ measured(t_e), whatever correction was applied then; the
corrector fits a map from the desired pose to c* to these samples (exponentially weighted
least squares: each new sample weighs `gain`, the older ones fade by 1 - gain per sample) and
corrects every planned point with the map's value at that point's desired pose. Because c*
does not depend on the present correction, a delay between an image and the moment its
correction acts (the camera's latency, the setpoint lead) adds no loop dynamics: the loop is
stable for any latency, which a plain integral of desired - measured is not. Because the map
depends on the pose (`model="affine"`: an offset plus a linear term in the six pose
coordinates, ridge-regularised towards no slope), the correction moves with the platform
instead of chasing the error as it drifts along a trajectory; `model="constant"` fits one
correction for every pose. Translations in m, rotations in rad (rotation vectors, base frame).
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
    """`gain`: the weight of each new measurement (0..1]; the older ones fade by 1 - gain per
    measurement, so 1 / gain measurements are remembered. `model`: "affine" (the correction
    depends on the pose) or "constant". `slope_prior`: how many samples' worth of evidence a
    slope needs before it departs from zero (ridge regularisation, in the model's scaled
    units). The largest correction the loop may apply (m, rad); outliers: estimates further
    than `outlier_translation`/`outlier_rotation` from the model's prediction are rejected. The
    correction actually applied follows the model at `max_rate_*` (m/s, rad/s), so a vision
    update never makes a leg jump between two setpoints. `delay_aware` False sets each
    measurement against the correction applied now instead of the one in effect at its
    exposure: the plain integral of the error, which a delay destabilises (kept to measure
    that: benchmarks/bench_world.py, docs/world.md)."""

    gain: float = 0.02
    model: str = "affine"
    slope_prior: float = 0.01
    max_translation: float = 0.010
    max_rotation: float = 0.010
    outlier_translation: float = 0.015
    outlier_rotation: float = 0.02
    max_rate_translation: float = 0.020  # m/s: how fast the applied correction may change
    max_rate_rotation: float = 0.020  # rad/s
    delay_aware: bool = True


MODELS = ("affine", "constant")
#: The pose coordinates are divided by this (m, rad) in the affine model's features, so its
#: slopes are the correction's change over a 0.1 m / 0.1 rad move (well conditioned).
FEATURE_SCALE = 0.1


def _clamp_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


class CorrectionMap:
    """Exponentially weighted ridge regression of corrections (6,) on the desired pose: features
    [1] (constant) or [1, pose / FEATURE_SCALE] (affine); `forgetting` per sample, the offset
    unregularised, each slope held towards zero by `slope_prior` samples' worth of evidence."""

    def __init__(self, model: str, forgetting: float, slope_prior: float) -> None:
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        size = 7 if model == "affine" else 1
        self.forgetting = forgetting
        self._gram = np.zeros((size, size))
        self._moments = np.zeros((size, 6))
        self._prior = np.diag([1e-12] + [slope_prior] * (size - 1))
        self._theta = np.zeros((size, 6))

    def _features(self, pose) -> np.ndarray:
        if len(self._theta) == 1:
            return np.ones(1)
        return np.concatenate(([1.0], np.asarray(pose, float) / FEATURE_SCALE))

    def add(self, pose, correction) -> None:
        phi = self._features(pose)
        self._gram = self.forgetting * self._gram + np.outer(phi, phi)
        self._moments = self.forgetting * self._moments + np.outer(phi, correction)
        self._theta = np.linalg.solve(self._gram + self._prior, self._moments)

    def predict(self, pose) -> np.ndarray:
        """The correction (6,) the map gives at this desired pose (zero before any sample)."""
        return self._features(pose) @ self._theta


@dataclass
class PoseCorrector:
    """The delay-aware correction of the commanded pose from vision measurements."""

    settings: CorrectorSettings = field(default_factory=CorrectorSettings)
    correction: np.ndarray = field(default_factory=lambda: np.zeros(6))  # the map at the last desired pose
    applied: np.ndarray = field(default_factory=lambda: np.zeros(6))  # what the last command used
    rejected: int = 0
    accepted: int = 0

    def __post_init__(self) -> None:
        s = self.settings
        if not 0.0 < s.gain <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {s.gain}")
        self.map = CorrectionMap(s.model, 1.0 - s.gain, s.slope_prior)

    def _limited(self, correction: np.ndarray) -> np.ndarray:
        s = self.settings
        out = correction.copy()
        out[:3] = _clamp_norm(out[:3], s.max_translation)
        out[3:] = _clamp_norm(out[3:], s.max_rotation)
        return out

    def update(self, commanded_at_image, measured, desired_at_image=None) -> bool:
        """Take one measurement with the command that was in effect when its image was exposed
        (and the desired pose it was commanded for; default: the command itself); False (and
        nothing changes) when it is an outlier."""
        s = self.settings
        where = commanded_at_image if desired_at_image is None else desired_at_image
        target = pose_error(commanded_at_image, measured)
        innovation = target - self.map.predict(where) if self.accepted else target - self.correction
        if (
            np.linalg.norm(innovation[:3]) > s.outlier_translation
            or np.linalg.norm(innovation[3:]) > s.outlier_rotation
        ):
            self.rejected += 1
            return False
        self.map.add(where, target)
        self.correction = self._limited(self.map.predict(where))
        self.accepted += 1
        return True

    def command(self, desired, period: float) -> np.ndarray:
        """The pose to send through IK for this desired pose: the map's correction there, the
        applied correction moving towards it by at most the rate limits over `period` (s)."""
        s = self.settings
        self.correction = self._limited(self.map.predict(desired)) if self.accepted else self.correction
        change = self.correction - self.applied
        change[:3] = _clamp_norm(change[:3], s.max_rate_translation * period)
        change[3:] = _clamp_norm(change[3:], s.max_rate_rotation * period)
        self.applied = self.applied + change
        return apply_correction(desired, self.applied)

    def magnitude(self) -> tuple[float, float]:
        """(|translation| m, |rotation| rad) of the current correction."""
        return float(np.linalg.norm(self.correction[:3])), float(np.linalg.norm(self.correction[3:]))
