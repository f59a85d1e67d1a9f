"""The C firmware for its target (make -C firmware target, qemu-check): it builds for the
STM32G474 with -Wall -Wextra -Werror and fits its flash and RAM; on an emulated Cortex-M4
(QEMU mps2-an386) the single-precision core plays the differential test's vectors within the
float32 tolerances, and the check fails when one expected value is changed. These need Debian's
gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm (.ci/run installs them) and
fail, not skip, without them."""

from __future__ import annotations

import re

import pytest

from harness import vectors
from harness.processes import make_firmware

FLASH, RAM = 512 * 1024, 96 * 1024  # STM32G474RE: flash, SRAM1 + SRAM2


def _make(build, *targets, **variables):
    try:
        return make_firmware(build, *targets, *(f"{k}={v}" for k, v in variables.items()))
    except RuntimeError as exc:
        pytest.fail(str(exc))


@pytest.mark.slow
def test_the_target_builds_and_fits_the_microcontroller(tmp_path):
    done = _make(tmp_path, "target")
    flash, ram = map(int, re.search(r"flash (\d+) bytes, RAM (\d+) bytes", done.stdout).groups())
    assert 0 < flash < FLASH and 0 < ram < RAM, done.stdout


@pytest.mark.slow
def test_the_core_on_an_emulated_cortex_m4_agrees_with_the_reference(tmp_path):
    done = _make(tmp_path, "qemu-check")
    summary = re.search(r"qemu-check: (\d+) events of (\d+) streams, (\d+) mismatching", done.stdout)
    assert summary is not None, done.stdout
    events, streams, mismatching = map(int, summary.groups())
    assert mismatching == 0 and streams == 13 and events > 10_000, done.stdout


@pytest.mark.slow
def test_the_emulated_check_fails_on_one_changed_value(tmp_path):
    path = tmp_path / "vectors.c"
    vectors.main([str(path), "2", "60"])
    text = path.read_text()
    # the first step whose reference drives the actuator (flags 1: encoder ok, no hold): +0.5
    step = re.compile(r"\{1, 0, 0, 0, \{0\}, 0, (-?\d+), 1, (-?[\d.e+-]+)f,")
    match = step.search(text)
    assert match is not None
    changed = text[: match.start(2)] + repr(float(match.group(2)) + 0.5) + text[match.end(2) :]
    path.write_text(changed)
    with pytest.raises(RuntimeError, match="1 mismatching"):
        make_firmware(tmp_path / "build", "qemu-check", f"VECTORS={path}")
