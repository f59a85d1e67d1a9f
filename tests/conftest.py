"""Shared fixtures: the example rig, a python-can-remote server started and stopped by the
test, and the C firmware built for this machine (helpers for processes live in
harness.processes)."""

from __future__ import annotations

import os

import pytest

from firmware_sim.cengine import LIBRARY, LIBRARY_VARIABLE
from harness.processes import PAPER_RIG, make_firmware, remote_server
from host.geometry import load_geometry


@pytest.fixture(scope="session")
def paper_geometry():
    return load_geometry(PAPER_RIG)


@pytest.fixture
def remote_url():
    """A python-can-remote server on 127.0.0.1 over a virtual channel: the multi-process
    bench bus, without vcan."""
    with remote_server() as url:
        yield url


@pytest.fixture(scope="session")
def c_library(tmp_path_factory):
    """The C firmware's host libraries, built with `make -C firmware` into a temporary
    directory: the double one's path, also put in $STEWART_LINK_LIBRARY for the engine and for
    the processes a test starts. A test that needs it fails where it cannot be built."""
    build = tmp_path_factory.mktemp("firmware")
    try:
        make_firmware(build)
    except RuntimeError as exc:
        pytest.fail(str(exc))
    path = build / "host" / LIBRARY
    os.environ[LIBRARY_VARIABLE] = str(path)
    return path


@pytest.fixture(params=["python", "c"])
def engine(request) -> str:
    """What runs the nodes' logic in firmware_sim (--engine), each test run on both:
    the verdicts are the same. The C library is built first (c_library)."""
    if request.param == "c":
        request.getfixturevalue("c_library")
    return request.param
