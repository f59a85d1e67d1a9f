"""Cameras file validation, projection with distortion, undistortion, epipolar geometry."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from host.kinematics import rotation
from host.vision.cameras import (
    Camera,
    StereoCameras,
    cameras_from_dict,
    load_cameras,
    look_at,
    save_cameras,
)
from stewart_common.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
CAMERAS_FILE = ROOT / "examples" / "paper-cameras.yaml"
CAMERAS = load_cameras(CAMERAS_FILE)
RAW = yaml.safe_load(CAMERAS_FILE.read_text())


def test_paper_set_up_matches_the_paper():
    assert CAMERAS.image_size == (768, 576)
    home_centre = np.array([0.0, 0.0, 0.9])
    for camera in CAMERAS.views:
        assert 2.7 < np.linalg.norm(camera.centre - home_centre) < 2.9
        assert camera.centre[2] > home_centre[2] + 1.5  # obliquely from above
    assert 2.0 < CAMERAS.baseline < 3.0


def test_projection_is_the_opencv_model():
    camera = CAMERAS.left
    points = np.array([[0.3, -0.2, 0.95], [-0.4, 0.35, 0.85]])
    x = camera.to_camera(points)
    a, b = x[:, 0] / x[:, 2], x[:, 1] / x[:, 2]
    k1, k2, p1, p2, k3 = camera.dist
    r2 = a * a + b * b
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a)
    yd = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b
    K = camera.K
    expected = np.column_stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]])
    np.testing.assert_allclose(camera.project(points), expected, atol=1e-9)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0.7, 1.1))
def test_undistort_inverts_projection_and_triangulation_is_exact(x, y, z):
    point = np.array([[x, y, z]])
    normalised = [camera.undistort(camera.project(point)) for camera in CAMERAS.views]
    for camera, n in zip(CAMERAS.views, normalised):
        c = camera.to_camera(point)
        np.testing.assert_allclose(n, c[:, :2] / c[:, 2:], atol=1e-10)
    np.testing.assert_allclose(CAMERAS.triangulate(*normalised), point, atol=1e-9)
    assert CAMERAS.epipolar_distances(*normalised)[0, 0] < 1e-6


def test_epipolar_distance_separates_wrong_matches():
    points = np.array([[0.4, 0.0, 0.9], [-0.15, 0.35, 0.9], [-0.25, -0.28, 0.9]])
    normalised = [camera.undistort(camera.project(points)) for camera in CAMERAS.views]
    distances = CAMERAS.epipolar_distances(*normalised)
    assert np.all(np.diag(distances) < 1e-6)
    assert np.all(distances[~np.eye(3, dtype=bool)] > 20.0)
    # the fundamental matrix agrees on undistorted pixels
    pixels = [np.column_stack([n, np.ones(3)]) @ camera.K.T for camera, n in zip(CAMERAS.views, normalised)]
    algebraic = np.einsum("ij,jk,ik->i", pixels[1], CAMERAS.fundamental_matrix(), pixels[0])
    assert np.all(np.abs(algebraic) < 1e-8)


def test_save_and_load_round_trip(tmp_path):
    path = tmp_path / "cams.yaml"
    save_cameras(CAMERAS, path, header="# test\n")
    again = load_cameras(path)
    for a, b in zip(CAMERAS.views, again.views):
        assert a.name == b.name
        for field in ("K", "dist", "R", "t"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_look_at_aims_the_optical_axis():
    camera = look_at("c", CAMERAS.left.K, [0, 0, 0, 0, 0], [1.0, -2.0, 3.0], [0.0, 0.0, 0.9], (768, 576))
    np.testing.assert_allclose(camera.centre, [1.0, -2.0, 3.0], atol=1e-12)
    centre_px = camera.project(np.array([[0.0, 0.0, 0.9]]))[0]
    np.testing.assert_allclose(centre_px, CAMERAS.left.K[:2, 2], atol=1e-9)


def _mutated(change):
    data = copy.deepcopy(RAW)
    change(data)
    return data


def _set(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = value

    return change


_DELETE = object()
c = math.cos(0.3)
s = math.sin(0.3)

BAD = [
    (_set(["image_size"], _DELETE), "image_size: missing"),
    (_set(["image_size"], [768, -576]), "image_size"),
    (_set(["image_size"], [768.5, 576]), "image_size"),
    (_set(["cameras"], [RAW["cameras"][0]]), "cameras: expected a list of two"),
    (_set(["cameras"], "left"), "cameras: expected a list of two"),
    (_set(["cameras", 1, "K"], _DELETE), "cameras[1].K: missing"),
    (_set(["cameras", 0, "K"], [[1000, 0, 380], [0, 1000, 290]]), "cameras[0].K: expected shape 3x3"),
    (_set(["cameras", 0, "K"], [[-1000, 0, 380], [0, 1000, 290], [0, 0, 1]]), "cameras[0].K: focal"),
    (_set(["cameras", 0, "K"], [[1000, 0, 380], [0, 1000, 290], [0, 0, 2]]), "cameras[0].K: expected"),
    (_set(["cameras", 0, "dist"], [0.1, 0.0, 0.0]), "cameras[0].dist: expected 4, 5, 8, 12 or 14"),
    (_set(["cameras", 1, "t"], [0.0, float("nan"), 3.0]), "cameras[1].t: contains NaN"),
    (_set(["cameras", 0, "R"], [[2 * c, -s, 0], [s, c, 0], [0, 0, 1]]), "cameras[0].R: not a rotation"),
    (_set(["cameras", 0, "R"], [[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "cameras[0].R: not a rotation"),
    (_set(["cameras", 0, "name"], 7), "cameras[0].name"),
    (_set(["cameras", 1], "right"), "cameras[1]: expected a mapping"),
    (_set(["cameras", 1, "t"], RAW["cameras"][0]["t"]), None),  # different R: a valid (odd) rig
]


def test_extra_keys_are_allowed_and_a_misspelt_one_is_a_warning(capsys):
    """Other tools may add keys to a cameras file; one close to a known key is named."""
    cameras_from_dict(_mutated(_set(["made_by"], "another tool")), "cams.yaml")
    assert capsys.readouterr().err == ""
    cameras_from_dict(_mutated(_set(["cameras", 1, "dists"], [0, 0, 0, 0])), "cams.yaml")
    assert (
        capsys.readouterr().err
        == "warning: cams.yaml: cameras[1].dists: unknown key, ignored (did you mean 'dist'?)\n"
    )


@pytest.mark.parametrize("change, message", BAD)
def test_bad_cameras_files_name_the_field(change, message):
    data = _mutated(change)
    if message is None:
        cameras_from_dict(data, "cams.yaml")
        return
    with pytest.raises(InputError) as caught:
        cameras_from_dict(data, "cams.yaml")
    text = str(caught.value)
    assert text.startswith("cams.yaml: ") and message in text and "\n" not in text


def test_two_cameras_at_one_place_are_rejected():
    data = _mutated(lambda d: d["cameras"].__setitem__(1, copy.deepcopy(d["cameras"][0])))
    with pytest.raises(InputError, match="same place"):
        cameras_from_dict(data, "cams.yaml")


def test_file_errors_name_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("image_size: [768, 576]\ncameras: [\n")
    with pytest.raises(InputError, match=r"broken\.yaml: not valid YAML"):
        load_cameras(path)
    with pytest.raises(InputError, match="file not found"):
        load_cameras(tmp_path / "missing.yaml")


@settings(max_examples=20, deadline=None, derandomize=True)
@given(
    st.lists(st.sampled_from([4, 5, 8, 12, 14]), min_size=2, max_size=2),
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_projecting_a_rigid_body_into_both_views_is_opencvs_projection(lengths, seed, trailing_zeros):
    """project_rigid (the distortion model in numpy, both views at once) is Camera.project
    (cv2.projectPoints) for every length of distortion vector, either view's, to 1e-9 px
    (with zero coefficients at the end too, which it leaves out)."""
    rng = np.random.default_rng(seed)
    views = []
    for camera, length in zip(CAMERAS.views, lengths):
        dist = rng.normal(0.0, 0.02, length)
        if length == 14:
            dist[12:] = rng.normal(0.0, 0.05, 2)  # sensor tilt, rad
        if trailing_zeros:
            dist[4:] = 0.0
        views.append(Camera(camera.name, camera.K, dist, camera.R, camera.t, camera.image_size))
    stereo = StereoCameras(*views)
    points = rng.normal(0.0, 0.2, (20, 3))
    rot, translation = (
        rotation(*rng.normal(0.0, 0.2, 3)),
        np.array([0.0, 0.0, 0.9]) + rng.normal(0.0, 0.05, 3),
    )
    expected = [camera.project(points @ rot.T + translation) for camera in stereo.views]
    np.testing.assert_allclose(stereo.project_rigid(points, rot, translation), expected, atol=1e-9)
