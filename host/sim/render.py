"""Simulated camera images of the platform's markers (uint8 grey, like a CCD frame).

Each marker is the exact image of a 3D circle: its outline is projected through the camera
model (perspective and lens distortion), filled on a supersampled grid, box-filtered down
(area coverage, i.e. anti-aliasing), blurred by a Gaussian (optics) and composited over the
platform body, which lies over a static background. Exposure scales the scene radiance
before the sensor saturates at 255; additive Gaussian sensor noise comes from a pre-drawn
bank (random offsets each frame). Only the regions of interest around the markers are
rendered at the fine scale, so a 768x576 stereo pair takes about a millisecond or two.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass

import cv2
import numpy as np

from host.geometry import Geometry
from host.kinematics import pose_to_transform
from host.vision.cameras import Camera, StereoCameras
from host.vision.eccentricity import (
    facing,
    marker_outlines,
    projected_markers,
    unit_circle,
)

#: Fixed-point bits for OpenCV polygon filling (1/256 px vertex precision).
SHIFT = 8
#: Vertices of the rendered marker outline (sagitta 0.003 px on a 36 px marker).
RENDER_OUTLINE_POINTS = 256
#: Pre-drawn noise fields per camera; each frame takes a random window of one.
NOISE_BANK = 4
NOISE_PAD = 64


@contextmanager
def one_opencv_thread():
    """OpenCV on the calling thread alone while the block runs, as a lockstep simulation
    wants: on its small images (a marker's supersampled ROI, about 500x370) OpenCV's worker
    threads cost more in hand-offs than they share (cv2.resize of one: 57 us on one thread,
    89 us on two, on a 2-core machine with other jobs)."""
    previous = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)


@dataclass(frozen=True)
class RenderOptions:
    """How the simulated images look. Grey levels are at exposure 1 (before saturation)."""

    blur: float = 0.8  # Gaussian sigma of the optics, px
    noise: float = 2.0  # sensor noise sigma, grey levels
    exposure: float = 1.0  # gain on the scene radiance; > 1.16 saturates the markers
    background: float = 30.0  # grey level of the scene behind the platform
    body: float = 75.0  # grey level of the platform body
    marker: float = 220.0  # grey level of a marker
    supersample: int = 6  # coverage samples per pixel along each axis (4 leaves a 0.01 px bias)
    occluded: tuple[tuple[int, int], ...] = ()  # (view 0 = left / 1 = right, marker index from 0) hidden
    spurious: int = 0  # bright reflection blobs per image, at random places on the platform
    spurious_radius: tuple[float, float] = (2.0, 6.0)  # their radius range, px
    body_margin: float = 0.06  # platform body radius beyond the outermost joint, m


class StereoRenderer:
    """Renders the stereo pair seen by `cameras` with the platform of `geometry` at a pose."""

    def __init__(
        self,
        geometry: Geometry,
        cameras: StereoCameras,
        seed: int = 0,
        options: RenderOptions = RenderOptions(),
    ):
        self.geometry = geometry
        self.cameras = cameras
        self.options = options
        self._rng = np.random.default_rng(seed)
        width, height = cameras.image_size
        self._backgrounds = [self._background(camera) for camera in cameras.views]
        self._noise = [self._noise_bank(height, width) for _ in cameras.views]
        radius = float(np.max(np.linalg.norm(geometry.platform_joints[:, :2], axis=1))) + options.body_margin
        self._body_ring = unit_circle(96) * radius
        self._occluded = {(int(v), int(m)) for v, m in options.occluded}

    def _background(self, camera: Camera) -> np.ndarray:
        """A static scene: uniform grey with a gentle vignetting, uint8."""
        width, height = camera.image_size
        y, x = np.mgrid[0:height, 0:width].astype(np.float32)
        r2 = ((x - width / 2) ** 2 + (y - height / 2) ** 2) / (width**2 + height**2)
        level = self.options.background * self.options.exposure * (1.0 - 0.3 * r2)
        return np.clip(np.round(level), 0, 255).astype(np.uint8)

    def _noise_bank(self, height: int, width: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """(positive, negative) uint8 parts of pre-drawn Gaussian noise fields."""
        bank = []
        for _ in range(NOISE_BANK if self.options.noise > 0 else 0):
            field = np.round(
                self._rng.normal(0.0, self.options.noise, (height + NOISE_PAD, width + NOISE_PAD))
            )
            field = np.clip(field, -255, 255)
            bank.append((np.maximum(field, 0).astype(np.uint8), np.maximum(-field, 0).astype(np.uint8)))
        return bank

    def render(self, pose) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) uint8 images of the platform at `pose` (relative to home, m and rad)."""
        return self.render_view(0, [pose]), self.render_view(1, [pose])

    def render_view(self, view: int, poses, camera: Camera | None = None, gain: float = 1.0) -> np.ndarray:
        """One camera's uint8 image of an exposure during which the platform passed through
        `poses` (relative to home; one pose: a still image): the average of their renders (motion
        blur), then the sensor noise. `camera`: where the camera is now (default its place in
        `cameras`); `gain`: the scene's brightness relative to the options' exposure."""
        camera = self.cameras.views[view] if camera is None else camera
        background = (
            self._backgrounds[view]
            if gain == 1.0
            else cv2.convertScaleAbs(self._backgrounds[view], alpha=gain)
        )
        if len(poses) == 1:
            image = self._render_still(view, camera, poses[0], background, gain)
        else:
            total = np.zeros(background.shape, np.float32)
            for pose in poses:
                total += self._render_still(view, camera, pose, background, gain)
            image = np.clip(total * (1.0 / len(poses)) + 0.5, 0, 255).astype(np.uint8)
        if self.options.spurious:
            self._draw_reflections(
                image, camera, pose_to_transform(poses[len(poses) // 2], self.geometry.home_height)
            )
        if self._noise[view]:
            self._add_noise(image, self._noise[view])
        return image

    def _render_still(self, view, camera, pose, background, gain) -> np.ndarray:
        """The noiseless uint8 image of the platform at one pose."""
        options = self.options
        centres, outlines, normals = marker_outlines(self.geometry, pose, RENDER_OUTLINE_POINTS)
        transform = pose_to_transform(pose, self.geometry.home_height)
        body = self._body_ring @ transform[:3, :2].T + transform[:3, 3]
        image = background.copy()
        body_px = camera.project(body)
        body_level = min(255.0, options.body * options.exposure * gain)
        cv2.fillPoly(
            image, [np.round(body_px * (1 << SHIFT)).astype(np.int32)], body_level, cv2.LINE_AA, SHIFT
        )
        visible = facing(camera, centres, normals)
        _, outline_px = projected_markers(camera, centres, outlines)
        marker_level = options.marker * options.exposure * gain
        # every marker's bounding box at once, over a (marker, x/y, vertex) copy: numpy reduces
        # along the last axis several times faster than along the middle one
        coordinates = np.ascontiguousarray(outline_px.transpose(0, 2, 1))
        lows, highs = coordinates.min(axis=2).tolist(), coordinates.max(axis=2).tolist()
        for index in range(len(centres)):
            if visible[index] and (view, index) not in self._occluded:
                self._draw_marker(image, outline_px[index], lows[index], highs[index], marker_level)
        return image

    def _draw_marker(self, image: np.ndarray, outline: np.ndarray, low, high, level: float) -> None:
        """Composite one marker (outline in distorted pixels, its bounding box from `low` to
        `high`) into image, in its ROI only. The ROI reaches the blur's margin beyond the
        outline; only the outline's own box (and a pixel around it) is filled at the fine
        scale, since the coverage beyond it is zero."""
        height, width = image.shape
        margin = 3.0 * self.options.blur + 2.0
        (left, top), (right, bottom) = low, high
        x0, y0 = max(math.floor(left - margin), 0), max(math.floor(top - margin), 0)
        x1, y1 = min(math.ceil(right + margin) + 1, width), min(math.ceil(bottom + margin) + 1, height)
        if x1 <= x0 or y1 <= y0:
            return
        # the box filled at the fine scale, in ROI pixels: [i0, i1) x [j0, j1)
        j0, i0 = max(math.floor(left) - 1 - x0, 0), max(math.floor(top) - 1 - y0, 0)
        j1, i1 = min(math.ceil(right) + 2, x1) - x0, min(math.ceil(bottom) + 2, y1) - y0
        if j1 <= j0 or i1 <= i0:  # the outline is off the image: nothing is covered
            return
        s = self.options.supersample
        fine = np.zeros(((i1 - i0) * s, (j1 - j0) * s), np.uint8)
        # pixel (i, j) of the ROI covers [x0 + j - 1/2, x0 + j + 1/2]; fine pixel centres sit at
        # (fine index + 1/2) / s - 1/2 in ROI pixels. The fixed-point vertices are moved by whole
        # pixels into the filled box, which leaves the raster the same.
        vertices = ((outline - (x0, y0)) + 0.5) * s - 0.5
        fixed = np.round(vertices * (1 << SHIFT)).astype(np.int32) - np.array([j0, i0], np.int32) * (
            s << SHIFT
        )
        cv2.fillPoly(fine, [fixed], 255, cv2.LINE_8, SHIFT)
        coverage = np.zeros((y1 - y0, x1 - x0), np.float32)
        np.multiply(
            cv2.resize(fine, (j1 - j0, i1 - i0), interpolation=cv2.INTER_AREA),
            np.float32(1.0 / 255.0),
            out=coverage[i0:i1, j0:j1],
        )
        if self.options.blur > 0:
            coverage = cv2.GaussianBlur(coverage, (0, 0), self.options.blur)
        # roi + coverage * (level - roi) + 0.5 within [0, 255], in place (float32 throughout)
        roi = image[y0:y1, x0:x1].astype(np.float32)
        mix = np.subtract(np.float32(level), roi)
        mix *= coverage
        roi += mix
        roi += np.float32(0.5)
        np.maximum(roi, 0.0, out=roi)
        np.minimum(roi, 255.0, out=roi)
        image[y0:y1, x0:x1] = roi  # truncated to uint8, as astype does

    def _draw_reflections(self, image: np.ndarray, camera: Camera, transform: np.ndarray) -> None:
        """Small saturated blobs at random points of the platform (away from the markers)."""
        markers = self.geometry.markers[:, :2]
        reach = float(np.max(np.linalg.norm(self._body_ring, axis=1)))
        drawn = 0
        for _ in range(50 * self.options.spurious):
            if drawn == self.options.spurious:
                break
            point = self._rng.uniform(-reach, reach, 2)
            if (
                np.linalg.norm(point) > reach
                or np.min(np.linalg.norm(markers - point, axis=1)) < 1.5 * self.geometry.marker_radius
            ):
                continue
            centre = camera.project((transform[:3, :2] @ point + transform[:3, 3])[None])[0]
            radius = self._rng.uniform(*self.options.spurious_radius)
            cv2.circle(
                image,
                tuple(int(v) for v in np.round(centre * (1 << SHIFT))),
                int(radius * (1 << SHIFT)),
                255,
                -1,
                cv2.LINE_AA,
                SHIFT,
            )
            drawn += 1

    def _add_noise(self, image: np.ndarray, bank) -> None:
        height, width = image.shape
        positive, negative = bank[int(self._rng.integers(len(bank)))]
        dy, dx = (int(v) for v in self._rng.integers(0, NOISE_PAD, 2))
        cv2.add(image, positive[dy : dy + height, dx : dx + width], dst=image)
        cv2.subtract(image, negative[dy : dy + height, dx : dx + width], dst=image)
