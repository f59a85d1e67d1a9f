"""A short soak (harness.soak): no unhandled exception, no lost telemetry row, no bad CRC accepted."""

from __future__ import annotations

import pytest

from harness.soak import soak


@pytest.mark.slow
def test_soak_short_has_no_unhandled_exception_and_no_lost_row(tmp_path):
    report = soak(6000, seed=11, directory=tmp_path, trace_memory=False)
    assert report.cycles >= 6000
    assert report.unhandled == []
    assert report.telemetry_rows == report.telemetry_expected
    assert report.bad_crc_accepted == 0
    assert report.stops >= 3  # the injected faults did stop the platform
