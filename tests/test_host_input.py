"""Bad input to the stewart-host commands: one line naming the option, the right exit
status, and nothing made or sent."""

from __future__ import annotations

import pytest

from harness.processes import run_module


@pytest.mark.parametrize(
    "args, message",
    [
        (("--duration", "inf"), "--duration: must be a finite number, got inf"),
        (("--duration", "nan"), "--duration: must be a finite number, got nan"),
        (("--duration", "-1"), "--duration: must be in (0, 3600] s"),
        (("--duration", "1e9"), "--duration: must be in (0, 3600] s"),
        (("--duration", "1e-9"), "--duration 1e-09: paper trajectory"),
        (("--duration", "2"), "--duration 2: trajectory: t="),
        (("--vision-latency", "nan"), "--vision-latency: must be a finite number, got nan"),
        (("--vision-latency", "-0.1"), "--vision-latency: must be in [0, 1] s"),
        (("--vision-latency", "5"), "--vision-latency: must be in [0, 1] s"),
        (("--camera-rate", "nan"), "--camera-rate: must be a finite number, got nan"),
        (("--camera-rate", "inf"), "--camera-rate: must be a finite number, got inf"),
        (("--camera-rate", "0"), "--camera-rate: must be in (0, 200] Hz"),
        (("--gain", "nan"), "--gain: must be a finite number, got nan"),
        (("--gain", "2"), "--gain: must be in (0, 1]"),
        (("--max-correction", "0.01"), "--max-correction: expected 2 comma-separated numbers, got 1"),
        (("--max-correction", "a,b"), "--max-correction: expected 2 comma-separated numbers, got 'a,b'"),
        (("--max-correction", "inf,0.01"), "--max-correction: values must be finite"),
        (("--max-correction", "0,0.01"), "--max-correction: translation (m) and rotation (rad) must be > 0"),
        (("--max-correction", "0.01,-1"), "--max-correction: translation (m) and rotation (rad) must be > 0"),
    ],
)
def test_sim_numbers_are_checked_before_the_run_directory_is_made(tmp_path, args, message):
    result = run_module("host", "sim", "--out", str(tmp_path / "runs"), *args)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "runs").exists()
