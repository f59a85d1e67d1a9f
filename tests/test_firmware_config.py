"""The firmware configuration: packaged defaults, overrides from YAML, one-line errors."""

import re

import pytest

from firmware_sim import cli
from firmware_sim.config import PARAMETERS, config_from_dict, default_config, load_firmware_config
from protocol.params import WRITE_BOUNDS
from stewart_common.errors import InputError


def test_defaults_are_the_documented_ones():
    config = default_config()
    assert config.actuator == "hydraulic"
    assert config.encoder.resolution == 1e-6
    assert config.timing.control_period == 0.001 and config.timing.sync_period == 0.005
    assert config.timing.host_heartbeat_timeout == 0.3 and config.timing.setpoint_timeout == 0.2
    assert config.timing.buffer_points * config.timing.sync_period >= 0.1  # at least 100 ms of points
    assert config.timing.heartbeat_period == 0.1
    assert (
        config.stroke.minimum <= config.limits.stroke_min < config.limits.stroke_max <= config.stroke.maximum
    )


def test_a_file_overrides_a_subset(tmp_path):
    path = tmp_path / "fw.yaml"
    path.write_text("actuator: ballscrew\ncontrol:\n  kaff: 0.002\nlimits:\n  e2e_error_limit: 4\n")
    config = load_firmware_config(path)
    assert config.actuator == "ballscrew" and config.control.kaff == 0.002
    assert config.limits.e2e_error_limit == 4
    assert config.control.kp == default_config().control.kp
    assert config.leg_rated_velocity == config.ballscrew.rated_velocity


@pytest.mark.parametrize(
    "data, message",
    [
        ({"valve": 1}, "f.yaml: valve: unknown key"),
        ({"actuator": "linear motor"}, "f.yaml: actuator: expected one of hydraulic, ballscrew"),
        ({"control": {"kp": "fast"}}, "f.yaml: control.kp: expected a number"),
        ({"control": {"kq": 1.0}}, "f.yaml: control.kq: unknown key"),
        ({"limits": {"velocity": 0}}, "f.yaml: limits.velocity: must be > 0"),
        ({"encoder": {"noise": -1e-6}}, "f.yaml: encoder.noise: must be >= 0"),
        ({"hydraulic": {"piston_area": float("nan")}}, "f.yaml: hydraulic.piston_area: must be finite"),
        ({"limits": {"stroke_max": 0.5}}, "f.yaml: limits.stroke_min: soft limits must satisfy"),
        ({"timing": {"sync_period": 0.0055}}, "f.yaml: timing.sync_period: must be a whole number"),
        ({"timing": {"interpolation": "spline"}}, "f.yaml: timing.interpolation: expected one of"),
        ({"limits": {"e2e_error_limit": True}}, "f.yaml: limits.e2e_error_limit: expected a whole number"),
        ({"control": {"u_max": 1.5}}, "f.yaml: control.u_max: must be <= 1"),
        ({"timing": 5}, "f.yaml: timing: expected a mapping"),
    ],
)
def test_bad_fields_name_file_and_field(data, message):
    with pytest.raises(InputError) as caught:
        config_from_dict(data, "f.yaml")
    assert str(caught.value).startswith(message)
    assert "\n" not in str(caught.value)


def test_unreadable_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_firmware_config(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(InputError, match="expected a mapping"):
        load_firmware_config(tmp_path / "list.yaml")


@pytest.mark.parametrize(
    "data, message",
    [
        (
            {"limits": {"following_error": 1000}},
            "f.yaml: limits.following_error: must be within 0.0005..0.05 m",
        ),
        ({"limits": {"velocity": 100}}, "f.yaml: limits.velocity: must be within 0.001..0.3 m/s"),
        (
            {"timing": {"host_heartbeat_timeout": 1e6}},
            "f.yaml: timing.host_heartbeat_timeout: must be within 0.15..1 s",
        ),
        (
            {"limits": {"e2e_error_limit": 1000}},
            "f.yaml: limits.e2e_error_limit: must be within 1..100 frames",
        ),
        ({"control": {"kp": 0.5}}, "f.yaml: control.kp: must be within 1..1000 1/s"),
    ],
)
def test_a_file_cannot_switch_a_protection_off(data, message):
    """The CAN write bounds (protocol.params.WRITE_BOUNDS) hold for the file's values too."""
    with pytest.raises(InputError) as caught:
        config_from_dict(data, "f.yaml")
    assert str(caught.value).startswith(message) and "\n" not in str(caught.value)


def test_every_parameter_is_bounded_in_the_file_as_over_can():
    for param, (section, field) in PARAMETERS.items():
        unit, low, high = WRITE_BOUNDS[param]
        with pytest.raises(
            InputError, match=re.escape(f"{section}.{field}: must be within {low:g}..{high:g} {unit} ")
        ):
            config_from_dict({section: {field: high * 2 + 1}}, "f.yaml")


def test_cli_refuses_a_config_beyond_the_bounds(tmp_path, capsys):
    bad = tmp_path / "cfg.yaml"
    bad.write_text("limits: {following_error: 1000}\n")
    assert cli.main(["--interface", "virtual", "--can", "x", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert (
        err == f"firmware_sim: error: {bad}: limits.following_error: must be within 0.0005..0.05 m "
        f"(the bounds that keep its protection on), got 1000\n"
    )


def test_yaml_numbers_without_a_dot_read_as_written(tmp_path):
    """PyYAML (YAML 1.1) leaves 1e9 a string; it is the number written, then checked as such."""
    path = tmp_path / "fw.yaml"
    path.write_text("timing:\n  max_lead: 2e0\n")
    assert load_firmware_config(path).timing.max_lead == 2.0
    path.write_text("timing:\n  host_heartbeat_timeout: 1e9\n")
    with pytest.raises(
        InputError, match=r"timing.host_heartbeat_timeout: must be within 0.15..1 s .*got 1e\+09$"
    ):
        load_firmware_config(path)


def test_a_control_period_too_small_to_divide_by_is_named_not_a_traceback():
    """sync_period / 1e-320 is inf, which no round() takes (found by test_firmware_c)."""
    with pytest.raises(
        InputError, match=r"^f.yaml: timing.sync_period: must be a whole number of control periods"
    ):
        config_from_dict({"timing": {"control_period": 1e-320}}, "f.yaml")
