"""stewart-study on its two executors, as a user runs it: local worker processes and a real
Dask cluster on 127.0.0.1 (a scheduler and two workers started by the test, stopped after).
The same samples give the same rows bit for bit on both; a worker killed mid-study loses no
sample and duplicates none; SIGINT keeps the finished samples and --resume runs the rest.
Short: three samples of the trajectory in 7 s."""

from __future__ import annotations

import json
import signal
import time

import pytest

from harness.daskcluster import dask_cluster
from harness.processes import run_module, start_module
from stewart_study.results import read_rows

pytestmark = pytest.mark.slow  # whole simulations in worker processes and a Dask cluster

SPEC = """\
world: lab
duration: 7.0
samples: 3
seed: 29
parameters:
  joint_tolerance: {uniform: [0.0, 0.002]}
  principal_point: {uniform: [0.0, 0.5]}
  latency: {uniform: [0.005, 0.04]}
"""
TIMEOUT = 900.0  # s: three samples on two busy cores


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "study.yaml"
    path.write_text(SPEC, encoding="utf-8")
    return path


def metrics(out) -> dict:
    """sample -> its row without the run time (the only column that depends on the machine)."""
    _, rows = read_rows(out / "results.csv")
    assert len(rows) == len({row["sample"] for row in rows}), "a sample written twice"
    return {row["sample"]: {k: v for k, v in row.items() if k != "run_time_s"} for row in rows}


@pytest.fixture(scope="module")
def local(spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    done = run_module("stewart_study", str(spec), "--out", str(out), "--workers", "2", timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    return metrics(out)


def wait_for_rows(path, count: int, process) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not path.exists() or len(path.read_text().splitlines()) < count + 1:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no sample finished"
        time.sleep(0.2)


def test_local_workers_run_every_sample_once(local):
    assert sorted(local) == ["0", "1", "2"]
    assert all(row["failed"] == "" and float(row["closed_3d"]) > 0 for row in local.values())


def test_a_dask_cluster_gives_the_local_rows_bit_for_bit_though_a_worker_is_killed(spec, local, tmp_path):
    """One cluster run shows both: its rows are the local workers' bit for bit, and the sample
    a killed worker held is run again elsewhere, not lost and not written twice."""
    with dask_cluster(2) as cluster:
        study = start_module(
            "stewart_study", str(spec), "--out", str(tmp_path), "--scheduler", cluster.address, "--json"
        )
        wait_for_rows(tmp_path / "results.csv", 1, study)  # two to go: both workers have one
        cluster.kill_worker(0)
        out, err = study.communicate(timeout=TIMEOUT)
    assert study.returncode == 0, err
    assert metrics(tmp_path) == local
    summary = json.loads(out)
    assert summary["completed"] == 3 and summary == json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["plots"]) == {"histograms.png", "error_vs_parameters.png"}


def test_sigint_keeps_the_finished_samples_and_resume_runs_the_rest(spec, local, tmp_path):
    study = start_module("stewart_study", str(spec), "--out", str(tmp_path), "--workers", "2")
    wait_for_rows(tmp_path / "results.csv", 1, study)
    study.send_signal(signal.SIGINT)
    _, err = study.communicate(timeout=120)  # returns once the workers, which share its stderr, are gone
    assert study.returncode == 130 and "Traceback" not in err, err
    assert "stewart-study: interrupted: " in err and "(--resume runs the others)" in err
    kept = metrics(tmp_path)
    assert 1 <= len(kept) < 3 and all(local[k] == row for k, row in kept.items())
    assert json.loads((tmp_path / "summary.json").read_text())["completed"] == len(kept)
    done = run_module(
        "stewart_study", str(spec), "--out", str(tmp_path), "--workers", "2", "--resume", timeout=TIMEOUT
    )
    assert done.returncode == 0, done.stderr
    assert f"{3 - len(kept)} of 3 samples to run" in done.stderr
    assert metrics(tmp_path) == local
