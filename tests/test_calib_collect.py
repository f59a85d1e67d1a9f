"""stewart-calib collect: resumable bookkeeping, and end to end in simulation:
collect -> fit -> the sim's open-loop error drops by >= 90 %."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from calibration.cli import DESCRIPTION as CALIB_DESCRIPTION
from calibration.cli import main
from calibration.collect import (
    collect_columns,
    completed_rows,
    mean_image_points,
    read_collection,
    row,
    write_collection,
)
from calibration.commands import COMMANDS as CALIB_COMMANDS
from calibration.dataset import image_columns, read_bundle_dataset
from calibration.evaluate import open_loop_error
from calibration.rig import true_geometry, vision_rate
from harness.processes import run_module
from host.geometry import load_geometry, save_geometry
from host.sim.rig import perturbed_geometry
from host.sim.world import load_world
from stewart_common.cli import build_parser
from stewart_common.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = load_geometry(ROOT / "examples" / "paper-rig.yaml")
FAST = ("--poses", "30", "--settle", "0.3", "--measure", "0.1")


def _images(k: int) -> np.ndarray:
    """(2, 3, 2) image points of pose k, marker 2 unseen in the right camera."""
    points = 100.0 + k + np.arange(12.0).reshape(2, 3, 2)
    points[1, 1] = np.nan
    return points


def test_completed_rows_follow_the_plan_and_reject_another_plan(tmp_path):
    plan = np.random.default_rng(0).uniform(-0.1, 0.1, (30, 6))
    table = np.array([row(k, plan[k], np.zeros(6), plan[k], 5, _images(k)) for k in (7, 2, 11)])
    write_collection(tmp_path / "D.csv", table, 3)
    again = read_collection(tmp_path / "D.csv", 3)
    assert list(again[:, collect_columns(3).index("pose")]) == [2, 7, 11]  # written in plan order
    assert list(completed_rows(plan, again, "D.csv")) == [2, 7, 11]
    other = plan.copy()
    other[7, 0] += 1e-6
    with pytest.raises(InputError, match="line 3: pose 7 is not pose 7 of this plan"):
        completed_rows(other, again, "D.csv")
    with pytest.raises(InputError, match="appears twice"):
        completed_rows(plan, np.vstack((again, again[:1])), "D.csv")
    assert read_collection(tmp_path / "missing.csv", 3) is None


def test_collection_file_writes_counts_as_integers_and_unseen_markers_as_nan(tmp_path):
    plan = np.random.default_rng(1).uniform(-0.1, 0.1, (30, 6))
    write_collection(tmp_path / "D.csv", np.array([row(4, plan[4], np.zeros(6), plan[4], 25, _images(4))]), 3)
    header, line = (tmp_path / "D.csv").read_text().splitlines()
    cells = dict(zip(header.split(","), line.split(",")))
    assert cells["pose"] == "4" and cells["measurements"] == "25"
    assert cells["m2_right_u"] == cells["m2_right_v"] == "nan" and float(cells["m1_left_u"]) == 104.0
    assert header.split(",")[-12:] == list(image_columns(3))
    data = read_bundle_dataset(tmp_path / "D.csv", 3, (768, 576))  # what `bundle` reads
    assert np.array_equal(data.image_points[0], _images(4), equal_nan=True)


def test_image_points_are_averaged_per_marker_over_the_frames_that_found_it():
    first, second = _images(0), _images(2)
    second[0, 0] = np.nan  # marker 1 lost in the left image of the second frame
    mean = mean_image_points([SimpleNamespace(image_points=first), SimpleNamespace(image_points=second)], 3)
    assert np.allclose(mean[0, 0], first[0, 0]) and np.allclose(mean[0, 2], first[0, 2] + 1.0)
    assert np.all(np.isnan(mean[1, 1]))


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    folder = tmp_path_factory.mktemp("collect")
    truth = perturbed_geometry(NOMINAL, 3)
    save_geometry(truth, folder / "true.yaml")
    result = run_module(
        "calibration",
        "collect",
        "--sim",
        str(folder / "true.yaml"),
        "--geometry",
        "examples/paper-rig.yaml",
        "--cameras",
        "examples/paper-cameras.yaml",
        "--out",
        str(folder / "D.csv"),
        *FAST,
        "--json",
    )
    assert result.returncode == 0, result.stderr
    return folder, truth, json.loads(result.stdout)


@pytest.mark.slow
def test_collect_then_fit_cuts_the_open_loop_error_by_90_percent(collected, tmp_path):
    folder, truth, summary = collected
    assert summary == {"rows": 30, "collected": 30, "skipped": [], "out": str(folder / "D.csv")}
    images = read_bundle_dataset(folder / "D.csv", 3, (768, 576)).image_points
    assert np.isfinite(images).all()  # every marker seen in both images at every pose
    fitted_file = tmp_path / "fitted.yaml"
    fit = run_module(
        "calibration",
        "geometry",
        "--nominal",
        "examples/paper-rig.yaml",
        "--data",
        str(folder / "D.csv"),
        "--out",
        str(fitted_file),
        "--json",
    )
    assert fit.returncode == 0, fit.stderr
    report = json.loads(fit.stdout)
    assert report["rms_after"] < 0.1e-3 < 1e-3 < report["rms_before"]
    before = open_loop_error(NOMINAL, truth, duration=10.0)
    after = open_loop_error(load_geometry(fitted_file), truth, duration=10.0)
    assert np.all(after <= 0.1 * before), (before, after)


@pytest.mark.slow  # the module fixture it shares is a whole simulated run
def test_collect_resumes_with_the_missing_poses_only(collected, tmp_path):
    folder, _, _ = collected
    lines = (folder / "D.csv").read_text().splitlines()
    partial = tmp_path / "D.csv"
    partial.write_text("\n".join(lines[:5] + lines[7:]) + "\n")  # poses 5 and 6 lost
    result = run_module(
        "calibration",
        "collect",
        "--sim",
        str(folder / "true.yaml"),
        "--geometry",
        "examples/paper-rig.yaml",
        "--cameras",
        "examples/paper-cameras.yaml",
        "--out",
        str(partial),
        *FAST,
        "--json",
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["collected"] == 2 and "resuming" in result.stderr
    resumed = partial.read_text().splitlines()
    assert len(resumed) == 31 and resumed[:5] == lines[:5] and resumed[7:] == lines[7:]


@pytest.mark.slow  # the module fixture it shares is a whole simulated run
def test_collect_refuses_to_mix_two_plans(collected, tmp_path):
    folder, _, _ = collected
    result = run_module(
        "calibration",
        "collect",
        "--sim",
        str(folder / "true.yaml"),
        "--geometry",
        "examples/paper-rig.yaml",
        "--cameras",
        "examples/paper-cameras.yaml",
        "--out",
        str(folder / "D.csv"),
        *FAST,
        "--seed",
        "1",
    )
    assert result.returncode == 2 and "collected with another plan" in result.stderr
    assert result.stderr.count("\n") == 1


@pytest.mark.parametrize(
    "text", ["garbage,stuff\n", "garbage,stuff\n1,2\n", "s1,s2,s3,s4,s5,s6,x,y,z,alpha,beta,theta\n"]
)
def test_an_existing_file_that_is_not_a_collection_is_refused_and_left_alone(tmp_path, text, capsys):
    """Before, a one-line file of any header counted as an empty collection and was overwritten."""
    out = tmp_path / "D.csv"
    out.write_text(text)
    with pytest.raises(InputError, match="exists and is not a collection file of this rig"):
        read_collection(out, 3)
    assert (
        main(
            [
                "collect",
                "--sim",
                "examples/paper-rig.yaml",
                "--geometry",
                "examples/paper-rig.yaml",
                "--cameras",
                "examples/paper-cameras.yaml",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{out}: exists and is not a collection file" in err, err
    assert out.read_text() == text


@pytest.mark.parametrize(
    "option, value",
    [
        ("--tilt", "nan"),
        ("--tilt", "0"),
        ("--tilt", "2"),
        ("--translation", "-1"),
        ("--translation", "inf"),
        ("--lift", "-0.1"),
        ("--lift", "nan"),
        ("--poses", "100000"),
        ("--poses", "29"),
    ],
)
def test_plan_options_out_of_range_are_one_line_naming_the_option(option, value, capsys):
    assert (
        main(
            [
                "collect",
                "--sim",
                "examples/paper-rig.yaml",
                "--geometry",
                "examples/paper-rig.yaml",
                "--cameras",
                "examples/paper-cameras.yaml",
                "--out",
                "D.csv",
                "--plan-only",
                option,
                value,
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"error: {option}: " in err, err


def _rig_args(*argv):
    return build_parser("stewart-calib", CALIB_DESCRIPTION, CALIB_COMMANDS).parse_args(
        ["collect", "--geometry", "G", "--cameras", "C", "--out", "D.csv", *argv]
    )


@pytest.mark.parametrize(
    "argv, geometry",
    [
        (("--sim", "--true-geometry", "T.yaml"), "T.yaml"),  # the one spelling, as `stewart-host sim`'s
        (("--sim", "T.yaml"), "T.yaml"),  # the older spelling still works
        (("--can", "vcan0"), None),
    ],
)
def test_the_simulated_rig_is_named_by_its_true_geometry(argv, geometry):
    assert true_geometry(_rig_args(*argv)) == geometry


@pytest.mark.parametrize(
    "argv, message",
    [
        (("--sim",), "--sim: needs --true-geometry T"),
        (("--can", "vcan0", "--true-geometry", "T.yaml"), "--true-geometry: only with --sim"),
        (("--sim", "T.yaml", "--true-geometry", "T.yaml"), "give the true geometry once"),
    ],
)
def test_a_simulated_rig_without_one_true_geometry_is_refused(argv, message):
    with pytest.raises(InputError, match=message):
        true_geometry(_rig_args(*argv))


def test_collect_takes_the_camera_rate_of_a_world_as_run_does():
    """The rig options are the host's (host.commands.run): a sim:WORLD camera's rate, not 50 Hz."""
    args = _rig_args("--sim", "--true-geometry", "examples/paper-rig.yaml", "--camera", "sim:paper")
    assert vision_rate(args) == load_world("paper").cameras.rate != 50.0
    assert vision_rate(_rig_args("--can", "vcan0", "--camera", "opencv:0,1")) == 50.0
