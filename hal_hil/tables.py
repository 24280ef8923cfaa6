"""The host side of the segment-table wire format (docs/protocol.md, "Segment-table mode").

Location record, 32 bytes, little-endian: a5 a4 a3 a2 a1 a0 (REAL32), duration_ms
(UNSIGNED32), then_tag (UNSIGNED16), reserved (UNSIGNED16, 0). Inertia record, 24 bytes: j1 j0
g1 g0 (REAL32), duration_ms (UNSIGNED32), control (UNSIGNED16), reserved (0). A table is the
records back to back, written by SDO to 0x2100 (location) and 0x2200 (inertia).

The drive's decoder lives in firmware_model; the host does not import it (it must drive real
drives), so the two sides meet only in this format, and a test checks them against each other.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from hal_hil.dynamics import InertiaSegment
from hal_hil.trajectory import LocationSegment

LOCATION_RECORD = struct.Struct("<6fIHH")
INERTIA_RECORD = struct.Struct("<4fIHH")
LOCATION_TABLE_INDEX = 0x2100
INERTIA_TABLE_INDEX = 0x2200


def encode_location(segments: Sequence[LocationSegment]) -> bytes:
    return b"".join(LOCATION_RECORD.pack(*s.coefficients, s.duration_ms, s.then_tag, 0)
                    for s in segments)


def encode_inertia(segments: Sequence[InertiaSegment]) -> bytes:
    return b"".join(INERTIA_RECORD.pack(s.j1, s.j0, s.g1, s.g0, s.duration_ms, s.control, 0)
                    for s in segments)
