"""The rotated logs of `serve`: new parts after a number of rows or frames, only the newest kept."""

from __future__ import annotations

import can
import numpy as np

from host.telemetry.csvlog import read_telemetry
from host.telemetry.rotation import RotatingCanLog, RotatingTelemetry


def test_telemetry_parts_rotate_and_the_oldest_go(tmp_path):
    log = RotatingTelemetry(tmp_path, part_rows=10, keep=3)
    for k in range(45):
        log.write(k * 0.005, np.zeros(6), None, np.zeros(6), np.zeros(6), np.zeros(6), None, ["ENABLED"] * 6)
    log.close()
    assert log.rows == 45
    assert sorted(p.name for p in tmp_path.glob("telemetry-*.csv")) == [
        "telemetry-0003.csv",
        "telemetry-0004.csv",
        "telemetry-0005.csv",
    ]
    assert len(read_telemetry(tmp_path / "telemetry-0004.csv")["t_s"]) == 10
    assert len(read_telemetry(tmp_path / "telemetry-0005.csv")["t_s"]) == 5


def test_can_log_parts_rotate_and_stay_readable(tmp_path):
    log = RotatingCanLog(tmp_path, part_frames=4, keep=2)
    for k in range(10):
        log.on_message_received(can.Message(arbitration_id=0x80, data=[k], timestamp=float(k)))
    log.stop()
    assert sorted(p.name for p in tmp_path.glob("can-*.log")) == ["can-0002.log", "can-0003.log"]
    frames = list(can.LogReader(str(tmp_path / "can-0002.log")))
    assert [f.data[0] for f in frames] == [4, 5, 6, 7]
