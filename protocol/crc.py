"""CRC-8 SAE J1850 and the E2E CRC of a protected frame (AUTOSAR E2E profile 1): a leaf,
so the codec (which checks CRCs) and the E2E counters (which use the codec) import it one way."""

from __future__ import annotations

from collections.abc import Iterable


def _table() -> tuple[int, ...]:
    """CRC-8 lookup table for the polynomial 0x1D (MSB first)."""
    out = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        out.append(crc)
    return tuple(out)


_TABLE = _table()


def _update(crc: int, data: Iterable[int]) -> int:
    """The CRC register after feeding it `data` (bytes, or any iterable of byte values)."""
    table = _TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, xor-out 0xFF, not reflected (check 0x4B)."""
    return _update(0xFF, data) ^ 0xFF


def e2e_crc(data_id: int, payload: bytes | bytearray) -> int:
    """CRC of a protected frame: over the data id (2 bytes little-endian) then the payload
    without its CRC byte (byte 0)."""
    crc = _TABLE[_TABLE[0xFF ^ (data_id & 0xFF)] ^ ((data_id >> 8) & 0xFF)]
    return _update(crc, payload[1:]) ^ 0xFF
