"""stewart-study's parts: the study file's checks, the seeds, one sample against `stewart-host
sim`, the results file, the summary's statistics (hypothesis) and the command's bad input."""

from __future__ import annotations

import ctypes
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.processes import REPO, run_module
from host.cli import main as host
from stewart_common.errors import InputError
from stewart_study.cli import main as study
from stewart_study.executors import DaskCluster
from stewart_study.results import ResultsFile, read_rows
from stewart_study.sample import draw, load_setup, run_sample, sample_seed
from stewart_study.spec import load_spec
from stewart_study.summary import first_order_index, numeric_bins, standardized_coefficients, summarize


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


SPEC = """\
world: ideal
duration: 7.0
samples: 3
seed: 11
parameters:
  joint_tolerance: {uniform: [0.0, 0.002]}
  rate: {choice: [25.0, 50.0]}
  latency: 0.01
"""


@pytest.mark.parametrize(
    "change, message",
    [
        ({"samplse": 3}, "samplse: unknown key (did you mean 'samples'?"),
        (
            {"parameters": {"joint_tolerence": 0.001}},
            "parameters.joint_tolerence: unknown key (did you mean 'joint_tolerance'?",
        ),
        ({"parameters": {"rate": {"uniform": [50.0, 10.0]}}}, "parameters.rate.uniform: expected low < high"),
        ({"parameters": {"rate": {"normal": [50.0, 1.0]}}}, "parameters.rate.normal: unknown key"),
        (
            {"parameters": {"principal_point": {"uniform": [0, 50]}}},
            "parameters.principal_point.uniform: must be in [0, 20] px",
        ),
        ({"parameters": {"commissioning": {"uniform": [0, 1]}}}, "commissioning takes a value or a choice"),
        ({"parameters": {"commissioning": "bundle"}}, "expected one of none, board, board+bundle"),
        ({"parameters": {"marker_layout": {"choice": ["missing.yaml"]}}}, "missing.yaml: file not found"),
        (
            {"parameters": {"skew": 0.004, "latency": {"uniform": [0.0, 0.1]}}},
            "parameters.latency: must be >= exposure/2 + skew",
        ),
        ({"samples": 0}, "samples: expected a whole number in [1, 1000000], got 0"),
        ({"duration": -1}, "duration: must be in (0, 3600] s"),
        ({"calibration": {"poses": 10}}, "calibration.poses: expected a whole number in [30, 200]"),
        ({"world": "nowhere.yaml"}, "nowhere.yaml: file not found"),
    ],
)
def test_a_bad_study_file_is_one_line_naming_the_field(tmp_path, change, message):
    path = write(tmp_path / "s.yaml", yaml.safe_dump({**yaml.safe_load(SPEC), **change}))
    with pytest.raises(InputError) as raised:
        load_spec(path)
    assert message in str(raised.value) and "\n" not in str(raised.value)


def test_too_short_a_duration_is_named_before_any_sample(tmp_path):
    spec = load_spec(write(tmp_path / "s.yaml", SPEC.replace("duration: 7.0", "duration: 1.0")))
    with pytest.raises(InputError, match=r"s.yaml: duration 1: .*"):
        load_setup(spec)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**63 - 1), st.integers(0, 50), st.integers(1, 20))
def test_sample_k_has_the_seed_numpy_spawns_for_it(master, k, extra):
    spawned = np.random.SeedSequence(master).spawn(k + extra)[k]
    assert sample_seed(master, k).generate_state(4).tolist() == spawned.generate_state(4).tolist()


def test_a_sample_draws_its_values_within_the_distributions_whatever_the_order(tmp_path):
    setup = load_setup(load_spec(write(tmp_path / "s.yaml", SPEC)))
    forwards = [draw(setup, k) for k in range(20)]
    assert [draw(setup, k) for k in reversed(range(20))] == forwards[::-1]
    assert all(
        0 <= values["joint_tolerance"] <= 0.002 and values["rate"] in (25.0, 50.0) for values, _ in forwards
    )
    assert {values["rate"] for values, _ in forwards} == {25.0, 50.0}
    assert all(values["latency"] == 0.01 for values, _ in forwards)
    assert len({seed for _, seed in forwards}) == 20


