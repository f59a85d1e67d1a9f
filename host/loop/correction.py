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

Nothing here shortens a correction without saying so: the map's value is limited in size
(host.loop.correction_limits: what the rig's tolerance can need at the pose, or the user's
limits) and the applied correction follows it at a limited rate and acceleration, and
`state()` says at every point whether either limit is in force and what is left uncorrected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from host.kinematics import POSE_AXES, euler_from_rotation, rotation
from host.loop.correction_limits import UNLIMITED, CorrectionLimits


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
    turned = _rotation_matrix(*correction[3:].tolist()) @ rotation(*desired[3:])
    return np.array([*(desired[:3] + correction[:3]), *euler_from_rotation(turned)])


def _rotation_matrix(x: float, y: float, z: float) -> np.ndarray:
    """The rotation of rotation vector (x, y, z) rad (Rodrigues' formula; scipy's Rotation
    costs ten times as much, and this runs for every point the loop sends)."""
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    kx, ky, kz = x / angle, y / angle, z / angle
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return np.array(
        [
            [c + t * kx * kx, t * kx * ky - s * kz, t * kx * kz + s * ky],
            [t * kx * ky + s * kz, c + t * ky * ky, t * ky * kz - s * kx],
            [t * kx * kz - s * ky, t * ky * kz + s * kx, c + t * kz * kz],
        ]
    )


@dataclass(frozen=True)
class CorrectorSettings:
    """`gain`: the weight of each new measurement (0..1]; the older ones fade by 1 - gain per
    measurement, so 1 / gain measurements are remembered. `model`: "affine" (the correction
    depends on the pose) or "constant". `slope_prior`: how many samples' worth of evidence a
    slope needs before it departs from zero (ridge regularisation, in the model's scaled
    units). Outliers: estimates further than `outlier_translation`/`outlier_rotation` from the
    model's prediction are rejected (before the first accepted one, further than that beyond
    the correction's size limit). The correction actually applied follows the model at
    `max_rate_*` (m/s, rad/s) and `max_acceleration_*` (m/s², rad/s²), so a vision update
    never makes a leg jump between two setpoints nor its speed jump: on the paper's rig they
    add at most 0.032 m/s and 0.32 m/s² to a leg (the loop checks every point it sends against
    the legs' limits all the same). `delay_aware` False sets each measurement against the
    correction applied now instead of the one in effect at its exposure: the plain integral of
    the error, which a delay destabilises (kept to measure that: benchmarks/bench_world.py,
    docs/world.md)."""

    gain: float = 0.02
    model: str = "affine"
    slope_prior: float = 0.01
    outlier_translation: float = 0.015
    outlier_rotation: float = 0.02
    max_rate_translation: float = 0.020  # m/s: how fast the applied correction may change
    max_rate_rotation: float = 0.020  # rad/s
    max_acceleration_translation: float = 0.2  # m/s²: how fast that rate may change
    max_acceleration_rotation: float = 0.2  # rad/s²
    delay_aware: bool = True


@dataclass(frozen=True)
class CorrectionState:
    """What the correction did at the last point commanded: whether its size limit cut the
    translation and the rotation the map asks for; whether the rate limits hold the applied
    correction back from it (`converging`: more than a period's step at the full rate short);
    and `residual` (6,), the map's value less the correction applied (m, and rad as
    rotation-vector components, base frame): what is left uncorrected there."""

    limited_translation: bool
    limited_rotation: bool
    converging: bool
    residual: np.ndarray

    @property
    def limited(self) -> bool:
        return self.limited_translation or self.limited_rotation

    def limited_parts(self) -> str:
        """'translation', 'rotation', 'translation and rotation' or ''."""
        return " and ".join(
            name
            for name, cut in (("translation", self.limited_translation), ("rotation", self.limited_rotation))
            if cut
        )

    def to_dict(self) -> dict:
        """Plain values for JSON (SI; the residual by pose axis)."""
        return {
            "limited": {"translation": self.limited_translation, "rotation": self.limited_rotation},
            "converging": self.converging,
            "residual": dict(zip(POSE_AXES, self.residual.tolist())),
        }


