"""Simulated link microcontrollers: the firmware of each leg, reproduced in Python.

`FirmwareRuntime(bus, node_ids, clock, config, seed, initial_extensions, engine)` hosts nodes
on a python-can bus, their logic in Python or in the C firmware (see firmware_sim/runtime.py); `load_firmware_config(path)` reads a YAML of
overrides on the packaged defaults (firmware_sim/defaults.yaml).
"""

from firmware_sim.config import (
    FirmwareConfig,
    config_from_dict,
    default_config,
    load_firmware_config,
)
from firmware_sim.runtime import FirmwareRuntime

__all__ = ["FirmwareConfig", "FirmwareRuntime", "config_from_dict", "default_config", "load_firmware_config"]
