"""Raw SDO frames to the rig's drive, for tests that check the server byte by byte."""

from __future__ import annotations

import struct

from tests.conftest import NODE_ID

SDO_RX, SDO_TX = 0x600 + NODE_ID, 0x580 + NODE_ID


def exchange(rig, frame: bytes) -> list[bytes]:
    """Deliver one request; every answer the drive sent to it."""
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, frame)
    return [d for _, c, d in rig.link.frames[k:] if c == SDO_TX]


def abort_frame(index: int, sub: int, code: int) -> bytes:
    return struct.pack("<BHBI", 0x80, index, sub, code)
