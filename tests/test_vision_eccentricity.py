"""The eccentricity bias: area centroids of sampled outlines, and the number of samples."""

import math
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from host.geometry import load_geometry
from host.vision.cameras import load_cameras
from host.vision.eccentricity import (
    OUTLINE_POINTS,
    bias_offsets,
    marker_outlines,
    outline_centroids,
    unit_circle,
)

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry(ROOT / "examples" / "paper-rig.yaml")
CAMERAS = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
#: Twice the paper's workspace each way, and tilts to 0.3 rad.
WIDE = np.array([0.3, 0.3, 0.1, 0.3, 0.3, 0.6])
POSES = st.tuples(*(st.floats(-1.0, 1.0) for _ in range(6))).map(lambda u: np.array(u) * WIDE)


def _polygon_centroid(polygon: np.ndarray) -> np.ndarray:
    """The shoelace centroid of a polygon (V, 2): the reference, with many vertices."""
    x, y = polygon[:, 0], polygon[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (3.0 * cross.sum())


@given(
    st.floats(1.0, 50.0),
    st.floats(0.1, 1.0),
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.sampled_from([4, 5, 8, 16]),
)
def test_an_ellipse_has_its_exact_centroid_and_area_from_few_samples(a, ratio, turn, cx, cy, count):
    """An ellipse (semi-axes a and ratio * a, centre (cx, cy) * a) is the affine image of a
    circle: its trigonometric interpolant is exact, whatever the number of samples."""
    matrix = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]]) @ np.diag(
        [a, a * ratio]
    )
    ellipse = unit_circle(count) @ matrix.T + (cx * a, cy * a)
    centroid, area = outline_centroids(ellipse)
    np.testing.assert_allclose(centroid, (cx * a, cy * a), atol=1e-12 * a)
    assert math.isclose(area, math.pi * a * a * ratio, rel_tol=1e-12)
    assert math.isclose(outline_centroids(ellipse[::-1])[1], -area, rel_tol=1e-12)  # clockwise: negative


@settings(max_examples=30, deadline=None, derandomize=True)
@given(POSES)
def test_the_bias_from_the_default_samples_is_that_of_the_exact_outline(pose):
    """OUTLINE_POINTS samples give the bias within 1e-5 px of a 4096-vertex polygon (itself
    within about 1e-6 px of the exact outline), well inside the 1e-3 px the correction settles to."""
    centres, outlines, _ = marker_outlines(GEOMETRY, pose)
    _, dense, _ = marker_outlines(GEOMETRY, pose, 4096)
    for camera in CAMERAS.views:
        offsets, centre_px, _, areas = bias_offsets(camera, centres, outlines)
        for k, outline in enumerate(dense):
            polygon = camera.project(outline)
            np.testing.assert_allclose(centre_px[k] + offsets[k], _polygon_centroid(polygon), atol=1e-5)
        assert np.all(areas > 0) and OUTLINE_POINTS == outlines.shape[1]
