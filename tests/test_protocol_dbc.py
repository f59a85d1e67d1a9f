"""DBC lint: strict load, nodes, ids, priorities, comments, tables, cycle times, bus load."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import cantools
import pytest

from protocol import dbcgen
from protocol.busload import BUDGET, bus_load, frame_bits_worst

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "protocol" / "stewart.dbc"
LINKS = {f"LINK{n}" for n in range(1, 7)}


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC), strict=True)


def test_committed_dbc_is_the_generators_output():
    assert DBC.read_text(encoding="ascii") == dbcgen.render()


def test_nodes_declared_and_every_frame_has_sender_and_receivers(db):
    assert {n.name for n in db.nodes} == {"HOST"} | LINKS
    assert all(n.comment for n in db.nodes)
    for m in db.messages:
        assert len(m.senders) == 1 and m.senders[0] in {"HOST"} | LINKS, m.name
        receivers = set.union(*((s.receivers and set(s.receivers)) or set() for s in m.signals))
        assert receivers and receivers <= {"HOST"} | LINKS and m.senders[0] not in receivers, m.name


def test_ids_unique_standard_and_node_id_in_low_bits(db):
    ids = [m.frame_id for m in db.messages]
    assert len(ids) == len(set(ids)) and all(0 <= i < 0x800 for i in ids)
    assert not any(m.is_extended_frame for m in db.messages)
    for m in db.messages:
        _head, _, tail = m.name.rpartition("_")
        if tail.isdigit():
            assert 1 <= int(tail) <= 6 and m.frame_id & 0x7F == int(tail), m.name


def test_priority_order(db):
    first = {}
    for m in db.messages:
        kind = re.sub(r"_\d$", "", m.name)
        first[kind] = min(first.get(kind, 0x800), m.frame_id)
    order = ["ESTOP", "SYNC", "EMCY", "SETPOINT", "STATUS", "COMMAND", "COMMAND_ACK"]
    assert [first[k] for k in order] == sorted(first[k] for k in order)
    assert first["ESTOP"] == min(first.values())
    last = [first[k] for k in ("DIAGNOSTIC", "PARAM_REQUEST", "PARAM_REPLY", "HEARTBEAT", "HOST_HEARTBEAT")]
    assert min(last) > max(first[k] for k in order)


def test_comments_units_and_value_tables(db):
    for m in db.messages:
        assert m.comment, m.name
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name}"
            assert s.minimum is not None and s.maximum is not None, f"{m.name}.{s.name}"
            if s.name in ("Position", "FollowingError"):
                assert s.unit == "m"
            if s.name == "Velocity":
                assert s.unit == "m/s"
            if s.name == "Time":  # bus time on the wire: ms modulo 4096
                assert (s.unit, s.length, s.scale, s.minimum, s.maximum) == ("ms", 12, 1, 0, 4095), m.name
            if s.name in ("State", "Command", "Result", "Fault", "Faults", "Param", "Reason"):
                assert s.choices, f"{m.name}.{s.name} has no VAL_ table"
        assert all(s.byte_order == "little_endian" for s in m.signals), m.name


def test_every_frame_but_the_diagnostics_carries_the_e2e_header(db):
    for m in db.messages:
        layout = {s.name: (s.start, s.length) for s in m.signals}
        protected = not m.name.startswith("DIAGNOSTIC_")
        assert ("CRC" in layout) == protected, m.name
        if protected:
            assert layout["CRC"] == (0, 8) and layout["Alive"] == (8, 4), m.name
            assert db.get_message_by_name(m.name).get_signal_by_name("Alive").maximum == 14, m.name


def test_position_resolution_is_1_um_or_better(db):
    """Setpoints and status: 1 um or finer over +-0.5 m (EMCY's position is a record of where a
    fault tripped: 20 um is enough there)."""
    for m in db.messages:
        for s in m.signals:
            if s.name == "Position":
                fine = 2e-5 if m.name.startswith("EMCY_") else 1e-6
                assert s.scale <= fine and s.maximum >= 0.5 and s.minimum <= -0.5, m.name


def test_cycle_times(db):
    cyclic = {re.sub(r"_\d$", "", m.name): m.cycle_time for m in db.messages if m.cycle_time}
    assert cyclic == {
        "SYNC": 5,
        "SETPOINT": 5,
        "STATUS": 5,
        "HEARTBEAT": 100,
        "HOST_HEARTBEAT": 100,
        "DIAGNOSTIC": 500,
    }
    assert "GenMsgCycleTime" in db.dbc.attribute_definitions
    assert sum(1 for m in db.messages if m.cycle_time == 5) == 13


def test_worst_case_frame_bits():
    assert frame_bits_worst(8) == 135 and frame_bits_worst(0) == 55 and frame_bits_worst(2) == 75
    assert frame_bits_worst(3) == 85 and frame_bits_worst(5) == 105
    with pytest.raises(ValueError):
        frame_bits_worst(9)


def test_bus_load_within_budget(db):
    assert bus_load(db) <= BUDGET  # the table in SPEC.md: test_protocol_busload


def test_cantools_dump_reads_the_dbc():
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "dump", str(DBC)], capture_output=True, text=True, check=True
    ).stdout
    assert "SETPOINT_1" in out and "0x101" in out


def test_spec_carries_the_frame_and_signal_tables_of_the_frame_table():
    from protocol.dbcgen import frame_table, signal_table

    spec = (Path(__file__).resolve().parents[1] / "protocol" / "SPEC.md").read_text(encoding="utf-8")
    assert frame_table() in spec and signal_table() in spec
