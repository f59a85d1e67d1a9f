"""Bus load: the busiest 5 ms window of each situation under the host's pacing rule
(host.loop.link) and the node heartbeat/diagnostic schedule (firmware_sim's timing), the STATUS
reply deadline, checked against the budgets; the steady-state and window tables of SPEC.md."""

from __future__ import annotations

from pathlib import Path

import pytest

from firmware_sim.config import default_config
from host.loop import link
from protocol import default_codec
from protocol.busload import (
    BITRATE,
    NODE_PROCESSING,
    PEAK_BUDGET,
    STATUS_DEADLINE,
    WINDOW,
    Pacing,
    busiest_windows,
    frame_bits_worst,
    kind_bits,
    load_table,
    most_in_window,
    node_bits,
    node_periodic_frames,
    status_reply_worst,
    window_table,
)
from protocol.frames import PROTOCOL_VERSION, kind

SPEC = (Path(__file__).resolve().parents[1] / "protocol" / "SPEC.md").read_text(encoding="utf-8")
PACING = Pacing(link.WINDOW_BITS, link.NODE_BITS, link.POINTS_PER_CYCLE, link.COMMANDS_PER_WINDOW)
STAGGER = default_config().timing.heartbeat_stagger
PERIODIC = node_periodic_frames(STAGGER)
WINDOWS = {w.situation: w for w in busiest_windows(PACING, PERIODIC)}


def test_the_host_paces_by_the_analysed_rule():
    assert link.WINDOW_BITS == pytest.approx(PEAK_BUDGET * BITRATE * WINDOW)
    assert link.NODE_BITS == node_bits(1)  # six STATUS, six EMCY, one heartbeat or diagnostic


def test_setpoints_per_cycle_follow_the_budget():
    assert (PACING.setpoints(False), PACING.setpoints(True)) == (8, 7)  # 1160 and 1075 bits left, 135 each
    assert Pacing(1e9, 0, 2).setpoints(False) == 12 and Pacing(1000, 1000, 2).setpoints(True) == 0


def test_most_in_window_counts_events_less_than_a_window_apart():
    assert most_in_window([(0.0, 0.1), (0.0049, 0.1)]) == 2
    assert most_in_window([(0.0, 0.1), (0.005, 0.1)]) == 1
    assert most_in_window([(0.098, 0.1), (0.0, 0.5)]) == 2  # across the period's end
    assert node_periodic_frames(0.0) == 12  # no stagger: six heartbeats and six diagnostics at once
    assert node_periodic_frames(STAGGER, diagnostic_delay=STAGGER / 2) == 1


def test_at_most_one_node_heartbeat_or_diagnostic_per_window():
    assert PERIODIC <= 1


def test_window_bits_add_up():
    steady = WINDOWS["steady streaming"]
    assert steady.host == (("SYNC", 1), ("HOST_HEARTBEAT", 1), ("SETPOINT", 6))
    assert steady.bits == 85 + 85 + 6 * 135 + 6 * 135 + PERIODIC * 135
    assert kind_bits("COMMAND_ACK") == frame_bits_worst(kind("COMMAND_ACK").dlc) == 125
    assert WINDOWS["emergency stop"].bits == 75 + 85 + 85 + 12 * 135 + PERIODIC * 135


@pytest.mark.parametrize("situation", list(WINDOWS))
def test_busiest_window_within_the_peak_budget(situation):
    assert WINDOWS[situation].load() <= PEAK_BUDGET


def test_status_reply_deadline_is_the_frame_tables():
    assert f"within {STATUS_DEADLINE * 1000:g} ms" in kind("STATUS").comment


def test_status_reply_worst_case_adds_up():
    # SYNC, one heartbeat already on the bus, six EMCY, six STATUS; then the nodes' processing
    assert status_reply_worst() == pytest.approx((85 + 135 + 6 * 135 + 6 * 135) / BITRATE + NODE_PROCESSING)
    assert status_reply_worst(emcy=0) == pytest.approx(status_reply_worst() - 6 * 135e-6)


def test_status_replies_meet_their_deadline():
    assert status_reply_worst() <= STATUS_DEADLINE


@pytest.mark.xfail(
    f"version {PROTOCOL_VERSION}\n" not in SPEC.splitlines(keepends=True)[0],
    strict=True,
    reason="SPEC.md does not describe this protocol version yet",
)
def test_tables_stated_in_spec():
    assert load_table(default_codec().db) in SPEC
    assert window_table(list(WINDOWS.values())) in SPEC
