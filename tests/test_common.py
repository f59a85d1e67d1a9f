"""The shared leaf package: atomic writes that follow the umask, and the CLI dispatcher's
refusal of an unknown sub-command."""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import stat

import pytest

from harness.processes import PAPER_RIG, run_module
from stewart_common.files import atomic_write_text, write_yaml


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_follow_the_umask(tmp_path, mask, mode):
    previous = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "summary.json", "{}\n")
        write_yaml(tmp_path / "rig.yaml", {"a": 1})
        (tmp_path / "plain.txt").write_text("x")
    finally:
        os.umask(previous)
    for name in ("summary.json", "rig.yaml", "plain.txt"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name
    assert (tmp_path / "summary.json").read_text() == "{}\n"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("module, word", [("host", "ikk"), ("calibration", "stero")])
def test_an_unknown_subcommand_is_named_as_such(module, word):
    result = run_module(module, word, "--geometry", "x.yaml")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"unknown command '{word}'" in lines[0] and "Traceback" not in result.stderr


def test_the_default_subcommand_still_takes_options_first():
    result = run_module("host", "--geometry", "x.yaml")
    assert result.returncode == 2 and "stewart-host run: error" in result.stderr


@pytest.mark.parametrize(
    "main, prog",
    [
        ("host.cli", "stewart-host"),
        ("calibration.cli", "stewart-calib"),
        ("firmware_sim.cli", "firmware_sim"),
        ("stewart_common.relay", "stewart-relay"),
        ("stewart_study.cli", "stewart-study"),
    ],
)
def test_every_program_says_its_version(main, prog, capsys):
    """The installed distribution's version (from the git tags, setuptools_scm), for bug reports."""
    with pytest.raises(SystemExit) as stop:
        importlib.import_module(main).main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out == f"{prog} {importlib.metadata.version('stewart-vision-can')}\n"


def test_a_reader_that_went_away_gets_no_traceback():
    """`stewart-host ik ... | head -0`: stdout is a pipe nobody reads."""
    import os
    import subprocess
    import sys

    from harness.processes import PAPER_RIG, REPO

    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        result = subprocess.run(
            [sys.executable, "-m", "host", "ik", "--geometry", str(PAPER_RIG), "--pose", "0,0,0,0,0,0"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
            timeout=60,
            check=False,
        )
    finally:
        os.close(write_end)
    assert result.returncode == 1 and result.stderr == ""


@pytest.mark.parametrize("argv", [["sim", "--seed", "-1"], ["sim", "--seed=x"], ["sim", "--seed", "1.5"]])
def test_a_bad_seed_is_a_usage_error_naming_the_option(argv, capsys):
    from host.cli import main

    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    assert "argument --seed: expected a whole number >= 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    "name, reason", [("missing/out.yaml", "No such file or directory"), (".", "Is a directory")]
)
def test_an_atomic_write_that_cannot_be_done_is_an_input_error_naming_the_path(tmp_path, name, reason):
    from stewart_common.errors import InputError

    path = tmp_path / name
    with pytest.raises(InputError, match=f"^{path}: cannot write: {reason}$"):
        atomic_write_text(path, "x")
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.parametrize(
    ("module", "args", "prog"),
    [
        ("host", ["ik", "--geometry", "missing.yaml", "--pose", "0,0,0,0,0,0"], "stewart-host ik"),
        ("firmware_sim", ["--config", "missing.yaml"], "firmware_sim"),
        ("stewart_study", ["missing.yaml", "--out", "study"], "stewart-study"),
    ],
)
@pytest.mark.parametrize("debug", ["--traceback", "STEWART_DEBUG=1", None])
def test_the_cause_behind_a_one_line_error_is_shown_on_request(module, args, prog, debug, monkeypatch):
    """`raise InputError(...) from None` keeps the cause out of the line; --traceback or
    STEWART_DEBUG=1 shows it (here the FileNotFoundError) before the same last line, in every
    program that reads files."""
    monkeypatch.delenv("STEWART_DEBUG", raising=False)
    if debug == "STEWART_DEBUG=1":
        monkeypatch.setenv("STEWART_DEBUG", "1")
    result = run_module(module, *args, *([debug] if debug == "--traceback" else []))
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and lines[-1] == f"{prog}: error: missing.yaml: file not found"
    if debug is None:
        assert len(lines) == 1
    else:
        assert lines[0] == "Traceback (most recent call last):" and "FileNotFoundError" in result.stderr


def test_a_controlled_stop_that_fails_is_logged(caplog):
    """The stop on the way out of a failure fails too (the bus gone): an error is logged (one
    line on stderr where logging is not set up), and the first failure is the one raised."""
    from host.geometry import load_geometry
    from host.loop.link import BusFault
    from host.loop.session import RigSession, RigTarget

    geometry = load_geometry(PAPER_RIG)
    with pytest.raises(RuntimeError, match="the first failure"):
        with RigSession(RigTarget(simulated=geometry)) as session:
            session.manager.enable()

            def bus_gone(*_args, **_kwargs):
                raise BusFault("the bus is gone")

            session.manager.controlled_stop = bus_gone
            raise RuntimeError("the first failure")
    assert [(r.levelname, r.getMessage()) for r in caplog.records] == [
        (
            "ERROR",
            "stewart-host: the controlled stop failed (the bus is gone); the nodes' own watchdogs stop the legs",
        )
    ]
