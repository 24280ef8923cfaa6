"""The host side of the segment-table wire format (docs/protocol.md, "Segment-table mode").

Location record, 32 bytes, little-endian: a5 a4 a3 a2 a1 a0 (REAL32), duration_ms
(UNSIGNED32), then_tag (UNSIGNED16), frame (UNSIGNED16: the id of the frame the segment
ends at, 0 none). Inertia record, 24 bytes: j1 j0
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
    return b"".join(LOCATION_RECORD.pack(*s.coefficients, s.duration_ms, s.then_tag, s.frame)
                    for s in segments)


def encode_inertia(segments: Sequence[InertiaSegment]) -> bytes:
    return b"".join(INERTIA_RECORD.pack(s.j1, s.j0, s.g1, s.g0, s.duration_ms, s.control, 0)
                    for s in segments)


def location_table_text(data: bytes) -> str | None:
    """A location table as the decoder shows it (``hal-hil decode``): each segment's
    duration, THEN tag and frame word, e.g. ``3 location segments: 600 ms THEN 1 frame 2;
    ...``; None when ``data`` is not whole records."""
    if not data or len(data) % LOCATION_RECORD.size:
        return None
    parts = []
    for k in range(len(data) // LOCATION_RECORD.size):
        *_, ms, tag, frame = LOCATION_RECORD.unpack_from(data, k * LOCATION_RECORD.size)
        parts.append(f"{ms} ms" + (f" THEN {tag}" if tag else "")
                     + (f" frame {frame}" if frame else ""))
    n = len(parts)
    return f"{n} location segment{'s' * (n != 1)}: " + "; ".join(parts)
