"""Segment tables: the seed's location and inertia joint-segment tables, on the wire and in use.

The 1974 runtime handed each joint servo two queues of segments that it followed
"simultaneously and asynchronously": location segments (a quintic a5..a0 on t in [0, 1], a
duration in ms, a THEN code to run on reaching the end) and inertia segments (linear inertia
j1, j0 and gravity load g1, g0 over t in [0, 1], a duration, and a control word with free,
force, drive and nodrive bits). Here a table is a DOMAIN object written by SDO, a packed
little-endian array of fixed-size records (docs/protocol.md has the byte layout):

    location segment (32 bytes): a5 a4 a3 a2 a1 a0 (REAL32, joint SI unit), duration_ms
                                 (UNSIGNED32), then_tag (UNSIGNED16), frame (UNSIGNED16)
    inertia segment  (24 bytes): j1 j0 (REAL32, kg m^2 or kg), g1 g0 (REAL32, N m or N),
                                 duration_ms (UNSIGNED32), control (UNSIGNED16), reserved (= 0)

A malformed table is refused whole (:class:`TableError` carries the SDO abort code) so the old
table stays.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntFlag
from typing import Final

LOCATION_RECORD = struct.Struct("<6fIHH")
INERTIA_RECORD = struct.Struct("<4fIHH")

ABORT_LENGTH_MISMATCH: Final = 0x06070010
ABORT_LENGTH_TOO_HIGH: Final = 0x06070012
ABORT_INVALID_VALUE: Final = 0x06090030
ABORT_VALUE_TOO_LOW: Final = 0x06090032


class TableError(ValueError):
    """A segment table that the node refuses; ``abort_code`` is the SDO abort to answer."""

    def __init__(self, abort_code: int, message: str) -> None:
        super().__init__(message)
        self.abort_code = abort_code


class InertiaControl(IntFlag):
    """Control word of an inertia segment (copied to 0x2314 when the segment starts).

    Exactly one bit is set:
    FREE     no torque at all: the joint is free (brake stays open).
    FORCE    open-loop torque G(t) only, no position servo (force/torque application).
    DRIVE    position servo with feed-forward J(t) * acceleration + G(t).
    NODRIVE  position servo without feed-forward.
    """

    FREE = 0x1
    FORCE = 0x2
    DRIVE = 0x4
    NODRIVE = 0x8


_CONTROL_MODES = {int(c) for c in InertiaControl}


@dataclass(frozen=True)
class LocationSegment:
    coefficients: tuple[float, float, float, float, float, float]  # a5..a0
    duration_ms: int
    then_tag: int = 0
    frame: int = 0  # the frame assumed at the segment's end (the seed's pointer); 0: none

    @classmethod
    def rest_to_rest(cls, p0: float, p1: float, duration_ms: int,
                     then_tag: int = 0) -> LocationSegment:
        """The quintic from p0 to p1 with zero velocity and acceleration at both ends:
        p0 + (p1 - p0)(10 s^3 - 15 s^4 + 6 s^5)."""
        d = p1 - p0
        return cls((6 * d, -15 * d, 10 * d, 0.0, 0.0, p0), duration_ms, then_tag)

    def position(self, s: float) -> float:
        a5, a4, a3, a2, a1, a0 = self.coefficients
        return ((((a5 * s + a4) * s + a3) * s + a2) * s + a1) * s + a0

    def derivatives(self, s: float) -> tuple[float, float, float]:
        """Position, d/ds and d2/ds2 at normalised time ``s``."""
        a5, a4, a3, a2, a1, a0 = self.coefficients
        p = ((((a5 * s + a4) * s + a3) * s + a2) * s + a1) * s + a0
        dp = (((5 * a5 * s + 4 * a4) * s + 3 * a3) * s + 2 * a2) * s + a1
        ddp = ((20 * a5 * s + 12 * a4) * s + 6 * a3) * s + 2 * a2
        return p, dp, ddp


@dataclass(frozen=True)
class InertiaSegment:
    j1: float
    j0: float
    g1: float
    g0: float
    duration_ms: int
    control: InertiaControl = InertiaControl.DRIVE


def encode_location_table(segments: Sequence[LocationSegment]) -> bytes:
    return b"".join(LOCATION_RECORD.pack(*s.coefficients, s.duration_ms, s.then_tag, s.frame)
                    for s in segments)


def encode_inertia_table(segments: Sequence[InertiaSegment]) -> bytes:
    return b"".join(INERTIA_RECORD.pack(s.j1, s.j0, s.g1, s.g0, s.duration_ms, int(s.control), 0)
                    for s in segments)


def _records(data: bytes, record: struct.Struct, capacity: int, what: str) -> list[tuple]:
    if len(data) % record.size:
        raise TableError(ABORT_LENGTH_MISMATCH,
                         f"{what} table is {len(data)} bytes, not a multiple of {record.size}")
    count = len(data) // record.size
    if count > capacity:
        raise TableError(ABORT_LENGTH_TOO_HIGH,
                         f"{what} table has {count} segments, capacity is {capacity}")
    return [record.unpack_from(data, i * record.size) for i in range(count)]


def _check_common(i: int, floats: Sequence[float], duration: int, reserved: int,
                  what: str) -> None:
    if not all(math.isfinite(x) for x in floats):
        raise TableError(ABORT_INVALID_VALUE, f"{what} segment {i} has a non-finite coefficient")
    if duration <= 0:
        raise TableError(ABORT_VALUE_TOO_LOW, f"{what} segment {i} has duration {duration} ms")
    if reserved:
        raise TableError(ABORT_INVALID_VALUE, f"{what} segment {i} has reserved bits set")


def decode_location_table(data: bytes, capacity: int) -> tuple[LocationSegment, ...]:
    out = []
    for i, (a5, a4, a3, a2, a1, a0, dur, tag, frame) in enumerate(
            _records(bytes(data), LOCATION_RECORD, capacity, "location")):
        _check_common(i, (a5, a4, a3, a2, a1, a0), dur, 0, "location")
        out.append(LocationSegment((a5, a4, a3, a2, a1, a0), dur, tag, frame))
    return tuple(out)


def decode_inertia_table(data: bytes, capacity: int) -> tuple[InertiaSegment, ...]:
    out = []
    for i, (j1, j0, g1, g0, dur, ctl, res) in enumerate(
            _records(bytes(data), INERTIA_RECORD, capacity, "inertia")):
        _check_common(i, (j1, j0, g1, g0), dur, res, "inertia")
        if ctl not in _CONTROL_MODES:
            raise TableError(ABORT_INVALID_VALUE,
                             f"inertia segment {i} control word 0x{ctl:04X} must set exactly one"
                             " of FREE, FORCE, DRIVE, NODRIVE")
        out.append(InertiaSegment(j1, j0, g1, g0, dur, InertiaControl(ctl)))
    return tuple(out)


@dataclass
class SegmentSample:
    """What the follower asks of the servo at one instant."""

    position: float
    velocity: float
    acceleration: float
    inertia: float
    gravity: float
    control: InertiaControl


class SegmentFollower:
    """Follows a location queue and an inertia queue, each on its own clock.

    Times are integer microseconds so that a table of N segments ends after exactly the sum of
    its durations whatever the servo period. THEN tags are reported as each location segment
    ends; ``finished`` is True once the last location segment has ended (the inertia queue
    holds its last end value if it is shorter, and is simply not used past the end if longer).
    """

    def __init__(self, location: Sequence[LocationSegment],
                 inertia: Sequence[InertiaSegment]) -> None:
        if not location:
            raise ValueError("a segment move needs at least one location segment")
        self.location = tuple(location)
        self.inertia = tuple(inertia)
        self.loc_index = 0
        self.loc_elapsed_us = 0
        self.in_index = 0
        self.in_elapsed_us = 0
        self.finished = False
        self.then_reached: list[int] = []  # THEN tags reached since the last drain

    def advance(self, dt_us: int) -> None:
        """Move both clocks forward by one servo period."""
        if self.finished:
            return
        self.loc_elapsed_us += dt_us
        while self.loc_elapsed_us >= self.location[self.loc_index].duration_ms * 1000:
            seg = self.location[self.loc_index]
            if seg.then_tag:
                self.then_reached.append(seg.then_tag)
            if self.loc_index + 1 >= len(self.location):
                self.finished = True
                self.loc_elapsed_us = seg.duration_ms * 1000
                break
            self.loc_elapsed_us -= seg.duration_ms * 1000
            self.loc_index += 1
        if self.inertia:
            self.in_elapsed_us += dt_us
            while (self.in_index + 1 < len(self.inertia)
                   and self.in_elapsed_us >= self.inertia[self.in_index].duration_ms * 1000):
                self.in_elapsed_us -= self.inertia[self.in_index].duration_ms * 1000
                self.in_index += 1

    def sample(self) -> SegmentSample:
        seg = self.location[self.loc_index]
        t_total = seg.duration_ms * 1e-3
        s = min(self.loc_elapsed_us / (seg.duration_ms * 1000), 1.0)
        p, dp, ddp = seg.derivatives(s)
        if self.finished:
            dp = ddp = 0.0
        if self.inertia:
            iseg = self.inertia[self.in_index]
            si = min(self.in_elapsed_us / (iseg.duration_ms * 1000), 1.0)
            j = iseg.j1 * si + iseg.j0
            g = iseg.g1 * si + iseg.g0
            ctl = iseg.control
        else:
            j = g = 0.0
            ctl = InertiaControl.DRIVE
        return SegmentSample(p, dp / t_total, ddp / (t_total * t_total), j, g, ctl)

    @property
    def end_position(self) -> float:
        return self.location[-1].position(1.0)
