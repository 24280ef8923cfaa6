"""Host trajectory tables: the clamped C4 quintic spline through vias, and the limit check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal_hil.trajectory import (
    GoTable,
    LocationSegment,
    TrajectoryError,
    Via,
    check_limits,
    location_tables,
    plan_at,
    quintic_spline,
    segment_range,
)

positions = st.floats(-3.0, 3.0, allow_nan=False)
durations = st.integers(50, 3000)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(positions, durations), min_size=1, max_size=8), positions)
def test_spline_passes_the_vias_c4_with_rest_at_the_ends(vias, start):
    pts = [start, *(p for p, _ in vias)]
    T = [d * 1e-3 for _, d in vias]
    coef = quintic_spline(pts, T)

    def deriv(i: int, s: float, k: int) -> float:
        return np.polyval(np.polyder(coef[i], k), s) / T[i] ** k if k else np.polyval(coef[i], s)

    scale = max(1.0, max(abs(p) for p in pts))
    for i in range(len(T)):
        assert deriv(i, 0.0, 0) == pytest.approx(pts[i], abs=1e-9 * scale)
        assert deriv(i, 1.0, 0) == pytest.approx(pts[i + 1], abs=1e-9 * scale)
    for i in range(len(T) - 1):
        for k in range(1, 5):
            a, b = deriv(i, 1.0, k), deriv(i + 1, 0.0, k)
            assert a == pytest.approx(b, rel=1e-6, abs=1e-6 * scale / min(T) ** k)
    for k in (1, 2):
        assert abs(deriv(0, 0.0, k)) < 1e-6 * scale / min(T) ** k
        assert abs(deriv(len(T) - 1, 1.0, k)) < 1e-6 * scale / min(T) ** k


def test_single_segment_is_the_rest_to_rest_quintic():
    coef = quintic_spline([0.2, 1.2], [1.0])[0]
    np.testing.assert_allclose(coef, [6.0, -15.0, 10.0, 0.0, 0.0, 0.2], atol=1e-12)


def test_location_tables_per_joint_with_then_tags():
    go = GoTable(start=(0.0, 0.0), vias=(Via((0.5, -0.2), 400, then_tag=3),
                                         Via((1.0, 0.1), 600, then_tag=4)))
    tables = location_tables(go)
    assert len(tables) == 2 and [s.then_tag for s in tables[0]] == [3, 4]
    assert tables[1][1].position(1.0) == pytest.approx(0.1)
    assert [s.duration_ms for s in tables[0]] == [400, 600]


def test_segment_range_is_exact_at_an_overshoot():
    # a via that reverses: the spline overshoots 1.0 between the vias
    go = GoTable(start=(0.0,), vias=(Via((1.0,), 300), Via((0.0,), 300)))
    table = location_tables(go)[0]
    lo, hi = segment_range(table[0])
    s = np.linspace(0, 1, 20001)
    assert hi == pytest.approx(float(np.max(table[0].position(s))), abs=1e-9)
    assert lo == pytest.approx(0.0, abs=1e-12)


def test_check_limits_names_joint_and_segment():
    go = GoTable(start=(0.0, 0.0), vias=(Via((0.5, 0.9), 300), Via((0.2, 0.95), 300)))
    tables = location_tables(go)
    check_limits(tables, [(-1.0, 1.0), (-1.0, 1.2)], ["waist", "shoulder"])
    with pytest.raises(TrajectoryError, match=r"joint shoulder, segment \d: reaches .* above L2"):
        check_limits(tables, [(-1.0, 1.0), (-1.0, 0.92)], ["waist", "shoulder"])


@pytest.mark.parametrize(("go", "match"), [
    (GoTable(start=(0.0,), vias=()), "at least one via"),
    (GoTable(start=(0.0,), vias=(Via((1.0, 2.0), 100),)), "via 0 has 2 joints"),
    (GoTable(start=(0.0,), vias=(Via((1.0,), 0),)), "duration must be positive"),
])
def test_bad_go_tables_are_refused(go, match):
    with pytest.raises(TrajectoryError, match=match):
        location_tables(go)


@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6),
       st.integers(1, 5000), st.floats(0.0, 1.2))
def test_plan_at_is_numpy_polyval_and_polyder(coeffs, duration_ms, frac):
    """plan_at's Horner forms give what numpy's polyval/polyder give (the derivative path)."""
    seg = LocationSegment(tuple(coeffs), duration_ms)
    t = frac * duration_ms * 1e-3
    p, v, a = plan_at([seg], t)
    s = min(frac, 1.0)
    if frac >= 1.0:
        assert (v, a) == (0.0, 0.0)
        assert p == pytest.approx(float(seg.position(1.0)), abs=1e-9)
        return
    assert p == pytest.approx(float(seg.position(s)), rel=1e-9, abs=1e-9)
    assert v == pytest.approx(float(seg.derivative(s, 1)), rel=1e-9, abs=1e-6)
    assert a == pytest.approx(float(seg.derivative(s, 2)), rel=1e-9, abs=1e-3)
