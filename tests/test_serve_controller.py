"""The serving controller on an in-process simulated rig (lockstep, paced to wall time as serve --sim):
a lost node stops the platform and the status says why; moves are refused until an enable
that clears the fault; a stop with shutdown ends serving. And the Timeline it runs."""

from __future__ import annotations

import math
import queue
import threading
import time

import numpy as np
import pytest

from host.geometry import load_geometry
from host.loop.closed_loop import ClosedLoop, LoopSettings
from host.loop.session import RigSession, RigTarget
from host.reach import Reachability
from host.serve.channel import Channel
from host.serve.controller import Controller
from host.serve.timeline import Timeline
from host.telemetry.offthread import LogWriter, OffThreadTelemetry
from host.telemetry.rotation import RotatingTelemetry
from host.trajectory import check_motion, point_to_point
from host.vision.cameras import load_cameras
from host.workspace import WorkspaceLimits
from stewart_common.errors import InputError

GEOMETRY = load_geometry("examples/paper-rig.yaml")
CAMERAS = load_cameras("examples/paper-cameras.yaml")


class Client(threading.Thread):
    """Plays the web process: sends requests, reads replies and snapshots."""

    def __init__(self, channel: Channel, script) -> None:
        super().__init__(daemon=True)
        self.channel, self.script = channel, script
        self.status, self.failure = None, None
        self._replies: dict = {}
        self._ids = iter(range(1, 10_000))

    def call(self, op: str, **args) -> dict:
        request_id = next(self._ids)
        self.channel.requests.put({"id": request_id, "op": op, **args})
        return self.until(lambda: self._replies.get(request_id))

    def until(self, condition, timeout: float = 30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = condition()
            if found:
                return found
            try:
                event = self.channel.events.get(timeout=0.1)
            except queue.Empty:
                continue
            if "status" in event:
                self.status = event["status"]
            elif "reply" in event:
                self._replies[event["reply"]] = event
        raise AssertionError("timed out")

    def run(self) -> None:
        try:
            self.script(self)
        except BaseException as exc:  # reported by the test, after the controller ended
            self.failure = exc
        finally:
            self.channel.requests.put({"op": "stop", "shutdown": True})


def serve_with(script, model: Reachability | None = None, telemetry=None) -> tuple[str, Client]:
    channel = Channel()
    with RigSession(RigTarget(simulated=GEOMETRY)) as session:
        loop = ClosedLoop(
            session.manager, GEOMETRY, None, telemetry, settings=LoopSettings(closed_loop=False)
        )
        controller = Controller(loop, channel, model or Reachability(GEOMETRY), pace=True)
        client = Client(channel, lambda c: script(c, session))
        client.start()
        ended = controller.run(session.stop)
        client.join(10)
    if client.failure is not None:
        raise client.failure
    return ended, client


def test_a_lost_node_stops_the_platform_until_enable():
    def script(client, session):
        client.until(lambda: client.status and client.status["state"] == "holding")
        base = client.call("base")
        move = point_to_point(np.array(base["result"]["pose"]), [0.0, 0.0, 0.01, 0, 0, 0])
        check_motion(GEOMETRY, move)
        assert client.call("append", move=move, sequence=base["result"]["sequence"])["ok"]
        client.until(lambda: client.status["state"] == "moving")
        session.rig.firmware.nodes[3].inject_encoder_fault()
        client.until(lambda: client.status["state"] == "fault")
        assert "node 3" in client.status["reason"]
        assert all(leg["state"] != "ENABLED" for leg in client.status["legs"])
        refused = client.call("base")
        assert not refused["ok"] and "enable" in refused["error"]
        still_faulty = client.call("enable")
        assert not still_faulty["ok"] and "node 3" in still_faulty["error"]
        node = session.rig.firmware.nodes[3]
        node.clear_encoder_fault()
        node.leg.position += 0.003  # it coasted on 3 mm while stopped: the hold starts where it is
        assert client.call("enable")["ok"]
        client.until(lambda: client.status["state"] == "holding")
        base = client.call("base")["result"]
        back = point_to_point(np.array(base["pose"]), np.zeros(6))
        assert client.call("append", move=back, sequence=base["sequence"])["ok"]
        client.until(lambda: client.status["state"] == "moving")
        client.until(lambda: client.status["state"] == "holding" and client.status["moving_for"] == 0)
        assert client.status["reason"] == ""

    ended, _ = serve_with(script)
    assert ended.startswith("stopped by a client")


def test_a_stale_plan_is_refused():
    def script(client, _session):
        base = client.call("base")["result"]
        move = point_to_point(np.array(base["pose"]), [0.0, 0.0, 0.005, 0, 0, 0])
        assert client.call("append", move=move, sequence=base["sequence"])["ok"]
        again = client.call("append", move=move, sequence=base["sequence"])
        assert not again["ok"] and "plan it again" in again["error"]

    serve_with(script)


def test_the_control_process_re_checks_every_move_it_is_handed():
    """Moves that did not come through the web process's planner: each refused by the control
    process's own check (speed, the cameras' views, legs, cones), naming the limit, and
    nothing appended; a good one then runs."""
    cones = WorkspaceLimits(base_cone=math.radians(33))  # home has 29.7 deg, x 0.1 m 34.1 deg

    def script(client, _session):
        client.until(lambda: client.status and client.status["state"] == "holding")
        start = client.call("base")["result"]
        here = np.array(start["pose"])
        for move, limit in (
            (point_to_point(here, here + [0.05, 0, 0, 0, 0, 0], [100.0] * 6, [1e5] * 6), "velocity"),
            (point_to_point(here, [-0.5, 0, 0, 0, 0, 0]), "in camera"),  # the legs reach it, not the views
            (point_to_point(here, [0, 0, 0.4, 0, 0, 0]), "leg_length_max"),
            (point_to_point(here, [0.1, 0, 0, 0, 0, 0]), "base_cone"),
        ):
            refused = client.call("append", move=move, sequence=start["sequence"])
            assert not refused["ok"] and refused["exit_status"] == 2, refused
            assert (
                refused["error"].startswith("refused by the control process: move: ")
                and limit in refused["error"]
            )
            assert client.call("base")["result"]["sequence"] == start["sequence"]
        assert "expected a trajectory" in client.call("append", move="x", sequence=start["sequence"])["error"]
        fine = point_to_point(here, [0.0, 0.0, 0.005, 0, 0, 0])
        assert client.call("append", move=fine, sequence=start["sequence"])["ok"]

    serve_with(script, Reachability(GEOMETRY, cones, CAMERAS))


def test_a_move_too_long_to_re_check_in_time_is_refused_not_started_late(monkeypatch):
    """The web process gives up waiting 30 s after the re-check's time (host.serve.channel.
    recheck_time): a re-check that cannot end in its time refuses the move, so none starts
    after its caller was told it failed."""
    import host.serve.channel

    monkeypatch.setattr(host.serve.channel, "RECHECK_TIMEOUT", 0.0)
    monkeypatch.setattr(host.serve.channel, "RECHECK_PACE", math.inf)

    def script(client, _session):
        start = client.call("base")["result"]
        move = point_to_point(np.array(start["pose"]), [0.0, 0.0, 0.01, 0, 0, 0])
        refused = client.call("append", move=move, sequence=start["sequence"])
        assert not refused["ok"] and "more than the control process can check in 0 s" in refused["error"]
        assert client.call("base")["result"]["sequence"] == start["sequence"]

    serve_with(script)


def test_recordings_that_fill_up_during_a_re_check_refuse_its_move_not_the_platform(monkeypatch):
    """A move asked with a recording is re-checked over cycles; if the recorder's slots fill
    meanwhile (other clients' recordings), the move is refused with why and nothing is
    appended, and the platform holds on."""
    import host.serve.controller
    from host.serve.recorder import MAX_RECORDINGS

    monkeypatch.setattr(host.serve.controller, "RECHECK_BUDGET", 0.0)  # a chunk a cycle

    def script(client, _session):
        client.until(lambda: client.status and client.status["state"] == "holding")
        start = client.call("base")["result"]
        # 20 s at 0.25 mm/s: its re-check takes 200 cycles (20 setpoints a cycle), the recordings a few
        move = point_to_point(np.array(start["pose"]), [0.0, 0.0, 0.005, 0, 0, 0], [2.5e-4] * 6, [0.01] * 6)
        append = {
            "op": "append",
            "move": move,
            "sequence": start["sequence"],
            "record": {"signals": ["desired"]},
        }
        client.channel.requests.put({"id": 0, **append})  # answered once re-checked, cycles later
        for _ in range(MAX_RECORDINGS):
            recording = client.call("record", duration=5.0)
            assert recording["ok"], recording
        refused = client.until(lambda: client._replies.get(0))
        assert not refused["ok"] and "recordings are running already" in refused["error"], refused
        assert client.call("base")["result"]["sequence"] == start["sequence"]
        assert client.status["state"] == "holding"

    ended, _ = serve_with(script)
    assert ended.startswith("stopped by a client")


def test_a_full_disk_stops_the_platform_with_the_reason_and_serving_goes_on_without_logs(tmp_path):
    """The telemetry's second part cannot be written (/dev/full: ENOSPC, as a full disk): the
    loop is told, stops the platform, and the status says why; enable holds again unlogged."""
    (tmp_path / "telemetry-0002.csv").symlink_to("/dev/full")
    writer = LogWriter()
    telemetry = OffThreadTelemetry(RotatingTelemetry(tmp_path, part_rows=100), writer)

    def script(client, _session):
        client.until(lambda: client.status and client.status["state"] == "fault")
        assert "No space left on device: logging stopped" in client.status["reason"]
        assert client.status["log_failure"] and all(
            leg["state"] != "ENABLED" for leg in client.status["legs"]
        )
        assert client.call("enable")["ok"]
        client.until(lambda: client.status["state"] == "holding")
        time.sleep(1.0)
        assert client.status["state"] == "holding"

    try:
        serve_with(script, telemetry=telemetry)
    finally:
        telemetry.close()
    assert "No space left on device" in writer.failure


def test_timeline_holds_then_runs_moves_one_after_another():
    timeline = Timeline(np.zeros(6))
    first = point_to_point(np.zeros(6), [0.01, 0, 0, 0, 0, 0])
    second = point_to_point(first.end, [0.01, 0.01, 0, 0, 0, 0])
    assert timeline.append(first, earliest=1.0) == 1.0
    start = timeline.append(second, earliest=1.0)
    assert start == pytest.approx(1.0 + first.duration)
    poses = timeline.sample_many([0.0, 1.0, start, start + second.duration + 5])
    assert np.allclose(poses, [np.zeros(6), np.zeros(6), first.end, second.end])
    assert timeline.moving_at(start) and not timeline.moving_at(start + second.duration)
    timeline.forget_before(start + 1.0)
    assert np.allclose(timeline.sample(start + second.duration), second.end)
    with pytest.raises(InputError, match="plan it again"):
        timeline.append(first, earliest=0.0)
