"""Table 1: the paper's metric, checked against the paper's own figures."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from host.kinematics import POSE_AXES
from host.sim.table1 import PAPER_TABLE1, aggregates, format_table1, table1
from stewart_common.errors import InputError

#: the paper prints mm for translation, rad for rotation; SI here
TO_SI = np.r_[1e-3, 1e-3, 1e-3, 1.0, 1.0, 1.0]
PAPER_OPEN = np.array([PAPER_TABLE1["open_loop"][a] for a in POSE_AXES]) * TO_SI
PAPER_CLOSED = np.array([PAPER_TABLE1["closed_loop"][a] for a in POSE_AXES]) * TO_SI
PAPER_DELTA = np.array([PAPER_TABLE1["improvement"][a] for a in POSE_AXES])


def signed_samples(magnitudes, count):
    """Errors of the given magnitudes per axis, alternating in sign."""
    signs = np.where(np.arange(count) % 2 == 0, 1.0, -1.0)[:, None]
    return signs * magnitudes


def test_paper_errors_give_the_papers_consistent_deltas():
    table = table1(signed_samples(PAPER_OPEN, 40), signed_samples(PAPER_CLOSED, 30))
    np.testing.assert_allclose(table.open_errors, PAPER_OPEN, rtol=1e-12)
    np.testing.assert_allclose(table.closed_errors, PAPER_CLOSED, rtol=1e-12)
    # x, y, z, alpha follow from the printed e columns to the printed 5 digits
    np.testing.assert_allclose(table.improvement[:4], PAPER_DELTA[:4], atol=1e-5)
    assert table.translation == pytest.approx(PAPER_TABLE1["translation"], abs=1e-5)
    assert table.translation_3d == pytest.approx(PAPER_TABLE1["translation_3d"], abs=1e-5)
    # beta and theta do not follow from the paper's own e columns (see the module docstring)
    assert table.improvement[4] == pytest.approx(1 - 0.00261 / 0.00552)
    assert table.improvement[5] == pytest.approx(1 - 0.00586 / 0.00503)
    assert table.improvement[5] < 0
    # the printed beta delta is what e^o = 0.00503 would give
    assert 1 - 0.00261 / 0.00503 == pytest.approx(PAPER_DELTA[4], abs=1e-5)


def test_aggregates_of_the_papers_delta_column_match_its_summary():
    found = aggregates(PAPER_DELTA)
    assert found["translation"] == pytest.approx(PAPER_TABLE1["translation"], abs=1e-5)
    assert found["rotation"] == pytest.approx(PAPER_TABLE1["rotation"], abs=1e-5)
    assert found["overall"] == pytest.approx(PAPER_TABLE1["overall"], abs=1e-5)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    scale=st.floats(0.01, 0.99),
    noise=st.lists(st.floats(0.1, 10.0), min_size=6, max_size=6),
)
def test_improvement_is_one_minus_the_error_ratio(scale, noise):
    rng = np.random.default_rng(1)
    opened = rng.normal(size=(200, 6)) * np.asarray(noise) * 1e-3
    table = table1(opened, opened * scale)
    np.testing.assert_allclose(table.improvement, 1 - scale, rtol=1e-9)
    assert table.translation_3d == pytest.approx(1 - scale, rel=1e-9)
    assert table.overall == pytest.approx(1 - scale, rel=1e-9)


def test_json_is_the_design_sim_schema():
    table = table1(signed_samples(PAPER_OPEN, 4), signed_samples(PAPER_OPEN * 0.01, 4))
    data = json.loads(json.dumps(table.to_json(), allow_nan=False))
    for key in ("open_loop", "closed_loop", "improvement"):
        assert list(data[key]) == list(POSE_AXES)
    assert data["open_loop"]["x"] == pytest.approx(3.00444e-3)
    assert data["improvement"]["x"] == pytest.approx(0.99)
    for key in (
        "improvement_translation",
        "improvement_rotation",
        "improvement_translation_3d",
        "improvement_overall",
    ):
        assert data[key] == pytest.approx(0.99)
    assert data["samples"] == {"open_loop": 4, "closed_loop": 4}


def test_zero_open_loop_error_gives_null_not_nan():
    opened = np.zeros((3, 6))
    opened[:, 0] = 1e-3
    data = table1(opened, opened * 0.5).to_json()
    assert data["improvement"]["x"] == pytest.approx(0.5)
    assert data["improvement"]["y"] is None
    json.dumps(data, allow_nan=False)


def test_format_shows_mm_mrad_and_the_papers_figures():
    text = format_table1(table1(signed_samples(PAPER_OPEN, 2), signed_samples(PAPER_CLOSED, 2)))
    assert "3.004 mm" in text and "2.096 mm" in text
    assert "5.52 mrad" in text and "5.86 mrad" in text
    assert "48.1%" in text and "52.7%" in text and "43.2%" in text and "-16.5%" in text
    assert "35.7%" in text and "30.0%" in text


@pytest.mark.parametrize("bad", [np.zeros((0, 6)), np.zeros((3, 5)), np.full((2, 6), np.nan)])
def test_bad_errors_are_input_errors(bad):
    with pytest.raises(InputError, match="table1: open_errors"):
        table1(bad, np.zeros((2, 6)))
