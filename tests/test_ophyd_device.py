"""The ophyd device (host.ophyd_device) in a Bluesky RunEngine against `serve --sim`: a scan
of x reads the measured pose at each point, a relative scan of theta returns to where it
began, the platform still holds after a plan, and a move out of reach fails the plan with
the server's line, moving nothing."""

from __future__ import annotations

import pytest
from bluesky import RunEngine
from bluesky.plan_stubs import mv
from bluesky.plans import rel_scan, scan
from bluesky.utils import FailedStatus

from harness.serving import served
from host.ophyd_device import HexapodDevice


@pytest.fixture(scope="module")
def hexapod(tmp_path_factory):
    with served(tmp_path_factory.mktemp("ophyd")) as server:
        server.client.wait(timeout=60)
        yield HexapodDevice(name="hexapod", client=server.client, velocity=0.02)


def run(plan):
    """The plan's documents: {"descriptor": [...], "event": [...], "stop": [...]}."""
    documents: dict[str, list] = {}
    engine = RunEngine({}, context_managers=[])
    engine.subscribe(lambda name, document: documents.setdefault(name, []).append(document))
    engine(plan)
    return documents


def test_a_scan_reads_the_measured_pose_at_each_point(hexapod):
    documents = run(scan([hexapod], hexapod.x, -0.002, 0.002, 3))
    assert documents["stop"][0]["exit_status"] == "success"
    readings = [event["data"] for event in documents["event"]]
    assert [reading["hexapod_x_setpoint"] for reading in readings] == pytest.approx(
        [-0.002, 0.0, 0.002], abs=1e-12
    )
    for reading, wanted in zip(readings, (-0.002, 0.0, 0.002)):
        assert reading["hexapod_x"] == pytest.approx(wanted, abs=2e-4)  # measured by vision, at rest
        assert reading["hexapod_z_setpoint"] == pytest.approx(0.0, abs=1e-12)  # the others stay
    description = documents["descriptor"][0]["data_keys"]
    assert description["hexapod_x"]["units"] == "m" and description["hexapod_theta"]["units"] == "rad"
    assert hexapod.client.status()["state"] == "holding"  # the plan's end stopped nothing


def test_a_relative_scan_returns_to_where_it_began(hexapod):
    start = hexapod.theta.position
    documents = run(rel_scan([hexapod.theta], hexapod.theta, -0.005, 0.005, 3))
    thetas = [event["data"]["hexapod_theta_setpoint"] for event in documents["event"]]
    assert thetas == pytest.approx([start - 0.005, start, start + 0.005], abs=1e-12)
    hexapod.client.wait(timeout=60)
    assert hexapod.theta.position == pytest.approx(start, abs=1e-12)


def test_a_move_out_of_reach_fails_the_plan_with_the_server_line(hexapod):
    before = hexapod.client.status()["desired"]
    with pytest.raises(FailedStatus) as failed:
        run(mv(hexapod.z, 0.5))
    assert "out of reach" in str(failed.value.__cause__ or failed.value)
    assert hexapod.client.status()["desired"] == before and hexapod.client.status()["state"] == "holding"