@pytest.mark.slow
def test_a_sample_that_varies_nothing_is_stewart_host_sim_with_its_seed(tmp_path, capsys):
    """The sample's rig is the world's rig of the sample's seed, and its errors Table 1's."""
    spec = load_spec(
        write(tmp_path / "s.yaml", "world: lab\nduration: 7.0\nsamples: 1\nseed: 5\nparameters: {}\n")
    )
    row = run_sample(load_setup(spec), 0)
    assert row["failed"] == "" and row["frame"] == "truth"
    argv = ["sim", "--world", "lab", "--seed", str(row["seed"]), "--duration", "7", "--no-plots", "--json"]
    assert host([*argv, "--out", str(tmp_path / "runs")]) == 0
    printed = json.loads(capsys.readouterr().out)
    for run in ("open", "closed"):
        assert [row[f"{run}_{axis}"] for axis in printed[f"{run}_loop"]] == list(
            printed[f"{run}_loop"].values()
        )
        assert row[f"{run}_3d"] == printed[f"{run}_loop_translation_3d"]
    assert row["measurements"] > 0
    limited = printed["correction"]["limited_s"]
    assert (row["limited_translation_s"], row["limited_rotation_s"]) == (
        limited["translation"],
        limited["rotation"],
    )


def test_the_results_file_keeps_complete_rows_and_resumes_only_its_own_study(tmp_path):
    columns, spec = ("sample", "seed", "closed_x", "failed"), {"seed": 1}
    with ResultsFile(tmp_path, columns, spec, resume=False) as results:
        for k in (2, 0):
            results.append({"sample": k, "seed": 10 + k, "closed_x": 1e-4 / 3, "failed": ""})
    with (tmp_path / "results.csv").open("a") as handle:
        handle.write("1,11,0.00")  # killed while writing a row
    with pytest.raises(InputError, match=r"exists .*--resume"):
        ResultsFile(tmp_path, columns, spec, resume=False)
    with pytest.raises(InputError, match=r"spec\.json: not this study's spec"):
        ResultsFile(tmp_path, columns, {"seed": 2}, resume=True)
    with ResultsFile(tmp_path, columns, spec, resume=True) as results:
        assert results.done == {0, 2}
        results.append({"sample": 1, "seed": 11, "closed_x": math.nan, "failed": "vision lost, a"})
    header, rows = read_rows(tmp_path / "results.csv")
    assert tuple(header) == columns and [row["sample"] for row in rows] == ["2", "0", "1"]
    assert float(rows[0]["closed_x"]) == 1e-4 / 3  # bit for bit
    assert rows[2]["failed"] == "vision lost, a"


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=2, max_size=4),
    st.integers(0, 2**32 - 1),
)
def test_standardized_coefficients_of_a_linear_error_are_its_scaled_slopes(slopes, seed):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, rng.uniform(0.5, 5, len(slopes)), (200, len(slopes)))
    y = X @ np.array(slopes) + 7.0
    src, r2 = standardized_coefficients(X, y)
    if y.std() > 1e-9:
        assert np.allclose(src, np.array(slopes) * X.std(axis=0) / y.std(), atol=1e-7)
        assert r2 == pytest.approx(1.0)
        # R² is the sum of each coefficient times its parameter's correlation with the error
        correlations = [np.corrcoef(column, y)[0, 1] for column in X.T]
        assert float(np.dot(src, correlations)) == pytest.approx(r2)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 5))
def test_the_first_order_index_finds_the_parameter_an_error_depends_on(seed, levels):
    rng = np.random.default_rng(seed)
    n = 400
    categorical = rng.integers(levels, size=n)
    unrelated = rng.uniform(size=n)
    y = np.array([0.0, 3.0, -2.0, 5.0, 1.0])[categorical] + rng.normal(0, 0.1, n)
    assert first_order_index(categorical, y) > 0.95
    assert first_order_index(numeric_bins(unrelated), y) < 0.1  # its noise: about 0.015 (sd)
    assert first_order_index(categorical, np.full(n, 2.0)) == 0.0


