"""The CAN protocol: stewart.dbc, SPEC.md and a codec on top of cantools.

Host and firmware_sim build and read frames only through `Codec` (see protocol/SPEC.md).
"""

from protocol.codec import Codec, Frame, ProtocolError, default_codec
from protocol.crc import crc8_sae_j1850
from protocol.e2e import E2EReceiver, E2ESender
from protocol.enums import (
    AckResult,
    Command,
    EStopReason,
    Fault,
    NodeState,
    Param,
    ParamResult,
)

__all__ = [
    "AckResult",
    "Codec",
    "Command",
    "E2EReceiver",
    "E2ESender",
    "EStopReason",
    "Fault",
    "Frame",
    "NodeState",
    "Param",
    "ParamResult",
    "ProtocolError",
    "crc8_sae_j1850",
    "default_codec",
]
