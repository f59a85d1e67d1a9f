"""Fuzzing (harness.fuzz) with a few hundred examples per property, derandomized."""

from __future__ import annotations

from harness.faults import crc8_reference
from harness.fuzz import fuzzers

CI = fuzzers(300)


def test_decoder_raises_only_protocol_error():
    CI["decoder"]()


def test_disabled_node_never_moves_on_a_random_frame():
    CI["disabled node"]()


def test_enabled_node_accepts_no_setpoint_with_a_bad_crc():
    CI["enabled node"]()


def test_reference_crc_matches_the_check_value():
    assert crc8_reference(b"123456789") == 0x4B  # SAE J1850 check value
