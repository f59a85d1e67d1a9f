"""The firmware configuration: packaged defaults, overrides from YAML, one-line errors."""

import pytest

from common.errors import InputError
from firmware_sim.config import config_from_dict, default_config, load_firmware_config


def test_defaults_are_the_documented_ones():
    config = default_config()
    assert config.actuator == "hydraulic"
    assert config.encoder.resolution == 1e-6
    assert config.timing.control_period == 0.001 and config.timing.sync_period == 0.005
    assert config.timing.host_heartbeat_timeout == 0.3 and config.timing.setpoint_timeout == 0.2
    assert config.timing.buffer_points * config.timing.sync_period >= 0.1  # at least 100 ms of points
    assert config.timing.heartbeat_period == 0.1
    assert config.stroke.minimum <= config.limits.stroke_min < config.limits.stroke_max <= config.stroke.maximum


def test_a_file_overrides_a_subset(tmp_path):
    path = tmp_path / "fw.yaml"
    path.write_text("actuator: ballscrew\ncontrol:\n  kaff: 0.002\nlimits:\n  e2e_error_limit: 4\n")
    config = load_firmware_config(path)
    assert config.actuator == "ballscrew" and config.control.kaff == 0.002
    assert config.limits.e2e_error_limit == 4
    assert config.control.kp == default_config().control.kp
    assert config.leg_rated_velocity == config.ballscrew.rated_velocity


@pytest.mark.parametrize("data, message", [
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
])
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