def test_the_summary_reads_percentiles_and_sensitivity_off_the_rows():
    rng = np.random.default_rng(4)
    rows = []
    for k in range(300):
        a, b = rng.uniform(0, 1), rng.uniform(0, 1)
        error = 2e-4 * a + 1e-5 * b
        row = {
            "sample": str(k),
            "a": repr(a),
            "b": repr(b),
            "layout": "x.yaml" if k % 2 else "y.yaml",
            "limited_translation_s": "0.25" if k % 10 == 0 else "0.0",
            "limited_rotation_s": "0.5" if k % 15 == 0 else "0.0",
            "failed": "",
        }
        row.update({name: repr(error) for name in ("closed_3d", "open_3d")})
        row.update(
            {
                f"{run}_{axis}": repr(error)
                for run in ("open", "closed")
                for axis in ("x", "y", "z", "alpha", "beta", "theta")
            }
        )
        rows.append(row)
    rows.append({**rows[0], "sample": "300", "closed_3d": "nan", "failed": "vision lost"})
    summary = summarize(rows, {"a": False, "b": False, "layout": True})
    assert (summary["samples"], summary["completed"], summary["failed"]) == (301, 300, 1)
    assert summary["limited"] == 30 + 20 - 10  # every 10th, every 15th, counted once when both
    errors = np.array([float(row["closed_3d"]) for row in rows[:300]])
    cell = summary["percentiles"]["closed_3d"]
    assert cell == {"p50": np.percentile(errors, 50), "p95": np.percentile(errors, 95), "worst": errors.max()}
    sensitivity = summary["sensitivity"]["closed_3d"]
    assert sensitivity["a"]["src"] > 0.99 and abs(sensitivity["b"]["src"]) < 0.06
    assert sensitivity["a"]["first_order"] > 0.9 and sensitivity["layout"]["first_order"] < 0.02
    assert sensitivity["layout"]["src"] is None and sensitivity["r2"] == pytest.approx(1.0)


MMAPPED_MEGABYTES = """
import ctypes
from stewart_study.executors import heap_for_large_arrays

class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MallInfo2
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]

def mmapped_while_held():
    counts = []
    for _ in range(3):  # the first is mmapped by any glibc; a free then raises the dynamic threshold
        block = libc.malloc(1 << 20)
        counts.append(libc.mallinfo2().hblks)
        libc.free(block)
    return [count - libc.mallinfo2().hblks for count in counts]

print(mmapped_while_held(), end=" ")
heap_for_large_arrays()
print(mmapped_while_held())
"""


@pytest.mark.skipif(not hasattr(ctypes.CDLL(None), "mallinfo2"), reason="glibc's allocator (mallinfo2)")
def test_a_dask_nannys_malloc_setting_no_longer_mmaps_every_large_array():
    """A Dask nanny starts its worker with MALLOC_TRIM_THRESHOLD_=65536, which turns glibc's
    dynamic mmap threshold off: every block of 1 MiB is mmapped anew (a lab sample 2.4x the
    CPU). heap_for_large_arrays, run before each sample in a worker, keeps them on the heap."""
    done = subprocess.run(
        [sys.executable, "-c", MMAPPED_MEGABYTES],
        env=dict(os.environ, MALLOC_TRIM_THRESHOLD_="65536", PYTHONPATH=str(REPO)),
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.split(" [") == ["[1, 1, 1]", "0, 0, 0]\n"], done.stdout


def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(DaskCluster, "connect_timeout", 1.0)  # nothing listens there: no need to wait 10 s
    path = write(tmp_path / "s.yaml", SPEC)
    done = run_module("stewart_study", str(path), "--out", str(tmp_path / "o"), "--samples", "-3")
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        "stewart-study: error: --samples: expected a whole number in [1, 1000000], got -3"
    ]
    done = run_module("stewart_study", str(path), "--out", str(path), "--workers", "1")
    assert done.returncode == 2 and "--out: " in done.stderr and "exists and is not a folder" in done.stderr
    done = run_module("stewart_study", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o"))
    assert (
        done.returncode == 2
        and done.stderr.strip() == f"stewart-study: error: {tmp_path / 'none.yaml'}: file not found"
    )
    with pytest.raises(SystemExit) as usage:  # argparse: --workers and --scheduler exclude each other
        study([str(path), "--out", str(tmp_path / "o"), "--workers", "1", "--scheduler", "tcp://127.0.0.1:1"])
    assert usage.value.code == 2
    assert study([str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "cannot reach the scheduler" in capsys.readouterr().err
    assert not (tmp_path / "o" / "results.csv").exists()
