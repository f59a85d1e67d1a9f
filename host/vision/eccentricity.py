"""The markers as 3D circles and their images: outlines, the eccentricity bias, and how far
the images move over a short time (what a trigger skew between the two views costs).

A circular marker of radius r on the platform projects to an ellipse (bent by lens
distortion) whose centroid is not the image of the circle's centre: the perspective or
eccentricity bias, about f·r²·sin(2τ)/(2Z²) px for a tilt τ at distance Z (docs/vision.md).
Given a pose estimate we project each circle's outline, take its area centroid and subtract
the projected centre: that offset is what a centroid-type detector measures on top of the
true centre's image, so `measured - offset` is (to second order) the centre's image. The
outline's image is a smooth closed curve, so its area and centroid are taken by Green's
theorem with spectral derivatives of the sampled outline, which converge geometrically with
the number of samples (an inscribed polygon's centroid converges only as its square).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from host.geometry import Geometry
from host.kinematics import pose_to_transform
from host.vision.cameras import Camera

#: Samples of a projected marker outline. Within 1e-6 px of the exact bias at 16 over the
#: workspace, and within 1e-5 px at 8 with tilts of 0.6 rad (the shoelace centroid of a
#: 64-vertex polygon was 2e-3 px off); a multiple of 4, so the samples reach the outline's
#: extremes along the platform axes (the image sizes at home are those of the exact ellipses).
OUTLINE_POINTS = 16


@lru_cache(maxsize=8)
def unit_circle(count: int) -> np.ndarray:
    """(count, 2) points (cos, sin) evenly around the unit circle (read-only, cached)."""
    phi = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    circle = np.column_stack([np.cos(phi), np.sin(phi)])
    circle.flags.writeable = False
    return circle


def marker_outlines(
    geometry: Geometry, pose, count: int = OUTLINE_POINTS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (N, 3), outlines (N, count, 3), normals (N, 3)) of the markers in the base frame
    at `pose` (relative to home)."""
    transform = pose_to_transform(pose, geometry.home_height)
    centres, outlines, normals = circle_outlines(
        geometry.markers, geometry.marker_radius, transform[None, :3, :3], transform[None, :3, 3], count
    )
    return centres[0], outlines[0], normals[0]


def platform_outlines(geometry: Geometry, count: int = OUTLINE_POINTS) -> np.ndarray:
    """(N, 1 + count, 3): each marker's centre, then its outline, in the platform frame (m)."""
    ring = np.column_stack([unit_circle(count) * geometry.marker_radius, np.zeros(count)])
    centres = geometry.markers[:, None, :]
    return np.concatenate([centres, centres + ring], axis=1)


def circle_outlines(
    markers: np.ndarray,
    radius: float,
    rotations: np.ndarray,
    origins: np.ndarray,
    count: int = OUTLINE_POINTS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched marker_outlines for K platform placements: markers (N, 3) in the platform frame
    (m), rotations (K, 3, 3) and origins (K, 3) platform -> base; returns centres (K, N, 3),
    outlines (K, N, count, 3) and normals (K, N, 3) in the base frame (m)."""
    centres = np.einsum("kij,nj->kni", rotations, markers) + origins[:, None, :]
    ring = unit_circle(count) * radius
    ring_base = np.einsum(
        "kij,vj->kvi", rotations[:, :, :2], ring
    )  # (K, count, 3) in the platform's XY plane
    outlines = centres[:, :, None, :] + ring_base[:, None, :, :]
    normals = np.repeat(rotations[:, None, :, 2], len(markers), axis=1)
    return centres, outlines, normals


def facing(camera: Camera, centres: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N,) bool: the camera sees the front (the +Z side of the platform) of each marker."""
    return np.einsum("ij,ij->i", camera.centre - centres, normals) > 0


#: (1/2, -1/2): cx = sum x^2 y' / 2A, cy = -sum y^2 x' / 2A.
_HALF_SIGNS = np.array([0.5, -0.5])


@lru_cache(maxsize=8)
def _derivative_matrix(count: int) -> np.ndarray:
    """(count, count) D: D @ f is the derivative, per sample step, of the trigonometric
    interpolant of `count` periodic samples f (a column per curve coordinate; without the
    Nyquist term). Read-only, cached."""
    wavenumbers = np.fft.fftfreq(count, 1.0 / count)
    if count % 2 == 0:
        wavenumbers[count // 2] = 0.0
    spectrum = np.fft.fft(np.eye(count), axis=0) * (2j * np.pi / count * wavenumbers)[:, None]
    matrix = np.ascontiguousarray(np.fft.ifft(spectrum, axis=0).real)
    matrix.flags.writeable = False
    return matrix


def outline_centroids(outlines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area centroids (..., 2) and signed areas (...) of the regions inside closed curves
    sampled evenly in their parameter, outlines (..., V, 2): Green's theorem,
    A = sum x y', cx = sum x^2 y' / 2A, cy = -sum y^2 x' / 2A, with spectral derivatives."""
    derivatives = _derivative_matrix(outlines.shape[-2]) @ outlines  # (..., V, 2): x', y'
    crossed = outlines * derivatives[..., ::-1]  # x y', y x'
    area = crossed[..., 0].sum(axis=-1)
    moments = (outlines * crossed).sum(axis=-2)  # sum x^2 y', sum y^2 x'
    return moments * (_HALF_SIGNS / area[..., None]), area


def projected_markers(
    camera: Camera, centres: np.ndarray, outlines: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(centre images (N, 2), outline images (N, V, 2)) in distorted pixels, one OpenCV call."""
    n, v, _ = outlines.shape
    pixels = camera.project(np.vstack([centres, outlines.reshape(-1, 3)]))
    return pixels[:n], pixels[n:].reshape(n, v, 2)


def bias_offsets(
    camera: Camera, centres: np.ndarray, outlines: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(offsets (N, 2) px = outline centroid - centre image, centre images (N, 2), outline
    images (N, V, 2), image areas (N,) px) for one camera."""
    centre_px, outline_px = projected_markers(camera, centres, outlines)
    offsets, areas = outline_centroids(outline_px - centre_px[:, None, :])
    return offsets, centre_px, outline_px, np.abs(areas)
