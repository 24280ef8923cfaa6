"""The seed's swing-time set point: never reaches a limit, continuous, monotonic, identity
between the tracks."""

import math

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
    tr = WarningTracks(l1=-3.0, w1=-2.0, w2=2.0, l2=3.0)
    # S > W2: L2 - (L2-W2)^2 / ((L2-W2) + (S-W2)) = 3 - 1/(1+2) at S = 4
    assert tr.clamp(4.0) == pytest.approx(3.0 - 1.0 / 3.0)
    # S < W1: L1 - (L1-W1)^2 / ((L1-W1) + (S-W1)) = -3 - 1/(-1-2) at S = -4
    assert tr.clamp(-4.0) == pytest.approx(-3.0 + 1.0 / 3.0)
    assert tr.clamp(1.5) == 1.5


@given(tracks(), anything)
def test_never_reaches_a_limit(tr, s):
    out = tr.clamp(s)
    assert tr.l1 < out < tr.l2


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
