"""Bad input, many variants per file type: geometry, cameras, trajectory (YAML and CSV) and
calibration data (D.csv). Each must give one InputError line naming the file and the field
(or line/column), never another exception; through the CLIs: exit status 2, that one line on
stderr, no traceback, and nothing written (an --out or --log target not created, an
existing --out left untouched).

The loaders are called directly for every variant (a subprocess each would take minutes);
a few variants per type go through the real command in a subprocess.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from calibration.dataset import COLUMNS, format_dataset, read_dataset
from calibration.geometry_fit import check_identifiable, check_plausible
from calibration.synthetic import synthetic_dataset
from harness.processes import REPO, run_module
from host.geometry import load_geometry
from host.packaged import paper_cameras, paper_rig
from host.trajectory import load_trajectory
from host.vision.cameras import load_cameras
from stewart_common.errors import InputError

RIG = yaml.safe_load(paper_rig().read_text())
CAMS = yaml.safe_load(paper_cameras().read_text())
NAN, INF = float("nan"), float("inf")


def changed(base: dict, path: str, value) -> str:
    """YAML text of `base` with the key path ('cameras.0.K', '-key' deletes) set to value."""
    data = yaml.safe_load(yaml.safe_dump(base))
    delete = path.startswith("-")
    keys = path.lstrip("-").split(".")
    target = data
    for key in keys[:-1]:
        target = target[int(key)] if isinstance(target, list) else target[key]
    last = int(keys[-1]) if isinstance(target, list) else keys[-1]
    if delete:
        del target[last]
    else:
        target[last] = value
    return yaml.safe_dump(data)


def not_yaml_variants(good_text: str) -> list:
    """Variants any YAML file type must refuse: (id, text or bytes, expected field or None)."""
    return [
        ("empty", "", None),
        ("not yaml", "key: [unclosed\n  other: {", None),
        ("a list", "- 1\n- 2\n", None),
        ("a scalar", "42\n", None),
        ("truncated", good_text[: len(good_text) // 3], None),
        ("binary", bytes(range(256)) * 4, None),
        ("latin-1", "name: caf\xe9\n".encode("latin-1"), None),
        ("tabs", "a:\n\t- 1\n", None),
    ]


GEOMETRY = not_yaml_variants(paper_rig().read_text()) + [
    ("no base_joints", changed(RIG, "-base_joints", None), "base_joints"),
    ("no platform_joints", changed(RIG, "-platform_joints", None), "platform_joints"),
    ("no home_height", changed(RIG, "-home_height", None), "home_height"),
    ("no markers", changed(RIG, "-markers", None), "markers"),
    ("five base joints", changed(RIG, "base_joints", RIG["base_joints"][:5]), "base_joints"),
    (
        "2-d joints",
        changed(RIG, "platform_joints", [row[:2] for row in RIG["platform_joints"]]),
        "platform_joints",
    ),
    ("joint as text", changed(RIG, "base_joints.0.0", "left"), "base_joints"),
    ("NaN joint", changed(RIG, "base_joints.2.1", NAN), "base_joints"),
    ("infinite joint", changed(RIG, "platform_joints.0.2", INF), "platform_joints"),
    ("home_height text", changed(RIG, "home_height", "tall"), "home_height"),
    ("home_height NaN", changed(RIG, "home_height", NAN), "home_height"),
    ("home_height negative", changed(RIG, "home_height", -0.9), "home_height"),
    ("home_height zero", changed(RIG, "home_height", 0), "home_height"),
    ("min above max", changed(RIG, "leg_length_min", 2.0), "leg_length_min"),
    ("leg_length_max NaN", changed(RIG, "leg_length_max", NAN), "leg_length_max"),
    ("two markers", changed(RIG, "markers", RIG["markers"][:2]), "markers"),
    ("collinear markers", changed(RIG, "markers", [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]), "markers"),
    ("overlapping markers", changed(RIG, "markers", [[0, 0, 0], [0.01, 0, 0], [0, 0.3, 0]]), "markers"),
    ("markers off plane", changed(RIG, "markers", [[0, 0, 0], [0.3, 0, 0.05], [0, 0.3, 0]]), "markers"),
    ("marker_radius zero", changed(RIG, "marker_radius", 0.0), "marker_radius"),
    ("marker_radius list", changed(RIG, "marker_radius", [0.1]), "marker_radius"),
    ("five leg zeros", changed(RIG, "leg_length_at_zero", [1.0] * 5), "leg_length_at_zero"),
    ("negative leg zero", changed(RIG, "leg_length_at_zero", [-1.0] * 6), "leg_length_at_zero"),
]

CAMERAS = not_yaml_variants(paper_cameras().read_text()) + [
    ("no image_size", changed(CAMS, "-image_size", None), "image_size"),
    ("image_size one value", changed(CAMS, "image_size", [768]), "image_size"),
    ("image_size negative", changed(CAMS, "image_size", [-768, 576]), "image_size"),
    ("image_size fractional", changed(CAMS, "image_size", [768.5, 576]), "image_size"),
    ("no cameras", changed(CAMS, "-cameras", None), "cameras"),
    ("one camera", changed(CAMS, "cameras", CAMS["cameras"][:1]), "cameras"),
    ("three cameras", changed(CAMS, "cameras", CAMS["cameras"] * 2), "cameras"),
    ("camera as text", changed(CAMS, "cameras.0", "left"), "cameras[0]"),
    ("no K", changed(CAMS, "-cameras.0.K", None), "K"),
    ("K 2x3", changed(CAMS, "cameras.0.K", CAMS["cameras"][0]["K"][:2]), "K"),
    ("K NaN", changed(CAMS, "cameras.1.K.0.0", NAN), "K"),
    ("K negative focal", changed(CAMS, "cameras.0.K.0.0", -1100.0), "K"),
    ("K bottom row", changed(CAMS, "cameras.0.K.2", [0, 0, 2]), "K"),
    ("dist three values", changed(CAMS, "cameras.0.dist", [0.1, 0.0, 0.0]), "dist"),
    ("dist text", changed(CAMS, "cameras.0.dist", "none"), "dist"),
    ("R scaled", changed(CAMS, "cameras.0.R", (2 * np.array(CAMS["cameras"][0]["R"])).tolist()), "R"),
    ("R reflection", changed(CAMS, "cameras.0.R", (-np.array(CAMS["cameras"][0]["R"])).tolist()), "R"),
    ("R 2x2", changed(CAMS, "cameras.1.R", [[1, 0], [0, 1]]), "R"),
    ("t two values", changed(CAMS, "cameras.1.t", [0.0, 0.5]), "t"),
    ("t infinite", changed(CAMS, "cameras.1.t.2", INF), "t"),
    ("same place", changed(CAMS, "cameras.1", CAMS["cameras"][0]), "cameras"),
    ("no name", changed(CAMS, "cameras.0.name", ""), "name"),
]

_WAYPOINTS = {"waypoints": [{"t": 0.0, "pose": [0] * 6}, {"t": 1.0, "pose": [0.01, 0, 0, 0, 0, 0]}]}
_MOVES = yaml.safe_load((REPO / "examples" / "trajectory-moves.yaml").read_text())
TRAJECTORY_YAML = not_yaml_variants((REPO / "examples" / "trajectory-moves.yaml").read_text()) + [
    ("both kinds", yaml.safe_dump({**_WAYPOINTS, "moves": _MOVES["moves"]}), "waypoints"),
    ("neither kind", yaml.safe_dump({"profile": "scurve"}), "waypoints"),
    ("waypoints not a list", changed(_WAYPOINTS, "waypoints", 3), "waypoints"),
    ("waypoint as text", changed(_WAYPOINTS, "waypoints.1", "later"), "waypoints[1]"),
    ("waypoint without t", changed(_WAYPOINTS, "-waypoints.1.t", None), "waypoints[1]"),
    ("pose of five", changed(_WAYPOINTS, "waypoints.1.pose", [0] * 5), "waypoints[1].pose"),
    ("pose NaN", changed(_WAYPOINTS, "waypoints.1.pose.2", NAN), "waypoints[1].pose"),
    ("time NaN", changed(_WAYPOINTS, "waypoints.1.t", NAN), "waypoints[1].t"),
    ("times backwards", changed(_WAYPOINTS, "waypoints.1.t", -1.0), "waypoints[1].t"),
    ("one waypoint", changed(_WAYPOINTS, "waypoints", _WAYPOINTS["waypoints"][:1]), "waypoint"),
    ("no max_velocity", changed(_MOVES, "-max_velocity", None), "max_velocity"),
    ("negative velocity", changed(_MOVES, "max_velocity.0", -0.05), "max_velocity"),
    ("zero acceleration", changed(_MOVES, "max_acceleration.2", 0), "max_acceleration"),
    ("unknown profile", changed(_MOVES, "profile", "zigzag"), "profile"),
    ("moves empty", changed(_MOVES, "moves", []), "moves"),
    ("move pose text", changed(_MOVES, "moves.1.pose", "home"), "moves[1].pose"),
    ("negative hold", changed(_MOVES, "moves.0.hold", -1.0), "moves[0].hold"),
    ("start of three", changed(_MOVES, "start", [0, 0, 0]), "start"),
]

_CSV = "t,x,y,z,alpha,beta,theta\n0,0,0,0,0,0,0\n1,0.01,0,0,0,0,0\n2,0.01,0.01,0,0,0,0\n"
TRAJECTORY_CSV = [
    ("empty", "", "header"),
    ("header only", _CSV.splitlines()[0] + "\n", "no data rows"),
    ("wrong header", _CSV.replace("theta", "gamma"), "header"),
    ("no header", "\n".join(_CSV.splitlines()[1:]), "header"),
    ("six columns", _CSV.replace(",0\n", "\n").replace("theta\n", "theta\n"), "line 2"),
    ("eight columns", _CSV.replace("0,0,0,0,0,0,0\n", "0,0,0,0,0,0,0,0\n"), "line 2"),
    ("text cell", _CSV.replace("1,0.01", "1,ten"), "line 3: x"),
    ("NaN cell", _CSV.replace("2,0.01,0.01", "2,0.01,nan"), "line 4: y"),
    ("infinite cell", _CSV.replace("1,0.01,0,0", "1,0.01,0,inf"), "line 3: z"),
    ("times backwards", _CSV.replace("\n2,", "\n0.5,").replace("\n1,", "\n3,"), "t"),
    ("repeated time", _CSV.replace("\n2,", "\n1,"), "line 4: t"),
    ("one waypoint", "\n".join(_CSV.splitlines()[:2]) + "\n", "waypoints"),
    ("binary", bytes(range(256)), None),
    ("latin-1", _CSV.replace("theta", "th\xe9ta").encode("latin-1"), None),
    ("semicolons", _CSV.replace(",", ";"), "header"),
    ("truncated row", _CSV[:-6], "line 4"),
    ("yaml instead", "waypoints: []\n", "header"),
    ("hex number", _CSV.replace("1,0.01", "1,0x10"), "line 3: x"),
    ("blank time", _CSV.replace("\n1,", "\n ,"), "line 3: t"),
    ("quoted text", _CSV.replace("1,0.01", '1,"0.01 m"'), "line 3: x"),
]


def _dataset_text() -> str:
    rng = np.random.default_rng(4)
    poses = np.c_[rng.uniform(-0.05, 0.05, (40, 3)), rng.uniform(-0.05, 0.05, (40, 3))]
    data = synthetic_dataset(load_geometry(paper_rig()), poses, seed=4)
    return format_dataset(data.extensions, data.poses)


D_CSV = _dataset_text()
_HEADER = ",".join(COLUMNS)
_LINES = D_CSV.splitlines()
DATASET = [
    ("empty", "", None),
    ("whitespace", "  \n\n", None),
    ("header only", _HEADER + "\n", "no data rows"),
    ("missing column", D_CSV.replace(",theta", ""), "theta"),
    ("column twice", D_CSV.replace("s2", "s1", 1), "s1"),
    ("misspelt column", D_CSV.replace("alpha", "alfa", 1), "alpha"),
    ("no header", "\n".join(_LINES[1:]), "header"),
    ("short row", "\n".join(_LINES[:3] + [_LINES[3].rsplit(",", 1)[0]] + _LINES[4:]), "line 4"),
    ("long row", "\n".join(_LINES[:2] + [_LINES[2] + ",1.0"] + _LINES[3:]), "line 3"),
    ("text cell", "\n".join(_LINES[:5] + ["abc," + _LINES[5].split(",", 1)[1]] + _LINES[6:]), "line 6: s1"),
    (
        "NaN cell",
        "\n".join(_LINES[:2] + [_LINES[2].rsplit(",", 1)[0] + ",nan"] + _LINES[3:]),
        "line 3: theta",
    ),
    (
        "infinite cell",
        "\n".join(_LINES[:4] + [_LINES[4].rsplit(",", 1)[0] + ",-inf"] + _LINES[5:]),
        "line 5: theta",
    ),
    ("empty cell", "\n".join(_LINES[:2] + ["," + _LINES[2].split(",", 1)[1]] + _LINES[3:]), "line 3: s1"),
    ("semicolons", D_CSV.replace(",", ";"), "header"),
    ("yaml instead", paper_rig().read_text(), "header"),
    ("binary", bytes(range(256)) * 3, None),
    ("latin-1", D_CSV.replace("theta", "th\xe9ta", 1).encode("latin-1"), None),
    ("truncated", "\n".join(_LINES[:20] + [",".join(_LINES[20].split(",")[:4])]), "line 21"),
    (
        "extension beyond the stroke",
        "\n".join(_LINES[:2] + ["5.0," + _LINES[2].split(",", 1)[1]] + _LINES[3:]),
        "data row 2: s1",
    ),
    (
        "pose far outside",
        "\n".join(_LINES[:3] + [_LINES[3].rsplit(",", 6)[0] + ",3.0,0,0,0,0,0"] + _LINES[4:]),
        "data row 3: pose",
    ),
    (
        "angle beyond a turn",
        "\n".join(_LINES[:2] + [_LINES[2].rsplit(",", 1)[0] + ",7.0"] + _LINES[3:]),
        "data row 2: theta",
    ),
    ("too few rows", "\n".join(_LINES[:4]), "rows"),
]


def write(tmp_path, name: str, content) -> str:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return str(path)


def assert_one_line(error: InputError, path: str, field: str | None) -> None:
    text = str(error)
    assert "\n" not in text and text.startswith(path), text
    if field is not None:
        assert field in text, text


def _ids(cases):
    return [case[0] for case in cases]


@pytest.mark.parametrize("name, content, field", GEOMETRY, ids=_ids(GEOMETRY))
def test_bad_geometry_file(tmp_path, name, content, field):
    path = write(tmp_path, "rig.yaml", content)
    with pytest.raises(InputError) as error:
        load_geometry(path)
    assert_one_line(error.value, path, field)


@pytest.mark.parametrize("name, content, field", CAMERAS, ids=_ids(CAMERAS))
def test_bad_cameras_file(tmp_path, name, content, field):
    path = write(tmp_path, "cams.yaml", content)
    with pytest.raises(InputError) as error:
        load_cameras(path)
    assert_one_line(error.value, path, field)


@pytest.mark.parametrize(
    "name, content, field",
    TRAJECTORY_YAML + TRAJECTORY_CSV,
    ids=[f"yaml-{n}" for n in _ids(TRAJECTORY_YAML)] + [f"csv-{n}" for n in _ids(TRAJECTORY_CSV)],
)
def test_bad_trajectory_file(tmp_path, name, content, field):
    suffix = "csv" if (name, content, field) in TRAJECTORY_CSV else "yaml"
    path = write(tmp_path, f"path.{suffix}", content)
    with pytest.raises(InputError) as error:
        load_trajectory(path)
    assert_one_line(error.value, path, field)


def _load_dataset(path):
    """What `stewart-calib geometry` checks before fitting: the file, then the rows' plausibility."""
    data = read_dataset(path)
    check_plausible(load_geometry(paper_rig()), data)
    check_identifiable(load_geometry(paper_rig()), data)
    return data


