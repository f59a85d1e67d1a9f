"""Shared fixtures: the example rig and a python-can-remote server started and stopped by
the test (helpers for processes live in harness.processes)."""

from __future__ import annotations

import pytest

from harness.processes import PAPER_RIG, remote_server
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
