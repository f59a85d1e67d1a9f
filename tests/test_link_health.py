"""The host's health rules in real time (host.loop.link): replies that come in a burst after a
stall on the way are not a lost node; a node that really stops answering is named."""

from __future__ import annotations

import itertools

import can
import pytest

from host.loop.link import MISSED_REPLIES_LIMIT_REALTIME, BusFault, LinkManager, WallClock
from protocol import E2ESender, NodeState, default_codec
from protocol.frames import NODE_IDS

pytestmark = pytest.mark.realtime

_channels = itertools.count()


@pytest.fixture
def manager():
    bus = can.Bus(interface="virtual", channel=f"link-health-{next(_channels)}")
    link = LinkManager(bus, clock=WallClock())
    yield link
    link.close()
    bus.shutdown()


def _status(sender: E2ESender, node: int) -> can.Message:
    return sender.encode(
        "status", node, state=NodeState.DISABLED, position=0.0, velocity=0.0, following_error=0.0, fault=0
    )


def test_a_burst_of_late_replies_in_node_order_is_not_a_lost_node(manager):
    sender = E2ESender(default_codec())
    for _ in range(3):  # all answer
        for node in NODE_IDS:
            manager.receive(_status(sender, node))
        manager.cycle()
    stalled = MISSED_REPLIES_LIMIT_REALTIME + 4
    for _ in range(stalled):  # the relay holds every reply back for 70 ms
        manager.cycle()
    for _ in range(stalled):  # then delivers node 1's backlog first ...
        manager.receive(_status(sender, NODE_IDS[0]))
    manager.cycle()  # ... and the host checks before the other nodes' backlogs arrive
    for node in NODE_IDS[1:]:
        for _ in range(stalled):
            manager.receive(_status(sender, node))
    manager.cycle()
    assert max(view.behind for view in manager.nodes.values()) <= 1  # no BusFault, and none counted lost


def test_a_node_that_stops_answering_while_the_others_answer_is_named(manager):
    sender = E2ESender(default_codec())
    with pytest.raises(BusFault, match=rf"node {NODE_IDS[-1]}: no status .* \(node silent\)"):
        for cycle in range(3 + 2 * MISSED_REPLIES_LIMIT_REALTIME):
            for node in NODE_IDS if cycle < 3 else NODE_IDS[:-1]:
                manager.receive(_status(sender, node))
            manager.cycle()


def test_a_pause_before_streaming_is_not_the_pause_a_timeout_is_blamed_on(manager):
    """Planning a long run before the legs are enabled pauses the cycle (0.58 s for a 10-minute
    hold); a SETPOINT_TIMEOUT much later must not be put down to it."""
    import time

    sender = E2ESender(default_codec())
    for pause in (0.0, 0.06):
        time.sleep(pause)
        for node in NODE_IDS:
            manager.receive(_status(sender, node))
        manager.cycle()
    assert manager.counters["stalls"] == 1 and manager.longest_stall == 0.0
