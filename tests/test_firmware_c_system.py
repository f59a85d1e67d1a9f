"""The C engine in the whole system, lockstep: every row of the fault matrix and a
`stewart-host sim` run give what the Python engine gives, figure for figure (the double build
computes what firmware_sim computes, so a deterministic simulation on it is the same run).
The real-time bench runs on both engines in tests/test_bench_multiprocess.py."""

from __future__ import annotations

import dataclasses
import json

import pytest

from harness.matrix import scenarios
from harness.processes import run_module

#: What differs by engine: the CRC oracle counts the Python codec's decodes, and with the C
#: engine the nodes decode in C.
ENGINE_SPECIFIC = ("protected frames decoded",)
PYTHON, C = scenarios(quick=True), dict(scenarios(quick=True, engine="c"))


@pytest.mark.slow
@pytest.mark.parametrize("name, python_row", PYTHON, ids=[name for name, _ in PYTHON])
def test_every_fault_matrix_row_is_the_same_on_the_c(c_library, name, python_row):
    expected, got = dataclasses.asdict(python_row()), dataclasses.asdict(C[name]())
    for row in (expected, got):
        for key in ENGINE_SPECIFIC:
            row["extra"].pop(key, None)
    assert got == expected


@pytest.mark.slow
def test_stewart_host_sim_gives_the_same_table_on_the_c(c_library, tmp_path):
    tables = {}
    for engine in ("python", "c"):
        done = run_module(
            "host",
            "sim",
            "--engine",
            engine,
            "--duration",
            "10",
            "--world",
            "ideal",
            "--no-plots",
            "--json",
            "--out",
            str(tmp_path / engine),
            timeout=600,
        )
        assert done.returncode == 0, done.stderr
        tables[engine] = {
            key: value
            for key, value in json.loads(done.stdout).items()
            if key not in ("run_directory", "wall_time_s")
        }
    assert tables["c"] == tables["python"]
    assert tables["c"]["closed_loop"]["x"] < tables["c"]["open_loop"]["x"]
