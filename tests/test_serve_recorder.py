"""The data recorder (host.serve.recorder in the control process, host.serve.recordings in the
web process): signals named as run's telemetry columns, rows kept for their window at the rate
asked, sent in chunks, put back together, lost rows counted, read back as arrays and JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from host.loop.correction import CorrectionState
from host.serve.recorder import CHUNK_ROWS, COLUMNS, Recorder, columns_of, decimation
from host.serve.recordings import Recordings, page_json
from host.telemetry.csvlog import read_telemetry, recording_csv, telemetry_columns
from stewart_common.errors import InputError, JobError

STATES = ["ENABLED"] * 5 + ["HOMING"]


def test_signals_are_the_telemetry_s_columns_and_groups():
    assert COLUMNS == telemetry_columns(True)
    assert columns_of(None, has_truth=False) == telemetry_columns(False)
    assert columns_of(["measured", "following_error", "state3"], has_truth=False) == (
        ["t_s"]
        + [c for c in COLUMNS if c.startswith("measured_")]
        + [f"following_error_s{i}_m" for i in range(1, 7)]
        + ["state3"]
    )
    assert columns_of(["reported"], True)[1:] == [f"reported_s{i}_m" for i in range(1, 7)]
    assert columns_of(["commanded"], True)[1:] == [
        c for c in COLUMNS if c.startswith("commanded_") and "_s" not in c[9:]
    ]
    with pytest.raises(InputError, match="--signals: desird_x_m: unknown"):
        columns_of(["desird_x_m"], True, field="--signals")
    with pytest.raises(
        InputError, match=r"signals: true: the true pose is known only in simulation \(serve --sim\)"
    ):
        columns_of(["true"], has_truth=False)
    with pytest.raises(InputError, match="expected a list"):
        columns_of("desired", True)


def test_rates_are_the_control_rate_divided_by_a_whole_number():
    assert [decimation(r) for r in (None, 200, 100, 50, 40, 1)] == [1, 1, 2, 4, 5, 200]
    for bad in (30, 0, -1, 400, float("nan"), True):
        with pytest.raises(InputError, match="rate: expected"):
            decimation(bad)


def feed(recorder: Recorder, times) -> None:
    for k, t in enumerate(times):
        measured = np.full(6, k * 1e-6) if k % 4 == 0 else None
        recorder.write(
            t,
            np.full(6, t),
            measured,
            np.full(6, 2 * t),
            np.zeros(6),
            np.full(6, 0.01),
            [0.02] * 6,
            STATES,
            true=np.full(6, t + 1e-6),
            measured_at=t - 0.01 if measured is not None else None,
            following=np.full(6, 1e-6),
            correction_state=CorrectionState(k % 2 == 0, False, False, np.full(6, 3e-6)),
        )


def test_rows_are_kept_for_their_window_at_their_rate_and_sent_in_chunks():
    events = []
    recorder = Recorder(lambda kind, data: events.append((kind, data)), has_truth=True)
    times = np.arange(2000) * 0.005
    everything = recorder.start(None, None, 1.0, 4.0)  # 600 rows
    halves = recorder.start(["desired_x_m", "measured", "state"], 100, 2.0, 2.5)  # 50 rows
    feed(recorder, times)
    assert recorder.active == []
    store = Recordings()
    for kind, data in events:
        assert kind == "recording"
        store.take(data)
    chunks = [d for _, d in events if d["recording"] == everything.number and "first" in d]
    assert [len(c["rows"]) for c in chunks] == [CHUNK_ROWS] * 3 and chunks[1]["first"] == CHUNK_ROWS
    whole = store.get(everything.number)
    assert whole.done and whole.received == whole.taken == 600 and whole.lost == 0 and whole.reason == ""
    data = store.arrays(everything.number)
    np.testing.assert_allclose(data["t_s"], times[200:800])
    np.testing.assert_allclose(data["commanded_theta_rad"], 2 * times[200:800])
    np.testing.assert_allclose(data["true_z_m"], times[200:800] + 1e-6)
    measured = np.isfinite(data["measured_x_m"])
    assert measured.sum() == 150 and np.all(np.isfinite(data["measured_t_s"]) == measured)
    assert list(data["state6"][:2]) == ["HOMING", "HOMING"] and data["following_error_s4_m"][0] == 1e-6
    # the correction's state as the telemetry CSV has it: the residual and the limited flags
    assert np.all(data["residual_beta_rad"] == 3e-6) and np.all(data["limited_rotation"] == 0)
    assert list(data["limited_translation"][:4]) == [1.0, 0.0, 1.0, 0.0]
    half = store.arrays(halves.number)
    assert list(half) == [
        "t_s",
        "desired_x_m",
        *[c for c in COLUMNS if c.startswith("measured")],
        *[f"state{i}" for i in range(1, 7)],
    ]
    np.testing.assert_allclose(np.diff(half["t_s"]), 0.01)
    assert len(half["t_s"]) == 50 and store.get(halves.number).cycles == 100

    # what the API sends: strict JSON (NaN as null), node states by name, every value as it is
    page = store.page(everything.number, 0, 600)
    sent = json.loads(page_json(page))
    assert sent == page and sent["data"]["measured_x_m"].count(None) == 450
    assert sent["data"]["state6"][0] == "HOMING" and sent["data"]["t_s"] == list(times[200:800])


def test_a_chunk_that_never_came_counts_as_lost_and_a_stop_says_why():
    events = []
    recorder = Recorder(lambda kind, data: events.append(data), has_truth=False)
    recording = recorder.start(["desired_x_m"], None, 0.0, 10.0)
    feed(recorder, np.arange(700) * 0.005)
    recorder.stop_all("platform fault: node 3: ENCODER")
    store = Recordings()
    for data in events:
        if data.get("first") != CHUNK_ROWS:  # the second chunk is lost on the way
            store.take(data)
    found = store.get(recording.number)
    assert found.done and found.taken == 700 and found.received == 500 and found.lost == CHUNK_ROWS
    assert found.reason == "platform fault: node 3: ENCODER"
    page = store.page(recording.number, 490, 100)
    assert page["first"] == 490 and len(page["data"]["t_s"]) == 10 and page["rows"] == 500
    assert page["lost"] == CHUNK_ROWS and page["data"]["t_s"][-1] == 699 * 0.005
    json.dumps(page, allow_nan=False)  # NaN goes as null: strict JSON
    with pytest.raises(InputError, match="no recording 99"):
        store.get(99)


def test_waiting_for_a_recording_that_does_not_end_fails_in_time():
    store = Recordings()
    store.take({"recording": 1, "columns": ["t_s"], "rate": 200.0, "start": 0.0, "end": 1.0, "begin": True})
    with pytest.raises(JobError, match=r"recording 1: not complete after 0\.1 s"):
        store.wait(1, 0.1)


def test_a_recording_s_csv_is_read_back_as_telemetry(tmp_path):
    events = []
    recorder = Recorder(lambda kind, data: events.append(data), has_truth=True)
    recording = recorder.start(None, None, 0.0, 1.0)
    feed(recorder, np.arange(300) * 0.005)
    store = Recordings()
    for data in events:
        store.take(data)
    data = store.arrays(recording.number)
    path = tmp_path / "r.csv"
    path.write_text(recording_csv(data))
    back = read_telemetry(path)
    for name, values in data.items():
        if name.startswith("state"):
            assert list(back[name]) == list(values)
        else:
            np.testing.assert_array_equal(back[name], values)  # every bit, NaN where no measurement
