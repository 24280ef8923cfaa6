"""The seed's swing-time set point: never reaches a limit, continuous, monotonic, identity
between the tracks."""

import math
from fractions import Fraction

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from firmware_model.swing_time import WarningTrackError, WarningTracks, swing_time_set_point

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
anything = st.floats(allow_nan=False)  # includes +-inf and huge values


@st.composite
def tracks(draw):
    xs = sorted(draw(st.lists(finite, min_size=4, max_size=4, unique=True)))
    assume(xs[0] < xs[1] < xs[2] < xs[3])
    return WarningTracks(*xs)


def test_formula_matches_the_seed_by_hand():
    # track widths D = L - W of 0.5 and -0.4, not 1: D and D^2 differ, so the square shows
    tr = WarningTracks(l1=-3.0, w1=-2.6, w2=2.5, l2=3.0)
    # S > W2: L2 - (L2-W2)^2 / ((L2-W2) + (S-W2)) = 3 - 0.25/(0.5+1.5) at S = 4
    assert tr.clamp(4.0) == pytest.approx(2.875, abs=1e-15)  # with D unsquared: 2.75
    # S < W1: L1 - (L1-W1)^2 / ((L1-W1) + (S-W1)) = -3 - 0.16/(-0.4-1.4) at S = -4
    assert tr.clamp(-4.0) == pytest.approx(-3.0 + 0.16 / 1.8, abs=1e-15)  # unsquared: -3.22
    # at the middle of a track's worth past W2 the set point has gone half of D: W2 + D/2
    assert tr.clamp(2.5 + 0.5) == pytest.approx(2.75, abs=1e-15)
    assert tr.clamp(1.5) == 1.5


def seed_exact(tr: WarningTracks, s: float) -> Fraction:
    """The seed's formula in exact rational arithmetic (what the floats approximate)."""
    l1, w1, w2, l2, x = (Fraction(v) for v in (tr.l1, tr.w1, tr.w2, tr.l2, s))
    if x > w2:
        return l2 - (l2 - w2) ** 2 / ((l2 - w2) + (x - w2))
    if x < w1:
        return l1 - (l1 - w1) ** 2 / ((l1 - w1) + (x - w1))
    return x


@given(tracks(), anything)
def test_never_reaches_a_limit_and_is_the_seeds_formula(tr, s):
    out = tr.clamp(s)
    assert tr.l1 < out < tr.l2
    # "inside" alone holds for any map that is clamped one ulp inside its limits; the value
    # must also be the seed's, to a few ulps of the largest of L1, W1, W2, L2 (the last-ulp
    # hold inside a limit included), so a wrong formula fails here
    if math.isfinite(s):
        scale = max(abs(tr.l1), abs(tr.w1), abs(tr.w2), abs(tr.l2))
        assert abs(Fraction(out) - seed_exact(tr, s)) <= 8 * Fraction(math.ulp(scale))


@pytest.mark.parametrize("s", [1e300, math.inf, -1e300, -math.inf])
def test_huge_set_points_stay_one_ulp_inside(s):
    tr = WarningTracks(-3.0, -2.6, 2.5, 3.0)
    out = tr.clamp(s)
    limit = tr.l2 if s > 0 else tr.l1
    assert out == math.nextafter(limit, -s)  # the float next to the limit, on the inside


@given(tracks(), st.data())
def test_identity_between_tracks(tr, data):
    s = data.draw(st.floats(min_value=tr.w1, max_value=tr.w2))
    assert tr.clamp(s) == s


@given(tracks(), anything, anything)
def test_monotonic(tr, a, b):
    lo, hi = min(a, b), max(a, b)
    assert tr.clamp(lo) <= tr.clamp(hi)


@given(tracks(), st.floats(min_value=1e-9, max_value=1e-3))
def test_continuous_at_the_tracks(tr, eps):
    for w in (tr.w1, tr.w2):
        for s in (w - eps * (tr.l2 - tr.l1), w + eps * (tr.l2 - tr.l1)):
            # slope <= 1 everywhere, up to rounding at the magnitude of the limits
            scale = max(abs(tr.l1), abs(tr.l2), 1.0)
            assert abs(tr.clamp(s) - w) <= abs(s - w) + 1e-12 * scale


def test_nan_set_point_is_an_error():
    with pytest.raises(ValueError):
        swing_time_set_point(math.nan, -3, -2, 2, 3)


@pytest.mark.parametrize("values", [(-1, -2, 2, 3), (-3, 2, -2, 3), (0, 0, 1, 2),
                                    (-3, -2, 2, math.inf)])
def test_tracks_out_of_order_are_refused(values):
    with pytest.raises(WarningTrackError):
        WarningTracks(*values)
