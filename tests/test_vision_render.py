"""The simulated cameras' images: exact marker projections, anti-aliasing, options."""

from pathlib import Path

import numpy as np
import pytest

from host.geometry import load_geometry
from host.sim.render import RenderOptions, StereoRenderer
from host.vision.cameras import load_cameras
from host.vision.eccentricity import bias_offsets, marker_outlines

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = load_geometry(ROOT / "examples" / "paper-rig.yaml")
CAMERAS = load_cameras(ROOT / "examples" / "paper-cameras.yaml")
POSE = np.array([0.12, -0.08, 0.04, 0.06, -0.05, 0.15])
CLEAN = RenderOptions(noise=0.0)


def _window(outline, margin=6):
    lo = np.floor(outline.min(axis=0)).astype(int) - margin
    hi = np.ceil(outline.max(axis=0)).astype(int) + margin
    return lo, hi


def _centroid_and_mass(image, outline, level):
    (x0, y0), (x1, y1) = _window(outline)
    weights = image[y0:y1, x0:x1].astype(float) - level
    ys, xs = np.mgrid[y0:y1, x0:x1]
    mass = weights.sum()
    return np.array([(weights * xs).sum(), (weights * ys).sum()]) / mass, mass


def test_images_are_grey_frames_of_the_camera_size():
    left, right = StereoRenderer(GEOMETRY, CAMERAS).render(POSE)
    for image in (left, right):
        assert image.dtype == np.uint8 and image.shape == (576, 768)
        assert image.max() > 200 and image.min() < 40


def test_marker_images_are_the_projected_circles_with_their_eccentricity():
    """Noise-free, each marker's intensity centroid is the area centroid of its projected
    (distorted) outline, which is off the projected centre by the eccentricity bias."""
    left, right = StereoRenderer(GEOMETRY, CAMERAS, options=CLEAN).render(POSE)
    centres, outlines, _ = marker_outlines(GEOMETRY, POSE, 256)
    biases = []
    for camera, image in zip(CAMERAS.views, (left, right)):
        offsets, centre_px, outline_px, areas = bias_offsets(camera, centres, outlines)
        for k in range(len(centres)):
            centroid, mass = _centroid_and_mass(image, outline_px[k], CLEAN.body)
            np.testing.assert_allclose(centroid, centre_px[k] + offsets[k], atol=0.02)
            # anti-aliased coverage: the mass is the outline's area times the contrast (1 %)
            assert mass == pytest.approx(abs(areas[k]) * (CLEAN.marker - CLEAN.body), rel=0.01)
            biases.append(np.linalg.norm(offsets[k]))
    # the perspective bias of 100 mm markers at 2.8 m: up to about a pixel
    assert 0.4 < max(biases) < 1.2


def test_same_seed_same_images_and_noise_is_there():
    a = StereoRenderer(GEOMETRY, CAMERAS, seed=3).render(POSE)
    b = StereoRenderer(GEOMETRY, CAMERAS, seed=3).render(POSE)
    clean = StereoRenderer(GEOMETRY, CAMERAS, options=CLEAN).render(POSE)
    np.testing.assert_array_equal(a[0], b[0])
    difference = a[0].astype(float) - clean[0]
    assert 1.5 < difference.std() < 2.5  # the default sensor noise, 2 grey levels


def test_occluded_marker_is_not_drawn_in_that_view_only():
    options = RenderOptions(noise=0.0, occluded=((0, 1),))
    left, right = StereoRenderer(GEOMETRY, CAMERAS, options=options).render(POSE)
    _centres, outlines, _ = marker_outlines(GEOMETRY, POSE)
    for camera, image, hidden in zip(CAMERAS.views, (left, right), (True, False)):
        (x0, y0), (x1, y1) = _window(camera.project(outlines[1]), margin=0)
        assert (image[y0:y1, x0:x1].max() < 100) == hidden


def test_reflections_and_exposure():
    plain = StereoRenderer(GEOMETRY, CAMERAS, options=CLEAN).render(POSE)[0]
    options = RenderOptions(noise=0.0, spurious=3, spurious_radius=(4.0, 5.0))
    shiny = StereoRenderer(GEOMETRY, CAMERAS, seed=1, options=options).render(POSE)[0]
    assert np.count_nonzero(shiny == 255) > np.count_nonzero(plain == 255) + 3 * 30
    bright = StereoRenderer(GEOMETRY, CAMERAS, options=RenderOptions(noise=0.0, exposure=1.5)).render(POSE)[0]
    assert np.count_nonzero(bright == 255) > 1000  # markers saturate
    assert np.median(bright) == pytest.approx(1.5 * np.median(plain), abs=2)


def test_markers_leaving_the_image_are_clipped_not_failing():
    far = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    far[0] = 1.2  # well outside the field of view on one side
    left, right = StereoRenderer(GEOMETRY, CAMERAS).render(far)
    assert left.shape == (576, 768) and right.shape == (576, 768)
