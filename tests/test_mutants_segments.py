"""Segment tables and their follower tested directly (firmware_model/segments.py): the quintic
and its derivatives against numpy, every refusal's abort code and message, the capacity
boundary, and both queues' clocks to the microsecond (a mutation run found the polynomial's
signs, the refusal messages and the inertia clock unchecked)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_model.segments import (
    ABORT_INVALID_VALUE,
    ABORT_LENGTH_MISMATCH,
    ABORT_LENGTH_TOO_HIGH,
    ABORT_VALUE_TOO_LOW,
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

coef = st.floats(-100, 100, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(c=st.tuples(coef, coef, coef, coef, coef, coef), s=st.floats(0, 1))
def test_the_quintic_and_its_derivatives_are_numpys(c, s):
    seg = LocationSegment(c, 10)
    p, dp, ddp = seg.derivatives(s)
    poly = np.array(c)
    assert p == pytest.approx(np.polyval(poly, s), abs=1e-9)
    assert seg.position(s) == pytest.approx(p, abs=1e-12)
    assert dp == pytest.approx(np.polyval(np.polyder(poly), s), abs=1e-9)
    assert ddp == pytest.approx(np.polyval(np.polyder(poly, 2), s), abs=1e-9)


def test_each_coefficient_has_its_own_power():
    for k in range(6):  # a_k alone: s^k and its derivatives, at s = 0.5
        c = [0.0] * 6
        c[5 - k] = 1.0
        p, dp, ddp = LocationSegment(tuple(c), 10).derivatives(0.5)
        assert p == pytest.approx(0.5 ** k)
        assert dp == pytest.approx(k * 0.5 ** (k - 1) if k else 0.0)
        assert ddp == pytest.approx(k * (k - 1) * 0.5 ** (k - 2) if k > 1 else 0.0)


def refusal(fn, data, capacity=4) -> tuple[int, str]:
    with pytest.raises(TableError) as e:
        fn(data, capacity)
    return e.value.abort_code, str(e.value)


def location(**kw) -> bytes:
    f = dict(c=(0.0, 0.0, 0.0, 0.0, 0.0, 1.0), dur=10, tag=0, res=0) | kw
    return LOCATION_RECORD.pack(*f["c"], f["dur"], f["tag"], f["res"])


def inertia(**kw) -> bytes:
    f = dict(j=(0.0, 1.0, 0.0, 2.0), dur=10, ctl=int(InertiaControl.DRIVE), res=0) | kw
    return INERTIA_RECORD.pack(*f["j"], f["dur"], f["ctl"], f["res"])


def test_every_refusal_names_its_cause_with_the_right_abort_code():
    assert refusal(decode_location_table, location()[:-1]) == (
        ABORT_LENGTH_MISMATCH, "location table is 31 bytes, not a multiple of 32")
    assert refusal(decode_inertia_table, inertia() + b"\0") == (
        ABORT_LENGTH_MISMATCH, "inertia table is 25 bytes, not a multiple of 24")
    assert refusal(decode_location_table, location() * 5) == (
        ABORT_LENGTH_TOO_HIGH, "location table has 5 segments, capacity is 4")
    assert refusal(decode_inertia_table, inertia() * 5) == (
        ABORT_LENGTH_TOO_HIGH, "inertia table has 5 segments, capacity is 4")
    nan = location(c=(0.0, 0.0, float("nan"), 0.0, 0.0, 0.0))
    assert refusal(decode_location_table, location() + nan) == (
        ABORT_INVALID_VALUE, "location segment 1 has a non-finite coefficient")
    assert refusal(decode_inertia_table, inertia(j=(float("inf"), 0.0, 0.0, 0.0))) == (
        ABORT_INVALID_VALUE, "inertia segment 0 has a non-finite coefficient")
    assert refusal(decode_location_table, location() * 2 + location(dur=0)) == (
        ABORT_VALUE_TOO_LOW, "location segment 2 has duration 0 ms")
    assert refusal(decode_inertia_table, inertia(dur=0)) == (
        ABORT_VALUE_TOO_LOW, "inertia segment 0 has duration 0 ms")
    # a location segment's last word is its frame word (issue 12): any value is taken
    assert decode_location_table(location(res=7), 4)[0].frame == 7
    assert refusal(decode_inertia_table, inertia() + inertia(res=0x8000)) == (
        ABORT_INVALID_VALUE, "inertia segment 1 has reserved bits set")
    assert refusal(decode_inertia_table, inertia(ctl=0x5)) == (
        ABORT_INVALID_VALUE, "inertia segment 0 control word 0x0005 must set exactly one of "
        "FREE, FORCE, DRIVE, NODRIVE")


def test_a_table_of_exactly_its_capacity_round_trips():
    loc = tuple(LocationSegment((1.0, 2.0, 3.0, 4.0, 5.0, float(i)), 10 + i, i) for i in range(4))
    assert decode_location_table(encode_location_table(loc), 4) == loc
    ine = tuple(InertiaSegment(1.0, 2.0, 3.0, float(i), 5 + i, c)
                for i, c in enumerate(InertiaControl))
    assert decode_inertia_table(encode_inertia_table(ine), 4) == ine
    assert decode_location_table(b"", 4) == ()


def test_a_follower_needs_a_location_segment():
    with pytest.raises(ValueError, match=r"^a segment move needs at least one location segment$"):
        SegmentFollower([], [])


def test_the_location_clock_runs_to_the_microsecond_and_reports_then_tags_in_order():
    loc = [LocationSegment.rest_to_rest(0.0, 1.0, 10, then_tag=7),
           LocationSegment.rest_to_rest(1.0, 3.0, 20, then_tag=0),
           LocationSegment.rest_to_rest(3.0, 2.0, 5, then_tag=9)]
    f = SegmentFollower(loc, [])
    assert (f.loc_index, f.loc_elapsed_us, f.finished) == (0, 0, False)
    assert f.finished is False
    s = f.sample()
    assert (s.position, s.velocity, s.acceleration) == (0.0, 0.0, 0.0)
    assert (s.inertia, s.gravity, s.control) == (0.0, 0.0, InertiaControl.DRIVE)
    for _ in range(5):
        f.advance(1000)
    s = f.sample()  # mid-segment 0: s = 0.5, T = 10 ms
    p, dp, ddp = loc[0].derivatives(0.5)
    assert (s.position, s.velocity, s.acceleration) == (p, dp / 0.01, ddp / 0.01 ** 2)
    assert s.velocity == pytest.approx(1.0 * 1.875 / 0.01)  # 15/8 (p1 - p0)/T at mid-move
    for _ in range(5):
        f.advance(1000)
    assert (f.loc_index, f.loc_elapsed_us, f.then_reached) == (1, 0, [7])
    f.advance(25_000)  # through segment 1 (no tag) into segment 2 by 5 ms: it ends exactly
    assert f.finished and f.then_reached == [7, 9]
    assert (f.loc_index, f.loc_elapsed_us) == (2, 5000)
    s = f.sample()
    assert (s.position, s.velocity, s.acceleration) == (2.0, 0.0, 0.0)
    f.advance(1000)  # finished: nothing moves
    assert (f.loc_index, f.loc_elapsed_us, f.then_reached) == (2, 5000, [7, 9])
    assert f.end_position == 2.0


def test_the_inertia_queue_keeps_its_own_clock_and_holds_its_end_value():
    loc = [LocationSegment.rest_to_rest(0.0, 1.0, 40)]
    ine = [InertiaSegment(2.0, 1.0, 4.0, 3.0, 10, InertiaControl.DRIVE),
           InertiaSegment(6.0, 5.0, 8.0, 7.0, 20, InertiaControl.FORCE)]
    f = SegmentFollower(loc, ine)
    f.advance(5000)
    s = f.sample()
    assert (s.inertia, s.gravity, s.control) == (2.0 * 0.5 + 1.0, 4.0 * 0.5 + 3.0,
                                                 InertiaControl.DRIVE)
    f.advance(5000)  # exactly the end of inertia segment 0: the next one starts
    assert (f.in_index, f.in_elapsed_us) == (1, 0)
    s = f.sample()
    assert (s.inertia, s.gravity, s.control) == (5.0, 7.0, InertiaControl.FORCE)
    f.advance(25_000)  # past the last inertia segment's end: it holds its end value
    assert (f.in_index, f.in_elapsed_us) == (1, 25_000)
    s = f.sample()
    assert (s.inertia, s.gravity) == (6.0 + 5.0, 8.0 + 7.0)


def test_the_inertia_clock_advances_on_the_tick_the_move_finishes():
    f = SegmentFollower([LocationSegment.rest_to_rest(0.0, 1.0, 10)],
                        [InertiaSegment(4.0, 0.0, 0.0, 0.0, 20)])
    for _ in range(10):
        f.advance(1000)
    assert f.finished and f.in_elapsed_us == 10_000
    assert f.sample().inertia == 2.0
