"""The segment follower's samples in SI units and its inertia queue past two segments
(firmware_model/segments.py): acceleration is d2p/ds2 / T^2, checked where it is not zero (at a
quarter of a rest-to-rest quintic); the inertia index walks 0, 1, 2; a segment made without a
THEN tag has none (a mutation run found these unchecked)."""

from __future__ import annotations

import pytest

from firmware_model.segments import InertiaSegment, LocationSegment, SegmentFollower


def test_a_sample_is_in_si_units_where_the_acceleration_is_not_zero():
    d, T = 0.3, 0.04  # 0.3 rad in 40 ms
    f = SegmentFollower([LocationSegment.rest_to_rest(0.0, d, 40)], [])
    for _ in range(10):
        f.advance(1000)  # s = 0.25
    s = f.sample()
    u = 0.25
    assert s.position == pytest.approx(d * (10 * u**3 - 15 * u**4 + 6 * u**5))
    assert s.velocity == pytest.approx(d * (30 * u**2 - 60 * u**3 + 30 * u**4) / T)
    assert s.acceleration == pytest.approx(d * (60 * u - 180 * u**2 + 120 * u**3) / T**2)
    assert s.acceleration == pytest.approx(1054.6875)


def test_the_inertia_index_walks_through_every_segment():
    f = SegmentFollower([LocationSegment.rest_to_rest(0.0, 0.1, 100)],
                        [InertiaSegment(0.0, float(k), 0.0, 0.0, 10) for k in range(4)])
    seen = []
    for _ in range(35):
        f.advance(1000)
        seen.append(f.in_index)
    assert seen[8:10] == [0, 1] and seen[18:20] == [1, 2] and seen[28:30] == [2, 3]
    assert f.sample().inertia == 3.0


def test_a_segment_made_without_a_then_tag_has_none():
    assert LocationSegment.rest_to_rest(0.0, 1.0, 10).then_tag == 0
    f = SegmentFollower([LocationSegment.rest_to_rest(0.0, 1.0, 10)], [])
    for _ in range(10):
        f.advance(1000)
    assert f.finished and f.then_reached == []