@pytest.mark.parametrize("name, content, field", DATASET, ids=_ids(DATASET))
def test_bad_calibration_data(tmp_path, name, content, field):
    path = write(tmp_path, "D.csv", content)
    with pytest.raises(InputError) as error:
        _load_dataset(path)
    assert_one_line(error.value, path, field)


@pytest.mark.parametrize(
    "kind, missing",
    [
        ("geometry", "nowhere.yaml"),
        ("cameras", "nowhere.yaml"),
        ("trajectory", "nowhere.csv"),
        ("dataset", "nowhere.csv"),
    ],
)
def test_missing_file_and_directory(tmp_path, kind, missing):
    load = {
        "geometry": load_geometry,
        "cameras": load_cameras,
        "trajectory": load_trajectory,
        "dataset": read_dataset,
    }[kind]
    for path in (tmp_path / missing, tmp_path):
        target = path if path != tmp_path else tmp_path / ("dir." + missing.rsplit(".", 1)[1])
        target.mkdir(exist_ok=True) if path == tmp_path else None
        with pytest.raises(InputError) as error:
            load(target)
        assert_one_line(error.value, str(target), None)


# ------------------------------------------------------------------ through the CLIs


def assert_refused(result, path: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and path in lines[0], result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""


@pytest.mark.parametrize("case", [1, 9, 13, 20], ids=lambda i: GEOMETRY[i][0])
def test_cli_ik_refuses_a_bad_geometry(tmp_path, case):
    path = write(tmp_path, "rig.yaml", GEOMETRY[case][1])
    assert_refused(run_module("host", "ik", "--geometry", path, "--pose", "0,0,0,0,0,0", "--json"), path)


@pytest.mark.parametrize("case", [4, 13, 22], ids=lambda i: CAMERAS[i][0])
def test_cli_measure_refuses_bad_cameras(tmp_path, case):
    path = write(tmp_path, "cams.yaml", CAMERAS[case][1])
    image = str(tmp_path / "missing.png")
    assert_refused(
        run_module(
            "host",
            "measure",
            "--geometry",
            str(paper_rig()),
            "--cameras",
            path,
            "--left",
            image,
            "--right",
            image,
            "--json",
        ),
        path,
    )


@pytest.mark.slow
@pytest.mark.parametrize("case", [0, 8, 16], ids=lambda i: TRAJECTORY_CSV[i][0])
def test_cli_run_refuses_a_bad_trajectory_and_writes_no_log(tmp_path, case):
    path = write(tmp_path, "path.csv", TRAJECTORY_CSV[case][1])
    log = tmp_path / "log"
    result = run_module(
        "host",
        "run",
        "--interface",
        "virtual",
        "--can",
        "reliability-input",
        "--lockstep",
        "--geometry",
        str(paper_rig()),
        "--cameras",
        str(paper_cameras()),
        "--camera",
        f"sim:{paper_rig()}",
        "--trajectory",
        path,
        "--log",
        str(log),
    )
    assert_refused(result, path)
    assert not log.exists()


@pytest.mark.slow
@pytest.mark.parametrize("case", [3, 10, 18], ids=lambda i: DATASET[i][0])
def test_cli_calib_geometry_refuses_bad_data_and_leaves_out_alone(tmp_path, case):
    path = write(tmp_path, "D.csv", DATASET[case][1])
    out, kept = tmp_path / "fitted.yaml", tmp_path / "kept.yaml"
    kept.write_text("previous: result\n")
    for target in (out, kept):
        result = run_module(
            "calibration",
            "geometry",
            "--nominal",
            str(paper_rig()),
            "--data",
            path,
            "--out",
            str(target),
            "--json",
        )
        assert_refused(result, path)
    assert not out.exists() and kept.read_text() == "previous: result\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D.csv", "kept.yaml"]  # no temporary left behind


@pytest.mark.slow
def test_cli_calib_geometry_refuses_a_bad_nominal(tmp_path):
    data = write(tmp_path, "D.csv", D_CSV)
    nominal = write(tmp_path, "rig.yaml", GEOMETRY[14][1])
    out = tmp_path / "fitted.yaml"
    assert_refused(
        run_module("calibration", "geometry", "--nominal", nominal, "--data", data, "--out", str(out)),
        nominal,
    )
    assert not out.exists()
