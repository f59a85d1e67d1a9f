"""common.files' shared readers: numbers as the user wrote them, unknown keys named."""

from __future__ import annotations

import math

import pytest
import yaml
from hypothesis import assume, given
from hypothesis import strategies as st

from common.errors import InputError
from common.files import as_float


@given(st.floats(allow_nan=False, allow_infinity=False),
       st.sampled_from(["{:e}", "{:E}", "{!r}", "{:.0e}", "{:.3g}"]))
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


@pytest.mark.parametrize("text, message", [
    ("fast", "expected a number, got 'fast'"), ("nan", "expected a number, got 'nan'"),
    ("1_000", "expected a number, got '1_000'"), ("0x10", "expected a number, got '0x10'"),
    (" 1", "expected a number, got ' 1'"), ("1e400", "must be finite, got inf"),
])
def test_strings_that_are_not_plain_numbers_stay_refused(text, message):
    with pytest.raises(InputError, match=f"^f.yaml: x: {message}$"):
        as_float(text, "x", "f.yaml")
