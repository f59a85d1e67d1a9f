"""Every long stewart-calib command checks its result file before the work (stewart_common.files.
check_output_file): a missing folder, a directory or an unwritable place is one line naming
the option, not an OSError traceback after the calibration was computed."""

from __future__ import annotations

import pytest

from calibration.cli import main

RIG, CAMERAS = "examples/paper-rig.yaml", "examples/paper-cameras.yaml"
COMMANDS = {
    "stereo": [
        "stereo",
        "--left",
        "none_*.png",
        "--right",
        "none_*.png",
        "--board",
        "9x6",
        "--square",
        "0.03",
    ],
    "geometry": ["geometry", "--nominal", RIG, "--data", "none.csv"],
    "register": ["register", "--cameras", CAMERAS, "--points", "none.csv"],
    "collect": ["collect", "--sim", RIG, "--geometry", RIG, "--cameras", CAMERAS],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize(
    "out, message",
    [
        ("missing/out.yaml", "folder {tmp}/missing does not exist"),
        (".", "is a directory, expected a file"),
        ("/proc/x/out.yaml", "folder /proc/x does not exist"),
        ("/proc/out.yaml", "cannot write in folder /proc"),
    ],
)
def test_a_result_file_that_cannot_be_written_is_refused_before_the_work(
    command, out, message, tmp_path, capsys
):
    path = out if out.startswith("/") else str(tmp_path / out)
    assert main(COMMANDS[command] + ["--out", path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--out: {path}: " in err and message.format(tmp=tmp_path) in err, err


def test_register_checks_the_cameras_file_it_rewrites_in_place(tmp_path, capsys):
    cameras = tmp_path / "missing" / "c.yaml"
    assert main(["register", "--cameras", str(cameras), "--points", "none.csv"]) == 2
    assert f"--cameras: {cameras}: folder" in capsys.readouterr().err
