"""The markers as 3D circles and their images: outlines, the eccentricity bias, and how far
the images move over a short time (what a trigger skew between the two views costs).

A circular marker of radius r on the platform projects to an ellipse (bent by lens
distortion) whose centroid is not the image of the circle's centre: the perspective or
eccentricity bias, about f·r²·sin(2τ)/(2Z²) px for a tilt τ at distance Z (docs/vision.md).
Given a pose estimate we project each circle's outline, take its area centroid and subtract
the projected centre: that offset is what a centroid-type detector measures on top of the
true centre's image, so `measured - offset` is (to second order) the centre's image.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from host.geometry import Geometry
from host.kinematics import platform_points_in_base, pose_to_transform
from host.vision.cameras import Camera

#: Vertices of a projected marker outline; the centroid error of the inscribed polygon is
#: of order (pi/n)^2 of the bias itself, negligible at 64.
OUTLINE_POINTS = 64


@lru_cache(maxsize=8)
def unit_circle(count: int) -> np.ndarray:
    """(count, 2) points (cos, sin) evenly around the unit circle (read-only, cached)."""
    phi = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    circle = np.column_stack([np.cos(phi), np.sin(phi)])
    circle.flags.writeable = False
    return circle


def marker_outlines(geometry: Geometry, pose, count: int = OUTLINE_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (N, 3), outlines (N, count, 3), normals (N, 3)) of the markers in the base frame
    at `pose` (relative to home)."""
    transform = pose_to_transform(pose, geometry.home_height)
    centres, outlines, normals = circle_outlines(geometry.markers, geometry.marker_radius, transform[None, :3, :3],
                                                 transform[None, :3, 3], count)
    return centres[0], outlines[0], normals[0]


def circle_outlines(markers: np.ndarray, radius: float, rotations: np.ndarray, origins: np.ndarray,
                    count: int = OUTLINE_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched marker_outlines for K platform placements: markers (N, 3) in the platform frame
    (m), rotations (K, 3, 3) and origins (K, 3) platform -> base; returns centres (K, N, 3),
    outlines (K, N, count, 3) and normals (K, N, 3) in the base frame (m)."""
    centres = np.einsum("kij,nj->kni", rotations, markers) + origins[:, None, :]
    ring = unit_circle(count) * radius
    ring_base = np.einsum("kij,vj->kvi", rotations[:, :, :2], ring)  # (K, count, 3) in the platform's XY plane
    outlines = centres[:, :, None, :] + ring_base[:, None, :, :]
    normals = np.repeat(rotations[:, None, :, 2], len(markers), axis=1)
    return centres, outlines, normals


def facing(camera: Camera, centres: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(N,) bool: the camera sees the front (the +Z side of the platform) of each marker."""
    return np.einsum("ij,ij->i", camera.centre - centres, normals) > 0


def polygon_centroids(polygons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area centroids (N, 2) and signed areas (N,) of polygons (N, V, 2) (shoelace)."""
    x, y = polygons[..., 0], polygons[..., 1]
    xn = np.concatenate([x[:, 1:], x[:, :1]], axis=1)
    yn = np.concatenate([y[:, 1:], y[:, :1]], axis=1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum(axis=1)
    cx = ((x + xn) * cross).sum(axis=1) / (6.0 * area)
    cy = ((y + yn) * cross).sum(axis=1) / (6.0 * area)
    return np.column_stack([cx, cy]), area


def projected_markers(camera: Camera, centres: np.ndarray, outlines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre images (N, 2), outline images (N, V, 2)) in distorted pixels, one OpenCV call."""
    n, v, _ = outlines.shape
    pixels = camera.project(np.vstack([centres, outlines.reshape(-1, 3)]))
    return pixels[:n], pixels[n:].reshape(n, v, 2)


def bias_offsets(camera: Camera, centres: np.ndarray, outlines: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(offsets (N, 2) px = outline centroid - centre image, centre images (N, 2), outline
    images (N, V, 2), image areas (N,) px) for one camera."""
    centre_px, outline_px = projected_markers(camera, centres, outlines)
    centroids, areas = polygon_centroids(outline_px)
    return centroids - centre_px, centre_px, outline_px, np.abs(areas)


def image_motion(camera: Camera, geometry: Geometry, pose, velocity, dt: float) -> np.ndarray:
    """(N, 2) px: how far the markers' centre images move in `camera` in `dt` (s) from `pose`
    at `velocity` (pose per second: m/s, rad/s)."""
    pose, markers = np.asarray(pose, float), geometry.markers
    later = pose + np.asarray(velocity, float) * dt
    return (camera.project(platform_points_in_base(geometry, later, markers))
            - camera.project(platform_points_in_base(geometry, pose, markers)))
