"""Segment tables: the wire codec refuses malformed tables whole; the follower keeps time."""

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_model.segments import (
    INERTIA_RECORD,
    LOCATION_RECORD,
    InertiaControl,
    InertiaSegment,
    LocationSegment,
    SegmentFollower,
    TableError,
    decode_inertia_table,
    decode_location_table,
    encode_inertia_table,
    encode_location_table,
)

quintic = LocationSegment.rest_to_rest


finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
loc_segments = st.builds(
    LocationSegment, st.tuples(*[finite32] * 6), st.integers(1, 60_000), st.integers(0, 0xFFFF))


@given(st.lists(loc_segments, max_size=20))
def test_location_table_round_trip(segments):
    data = encode_location_table(segments)
    assert len(data) == LOCATION_RECORD.size * len(segments)
    assert decode_location_table(data, 64) == tuple(segments)


def test_inertia_table_round_trip():
    segs = [InertiaSegment(0.5, 1.25, -2.0, 3.5, 250, InertiaControl.DRIVE),
            InertiaSegment(0.0, 1.0, 0.0, 0.0, 100, InertiaControl.FREE)]
    assert decode_inertia_table(encode_inertia_table(segs), 64) == tuple(segs)


@pytest.mark.parametrize(("data", "code"), [
    (b"\0" * 31, 0x06070010),  # wrong length
    (encode_location_table([quintic(0, 1, 100)] * 65), 0x06070012),  # too many
    (struct.pack("<6fIHH", 0, 0, 0, math.nan, 0, 0, 100, 0, 0), 0x06090030),  # NaN
    (struct.pack("<6fIHH", 0, 0, 0, math.inf, 0, 0, 100, 0, 0), 0x06090030),  # inf
    (struct.pack("<6fIHH", 0, 0, 0, 0, 0, 0, 0, 0, 0), 0x06090032),  # zero duration
])
def test_malformed_location_tables_are_refused(data, code):
    with pytest.raises(TableError) as err:
        decode_location_table(data, 64)
    assert err.value.abort_code == code


@pytest.mark.parametrize(("ctl", "ok"), [(1, True), (2, True), (4, True), (8, True),
                                         (0, False), (3, False), (16, False)])
def test_inertia_control_word_needs_exactly_one_mode(ctl, ok):
    data = INERTIA_RECORD.pack(0, 1, 0, 0, 100, ctl, 0)
    if ok:
        assert decode_inertia_table(data, 64)[0].control == ctl
    else:
        with pytest.raises(TableError) as err:
            decode_inertia_table(data, 64)
        assert err.value.abort_code == 0x06090030


def test_follower_ends_exactly_after_the_sum_of_durations_and_reports_then_tags():
    f = SegmentFollower([quintic(0, 1, 300, then_tag=7), quintic(1, -0.5, 200, then_tag=9)], [])
    ticks = 0
    reached = []
    while not f.finished:
        f.advance(1000)
        ticks += 1
        reached += f.then_reached
        f.then_reached.clear()
    assert ticks == 500
    assert reached == [7, 9]
    s = f.sample()
    assert s.position == pytest.approx(-0.5) and s.velocity == 0.0


def test_follower_is_continuous_across_segments():
    f = SegmentFollower([quintic(0, 1, 100), quintic(1, 2, 100)], [])
    prev = f.sample().position
    for _ in range(200):
        f.advance(1000)
        p = f.sample().position
        assert abs(p - prev) < 0.05
        prev = p


def test_inertia_queue_runs_on_its_own_clock():
    inertia = [InertiaSegment(1.0, 1.0, 0.0, 10.0, 50, InertiaControl.DRIVE),
               InertiaSegment(0.0, 3.0, 0.0, 20.0, 50, InertiaControl.NODRIVE)]
    f = SegmentFollower([quintic(0, 1, 300)], inertia)
    for _ in range(25):
        f.advance(1000)
    s = f.sample()
    assert s.inertia == pytest.approx(1.5) and s.gravity == 10.0
    for _ in range(150):
        f.advance(1000)
    s = f.sample()  # past the end of the inertia queue: its last segment's end value holds
    assert f.in_index == 1 and s.inertia == 3.0 and s.gravity == 20.0
    assert s.control == InertiaControl.NODRIVE


def test_the_frame_word_of_a_location_segment_is_carried_both_ways():
    """Issue 12: the last word of a location record is the id of the frame the segment ends
    at (the seed's frame pointer), not a reserved word: the host writes it, the drive keeps
    it, the decoder shows it."""
    from hal_hil.tables import encode_location, location_table_text
    from hal_hil.trajectory import LocationSegment as HostSegment
    host = [HostSegment((0.0, 0.0, 0.0, 0.0, 0.0, 1.0), 600, 1, 3),
            HostSegment((0.0, 0.0, 0.0, 0.0, 0.0, 2.0), 400, 2, 0)]
    data = encode_location(host)
    assert [(s.then_tag, s.frame) for s in decode_location_table(data, 64)] == [(1, 3), (2, 0)]
    assert location_table_text(data) == "2 location segments: 600 ms THEN 1 frame 3; 400 ms THEN 2"
