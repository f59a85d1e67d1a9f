"""The pose meter: stereo pose measurement of the platform from its circular markers, with
tracking state between pairs (the pipeline is described in docs/vision.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from host.geometry import Geometry
from host.kinematics import leg_lengths, pose_to_transform, rotation
from host.vision.cameras import StereoCameras
from host.vision.eccentricity import outline_centroids, platform_outlines
from host.vision.markers import (
    ESTIMATORS,
    MIN_CONTRAST,
    DetectorSettings,
    detect,
    grey_levels,
    reduce,
    to_grey,
    track,
)
from host.vision.pose_fit import METHODS, PoseFitError, fit
from host.vision.stereo import MarkerAmbiguity, candidate_pairs, identify
from stewart_common.errors import JobError

VIEW_NAMES = ("left", "right")
#: The bias correction has settled when it changes by less than this between rounds (px).
BIAS_SETTLED = 1e-3
BIAS_ROUNDS = 5


class VisionError(JobError):
    """No trustworthy pose could be measured from this stereo pair."""


@dataclass(frozen=True)
class Limits:
    """What a believable measurement looks like."""

    max_residual: float = 0.003  # rigid-fit RMS, m
    max_reprojection: float = 2.0  # RMS reprojection error, px
    #: How far (m) beyond the geometry's leg-length range a measured pose may put a leg. A
    #: pose further out is one the platform cannot be at: a fit gone wrong (markers named
    #: wrongly under the layout's symmetry turn the pose by the symmetry's angle). Within it,
    #: every pose the legs reach is accepted, so vision never refuses a pose the planner sends
    #: the platform to (host.reach); 20 mm covers a geometry that is millimetres off the rig.
    max_stroke_excess: float = 0.02


@dataclass(frozen=True)
class Measurement:
    """One measured pose (relative to home, m and rad) and its quality figures."""

    pose: np.ndarray  # (6,)
    markers_base: np.ndarray  # (N, 3) m, base frame; NaN rows: marker not seen in both views
    residual: float  # rigid-fit RMS, m
    reprojection_error: float  # RMS over all marker images found, px
    timestamp: float | None
    visible: np.ndarray = field(repr=False)  # (N,) bool: measured in both views
    tracked: bool  # True: found by ROI tracking; False: full-frame detection
    image_points: np.ndarray = field(
        repr=False
    )  # (2, N, 2) measured centroids px (the right's moved to the left's instant), NaN if not found


@dataclass(frozen=True)
class _Images:
    """The markers' images at one pose: centre images (2, N, 2) px, the outlines' lowest and
    highest (x, y) relative to the centre images (2, N, 2) px, eccentricity offsets (2, N, 2)
    px, areas (2, N) px."""

    centres: np.ndarray
    low: np.ndarray
    high: np.ndarray
    offsets: np.ndarray
    areas: np.ndarray


@dataclass(frozen=True)
class _Track:
    images: _Images  # the markers' images at the last measured pose
    velocity: (
        np.ndarray
    )  # (2, 2, N, 2) change of (centres, offsets) per frame (timestamp None) or per second, px
    timestamp: float | None
    levels: list  # per view (threshold, marker contrast) grey levels

    def predict(self, timestamp: float | None) -> _Images:
        """The markers' images expected at `timestamp` (or at the next frame), each moving at
        constant velocity in the image, without projecting the outlines again. To second order
        in the motion these are the images at the pose predicted at constant velocity: on the
        benchmark's path (up to 3 mm and 3.5 mrad a frame) within 3e-3 px of them (2e-5 px in
        the eccentricity offsets), where either is 0.04 px from where the markers then are."""
        dt = 1.0 if timestamp is None or self.timestamp is None else timestamp - self.timestamp
        (centres, offsets), images = self.velocity * dt, self.images
        return _Images(
            images.centres + centres, images.low, images.high, images.offsets + offsets, images.areas
        )


class PoseMeter:
    """Measures poses from stereo pairs, keeping the tracking state between calls."""

    def __init__(
        self,
        geometry: Geometry,
        cameras: StereoCameras,
        method: str = "lsq",
        *,
        estimator: str = "centroid",
        bias_correction: bool = True,
        limits: Limits = Limits(),
    ):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
        self.geometry, self.cameras, self.method = geometry, cameras, method
        self.bias_correction, self.limits = bias_correction, limits
        outlines = platform_outlines(geometry)
        self._outline_points = outlines.reshape(-1, 3)  # platform frame, m
        self._outline_shape = (2, *outlines.shape[:2], 2)  # views, markers, centre + outline, xy
        home = self._images_at(np.zeros(6))
        self._home_offsets = home.offsets  # first guess of the bias
        self._settings = [self._detector_settings(home, v, estimator) for v in range(2)]
        self._track: _Track | None = None
        #: Where the platform is believed to be (pose, m and rad) when the markers' distances
        #: cannot name them (a symmetric layout): home at first, then each measured pose; a
        #: caller that knows better (forward kinematics of the legs, `measure --guess`) sets it.
        self.prior = np.zeros(6)

    @staticmethod
    def _detector_settings(home: _Images, view: int, estimator: str) -> DetectorSettings:
        """Blob size limits and the reduction for full-frame detection, from the markers'
        images at home."""
        areas = home.areas[view]
        extent = np.min(home.high[view] - home.low[view])  # smallest marker image's shortest side, px
        return DetectorSettings(
            min_area=0.3 * float(np.min(areas)),
            max_area=3.0 * float(np.max(areas)),
            scale=max(1, int(extent // 16)),
            estimator=estimator,
        )

    def reset(self) -> None:
        """Forget the track: the next measurement searches the whole frames."""
        self._track = None

    def measure(
        self,
        left: np.ndarray,
        right: np.ndarray,
        timestamp: float | None = None,
        right_timestamp: float | None = None,
    ) -> Measurement:
        """The pose seen in this stereo pair at `timestamp` (s, the left exposure) (raises
        VisionError when there is none to trust). When the right image carries its own
        exposure instant, its markers are moved back to the left's at the tracked velocity."""
        images = [self._grey(image, v) for v, image in enumerate((left, right))]
        motion = self._skew_motion(timestamp, right_timestamp)
        if self._track is not None:
            track_state = self._track
            predicted = track_state.predict(timestamp)
            observed = self._tracked_points(images, predicted, track_state.levels)
            try:
                return self._solve(
                    observed if motion is None else observed - motion,
                    track_state.levels,
                    timestamp,
                    predicted.offsets,
                )
            except VisionError:
                pass
        try:
            return self._full_frame(images, timestamp, motion)
        except VisionError:
            self._track = None
            raise

    def _skew_motion(self, timestamp, right_timestamp) -> np.ndarray | None:
        """(2, N, 2) px: how far each view's markers moved after the left exposure (the right
        one's trigger skew at the tracked velocity); None (no motion) without both timestamps
        or a track with a velocity per second."""
        track_state = self._track
        if (
            timestamp is None
            or right_timestamp is None
            or track_state is None
            or track_state.timestamp is None
        ):
            return None
        motion = np.zeros((2, len(self.geometry.markers), 2))
        motion[1] = track_state.velocity[0, 1] * (right_timestamp - timestamp)  # right view's centres, px/s
        return motion

    def _full_frame(self, images: list, timestamp, motion: np.ndarray | None) -> Measurement:
        levels = []
        reduced = [reduce(image, self._settings[v].scale) for v, image in enumerate(images)]
        for v, small in enumerate(reduced):
            low, high, level = grey_levels(small)
            if high - low < MIN_CONTRAST:
                raise VisionError(
                    f"{VIEW_NAMES[v]} image: blank (no contrast: grey levels {low:.0f} to {high:.0f})"
                )
            levels.append((level, high - low))
        observed = self._detected_points(images, levels, reduced)
        return self._solve(observed if motion is None else observed - motion, levels, timestamp, None)

    def _grey(self, image, view: int) -> np.ndarray:
        name = VIEW_NAMES[view]
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
            raise VisionError(f"{name} image: expected an 8-bit grey or colour image")
        if image.ndim == 3 and image.shape[2] not in (3, 4):
            raise VisionError(f"{name} image: expected 1, 3 or 4 channels, got {image.shape[2]}")
        image = to_grey(image)
        width, height = self.cameras.image_size
        if image.shape != (height, width):
            raise VisionError(
                f"{name} image: {image.shape[1]}x{image.shape[0]} px, but the cameras are {width}x{height}"
            )
        return image

    def _detected_points(self, images: list, levels: list, reduced: list) -> np.ndarray:
        """(2, N, 2) marker centroids from full-frame detection, NaN where not found."""
        n = len(self.geometry.markers)
        blobs = [detect(image, levels[v][0], self._settings[v], reduced[v]) for v, image in enumerate(images)]
        for v, found in enumerate(blobs):
            if len(found) < 3:
                raise VisionError(
                    f"{VIEW_NAMES[v]} image: found {len(found)} marker-like blob(s), need at least 3 of the {n} markers"
                )
        centres = [np.array([b.centre for b in found]) for found in blobs]
        normalised = [camera.undistort(c) for camera, c in zip(self.cameras.views, centres)]
        pairs, points = candidate_pairs(self.cameras, normalised[0], normalised[1])
        transform = pose_to_transform(self.prior, self.geometry.home_height)
        prior = self.geometry.markers @ transform[:3, :3].T + transform[:3, 3]
        try:
            assignment = identify(self.geometry.markers, pairs, points, prior)
        except MarkerAmbiguity as exc:
            raise VisionError(str(exc)) from None
        if assignment is None:
            raise VisionError(
                f"inconsistent stereo pair: {len(centres[0])} blobs left, {len(centres[1])} right, {len(pairs)} pair(s) on "
                f"epipolar lines, no 3 of them in the markers' layout (a hidden marker, or not one pair?)"
            )
        observed = np.full((2, n, 2), np.nan)
        for v, indices in enumerate((assignment.left, assignment.right)):
            assigned = indices >= 0
            observed[v, assigned] = centres[v][indices[assigned]]
        return observed

    def _tracked_points(self, images: list, predicted: _Images, levels: list) -> np.ndarray:
        """(2, N, 2) marker centroids found near their predicted images, NaN where lost."""
        # as lists of floats and ints, read marker by marker: numpy's indexing costs more
        centroids = (predicted.centres + predicted.offsets).tolist()
        lows = np.floor(predicted.centres + predicted.low).astype(int).tolist()
        highs = (np.ceil(predicted.centres + predicted.high).astype(int) + 1).tolist()
        areas = predicted.areas.tolist()
        lost = (math.nan, math.nan)
        observed = []
        for image, level, settings, *view in zip(
            images, levels, self._settings, centroids, lows, highs, areas
        ):
            observed.append(
                [
                    track(image, centroid, (*low, *high), area, level[1], settings) or lost
                    for centroid, low, high, area in zip(*view)
                ]
            )
        return np.array(observed)

    def _solve(
        self, observed: np.ndarray, levels: list, timestamp, offsets: np.ndarray | None
    ) -> Measurement:
        """Pose from the (2, N, 2) observed centroids, with the eccentricity correction
        starting from `offsets` (the predicted ones when tracking; None: those at home)."""
        tracked = offsets is not None
        found = np.isfinite(
            observed[..., 0] + observed[..., 1]
        )  # (2, N); numpy's all() and flatnonzero() cost more
        visible = found[0] & found[1]
        ids = visible.nonzero()[0]
        if len(ids) < 3:
            raise VisionError(f"only {len(ids)} marker(s) seen in both images, need 3")
        n = len(self.geometry.markers)
        if not self.bias_correction:
            offsets = np.zeros((2, n, 2))
        elif offsets is None:
            offsets = self._home_offsets
        chosen = slice(None) if len(ids) == n else ids  # a view, not a copy, when every marker is seen
        seen = observed[:, chosen]
        for _ in range(BIAS_ROUNDS):
            corrected = seen - offsets[:, chosen]
            points = self.cameras.triangulate(
                *(camera.undistort(c) for camera, c in zip(self.cameras.views, corrected))
            )
            try:
                pose, residual = fit(self.method, self.geometry, ids, points)
            except PoseFitError as exc:
                raise VisionError(str(exc)) from None
            images = self._images_at(pose)
            if not self.bias_correction:
                break
            settled = np.abs(images.offsets[:, chosen] - offsets[:, chosen]).max() < BIAS_SETTLED
            offsets = images.offsets
            if settled:
                break
        errors = observed - images.centres - offsets
        if len(ids) < n:  # the usual case, every marker in both views, needs no gather
            errors = errors[found]
        reprojection = math.sqrt(float(np.vdot(errors, errors)) / (errors.size // 2))
        self._check(pose, residual, reprojection)
        if len(ids) == n:
            markers_base = points
        else:
            markers_base = np.full((n, 3), np.nan)
            markers_base[ids] = points
        self._track = self._next_track(images, timestamp, levels)
        self.prior = pose
        return Measurement(pose, markers_base, residual, reprojection, timestamp, visible, tracked, observed)

    def _next_track(self, images: _Images, timestamp, levels: list) -> _Track:
        """The track after measuring a pose where the markers' images are `images`, with the
        velocity from the previous ones."""
        last = self._track
        if last is None:
            return _Track(images, np.zeros((2, *images.offsets.shape)), timestamp, levels)
        change = np.empty((2, *images.centres.shape))  # filled in place: np.stack costs three times as much
        np.subtract(images.centres, last.images.centres, out=change[0])
        np.subtract(images.offsets, last.images.offsets, out=change[1])
        if timestamp is not None and last.timestamp is not None and timestamp > last.timestamp:
            return _Track(images, change / (timestamp - last.timestamp), timestamp, levels)
        return _Track(images, change, None, levels)

    def _images_at(self, pose) -> _Images:
        """The markers' images (centres, outline extents, eccentricity offsets, areas) at a pose."""
        x, y, z, alpha, beta, theta = (
            pose.tolist()
        )  # floats: quicker to unpack and to use than numpy's scalars
        pixels = self.cameras.project_rigid(
            self._outline_points, rotation(alpha, beta, theta), (x, y, z + self.geometry.home_height)
        ).reshape(self._outline_shape)
        centres = pixels[:, :, 0]
        outlines = pixels[:, :, 1:] - centres[:, :, None]
        offsets, areas = outline_centroids(outlines)
        return _Images(
            centres,
            np.minimum.reduce(outlines, axis=2),
            np.maximum.reduce(outlines, axis=2),
            offsets,
            np.abs(areas),
        )

    def _check(self, pose: np.ndarray, residual: float, reprojection: float) -> None:
        failure = implausibility(self.geometry, self.limits, pose, residual, reprojection)
        if failure:
            raise VisionError(f"implausible measurement: {failure}")


def implausibility(geometry: Geometry, limits: Limits, pose, residual: float, reprojection: float) -> str:
    """Why a measured pose (home convention, m and rad) with its rigid-fit residual (m) and
    reprojection error (px) is not to be believed; '' when it is."""
    values = np.asarray(pose, dtype=float).tolist()
    if not math.isfinite(sum(values)):
        return "the pose is not finite"
    if residual > limits.max_residual:
        return f"rigid-fit residual {residual * 1e3:.2f} mm > {limits.max_residual * 1e3:.2f} mm"
    if reprojection > limits.max_reprojection:
        return f"reprojection error {reprojection:.2f} px > {limits.max_reprojection:.2f} px"
    lengths = leg_lengths(geometry, values)
    beyond = np.maximum(geometry.leg_length_min - lengths, lengths - geometry.leg_length_max)
    leg = int(np.argmax(beyond))
    if beyond[leg] > limits.max_stroke_excess:
        return (
            f"the pose puts leg {leg + 1} {beyond[leg] * 1e3:.0f} mm beyond its stroke "
            f"(more than {limits.max_stroke_excess * 1e3:.0f} mm: the platform cannot be there)"
        )
    return ""
