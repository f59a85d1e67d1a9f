"""stewart_common.files' shared readers: numbers as the user wrote them, unknown keys named."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import assume, given
from hypothesis import strategies as st

from harness.processes import REPO as ROOT
from host.geometry import load_geometry, save_geometry
from host.packaged import paper_cameras, paper_rig
from host.trajectory import load_trajectory
from host.vision.cameras import load_cameras, save_cameras
from stewart_common.errors import InputError
from stewart_common.files import as_float, check_keys

#: Every geometry, cameras and trajectory file the project ships -> its loader.
SAMPLES = {
    **{
        path: load_geometry
        for pattern in ("examples/*rig*.yaml", "host/data/*rig*.yaml")
        for path in ROOT.glob(pattern)
    },
    **{
        path: load_cameras
        for pattern in ("examples/*cameras.yaml", "host/data/**/*cameras.yaml")
        for path in ROOT.glob(pattern)
    },
    **dict.fromkeys(ROOT.glob("examples/trajectory-*"), load_trajectory),
}


@given(
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from(["{:e}", "{:E}", "{!r}", "{:.0e}", "{:.3g}"]),
)
def test_a_number_yaml_leaves_a_string_reads_as_that_number(x, form):
    text = form.format(x)
    assume(math.isfinite(float(text)))  # 1.5e308 to one digit is 2e308
    loaded = yaml.safe_load(f"t: {text}")["t"]  # 1e9, 1E+308: a str under YAML 1.1
    assert as_float(loaded, "t", "f.yaml") == float(text)


@given(st.text())
def test_any_other_string_is_refused_with_one_line(text):
    try:
        value = as_float(text, "t", "f.yaml")
    except InputError as exc:
        assert str(exc).startswith("f.yaml: t: ") and "\n" not in str(exc)
    else:
        assert math.isfinite(value) and value == float(text) and set(text) <= set("0123456789+-.eE")


@pytest.mark.parametrize("text, value", [("1e308", 1e308), ("1e9", 1e9), ("-2E-3", -2e-3), ("5.", 5.0)])
def test_yaml_1_1_strings_that_are_numbers(text, value):
    assert as_float(yaml.safe_load(f"x: {text}")["x"], "x", "f.yaml") == value


@pytest.mark.parametrize(
    "text, message",
    [
        ("fast", "expected a number, got 'fast'"),
        ("nan", "expected a number, got 'nan'"),
        ("1_000", "expected a number, got '1_000'"),
        ("0x10", "expected a number, got '0x10'"),
        (" 1", "expected a number, got ' 1'"),
        ("1e400", "must be finite, got inf"),
    ],
)
def test_strings_that_are_not_plain_numbers_stay_refused(text, message):
    with pytest.raises(InputError, match=f"^f.yaml: x: {message}$"):
        as_float(text, "x", "f.yaml")


def test_an_unknown_key_is_named_with_the_nearest_known_one():
    check_keys({"kp": 1, "ki": 2}, ("kp", "ki", "kd"), "f.yaml", "control.")
    with pytest.raises(
        InputError,
        match=r"^f.yaml: control.kpp: unknown key \(did you mean 'kp'\? "
        r"expected one of kp, ki, kd\)$",
    ):
        check_keys({"kp": 1, "kpp": 2}, ("kp", "ki", "kd"), "f.yaml", "control.")
    with pytest.raises(InputError, match=r"^f.yaml: 7: unknown key \(expected one of kp\)$"):
        check_keys({7: 1}, ("kp",), "f.yaml")


@pytest.mark.parametrize("path", sorted(SAMPLES), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_sample_file_loads(path):
    """The unknown-key checks accept every file the project ships (examples/, host/data/)."""
    SAMPLES[path](path)


def test_what_the_writers_write_loads_back(tmp_path):
    """calibration's writers go through save_geometry / save_cameras and Stereo.cameras_dict."""
    geometry, cameras = load_geometry(paper_rig()), load_cameras(paper_cameras())
    save_geometry(geometry, tmp_path / "g.yaml", header="# fitted\n")
    save_cameras(cameras, tmp_path / "c.yaml", header="# registered\n")
    np.testing.assert_equal(load_geometry(tmp_path / "g.yaml").to_dict(), geometry.to_dict())
    np.testing.assert_equal(load_cameras(tmp_path / "c.yaml").to_dict(), cameras.to_dict())