MODELS = ("affine", "constant")
#: The pose coordinates are divided by this (m, rad) in the affine model's features, so its
#: slopes are the correction's change over a 0.1 m / 0.1 rad move (well conditioned).
FEATURE_SCALE = 0.1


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
    """The delay-aware correction of the commanded pose from vision measurements; `limits`
    (host.loop.correction_limits: `.at(pose) -> (m, rad)`) bound its size."""

    settings: CorrectorSettings = field(default_factory=CorrectorSettings)
    limits: CorrectionLimits = UNLIMITED
    #: the map at the last desired pose, cut to the size limit
    correction: np.ndarray = field(default_factory=lambda: np.zeros(6))
    applied: np.ndarray = field(default_factory=lambda: np.zeros(6))  # what the last command used
    rejected: int = 0
    accepted: int = 0
    last_rejection: str = ""  # why the last rejected measurement was, for the loop's message

    def __post_init__(self) -> None:
        s = self.settings
        if not 0.0 < s.gain <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {s.gain}")
        self.map = CorrectionMap(s.model, 1.0 - s.gain, s.slope_prior)
        self.wanted = np.zeros(6)  # the map at the last desired pose, unlimited
        self.velocity = np.zeros(6)  # of the applied correction, m/s and rad/s
        self._cut = (False, False)  # the size limit cut the translation, the rotation
        self._behind = False  # the applied correction more than a full-rate step from the target

    def _limited(self, wanted: np.ndarray, pose) -> np.ndarray:
        """`wanted` with its translation and rotation each cut to the limit at `pose`."""
        limits = self.limits.at(pose)
        values = wanted.tolist()
        sizes = (math.hypot(*values[:3]), math.hypot(*values[3:]))
        self._cut = (sizes[0] > limits[0], sizes[1] > limits[1])
        if not any(self._cut):
            return wanted
        scales = [limit / size if cut else 1.0 for limit, size, cut in zip(limits, sizes, self._cut)]
        return wanted * np.repeat(scales, 3)

    def update(self, commanded_at_image, measured, desired_at_image=None) -> bool:
        """Take one measurement with the command that was in effect when its image was exposed
        (and the desired pose it was commanded for; default: the command itself); False (and
        nothing changes but `rejected` and `last_rejection`) when it is an outlier: further
        than the outlier gate from the model's prediction, or, before the model has a sample,
        further than the gate beyond the size limit at that pose."""
        s = self.settings
        where = commanded_at_image if desired_at_image is None else desired_at_image
        target = pose_error(commanded_at_image, measured)
        if self.accepted:
            innovation = target - self.map.predict(where)
            gate = (s.outlier_translation, s.outlier_rotation)
            against = "the model's prediction"
        else:
            innovation = target
            translation, rotation = self.limits.at(where)
            gate = (translation + s.outlier_translation, rotation + s.outlier_rotation)
            against = "no correction (the first measurement)"
        off = (float(np.linalg.norm(innovation[:3])), float(np.linalg.norm(innovation[3:])))
        if off[0] > gate[0] or off[1] > gate[1]:
            self.rejected += 1
            self.last_rejection = (
                f"{self.rejected} measurement(s) rejected as outliers, the last "
                f"{off[0] * 1e3:.3g} mm / {off[1] * 1e3:.3g} mrad from {against}, "
                f"gate {gate[0] * 1e3:.3g} mm / {gate[1] * 1e3:.3g} mrad"
            )
            return False
        self.map.add(where, target)
        self.wanted = self.map.predict(where)
        self.correction = self._limited(self.wanted, where)
        self.accepted += 1
        return True

    def command(self, desired, period: float) -> np.ndarray:
        """The pose to send through IK for this desired pose: the map's correction there (cut
        to the size limit), the applied correction moving towards it within the rate and
        acceleration limits over `period` (s)."""
        s = self.settings
        if self.accepted:
            self.wanted = self.map.predict(desired)
            self.correction = self._limited(self.wanted, desired)
        gap, velocity = (self.correction - self.applied).tolist(), self.velocity.tolist()
        moved, behind = [], False
        for part, rate, acceleration in (
            (slice(0, 3), s.max_rate_translation, s.max_acceleration_translation),
            (slice(3, 6), s.max_rate_rotation, s.max_acceleration_rotation),
        ):
            step, left = _follow(gap[part], velocity[part], rate, acceleration, period)
            moved += step
            behind = behind or left > rate * period
        self.velocity = np.array(moved)
        self.applied = self.applied + self.velocity * period
        self._behind = behind
        return apply_correction(desired, self.applied)

    def state(self) -> CorrectionState:
        """Whether the last point's correction was limited, and what it left uncorrected."""
        return CorrectionState(*self._cut, self._behind, self.wanted - self.applied)

    def magnitude(self) -> tuple[float, float]:
        """(|translation| m, |rotation| rad) of the current correction."""
        return float(np.linalg.norm(self.correction[:3])), float(np.linalg.norm(self.correction[3:]))


def _follow(gap: list, velocity: list, rate: float, acceleration: float, period: float) -> tuple[list, float]:
    """One period of the applied correction's motion towards its target, `gap` (3 floats, m or
    rad) away, moving at `velocity` (3 floats, per s): the new velocity and how far from the
    target it leaves the correction. The velocity wanted closes the gap soonest: at most
    `rate`, no further than the gap in one period, and slow enough to stop at the target
    slowing by step = acceleration·period a period (the largest v whose stopping distance at
    that, v·period·(v/step + 1)/2, is the gap: no overshoot); the velocity changes towards it
    by at most one step. Float maths: it runs for every point the loop sends."""
    distance = math.hypot(*gap)
    if period <= 0.0:
        return list(velocity), distance
    step = acceleration * period
    speed = 0.0
    if distance > 0.0:
        braking = step * (math.sqrt(2.0 * distance / (step * period) + 0.25) - 0.5)
        speed = min(rate, braking, distance / period) / distance
    change = [g * speed - v for g, v in zip(gap, velocity)]
    size = math.hypot(*change)
    if size > step:
        change = [c * (step / size) for c in change]
    moved = [v + c for v, c in zip(velocity, change)]
    return moved, math.hypot(*(g - m * period for g, m in zip(gap, moved)))
