"""The actual values' conversion to INTEGER32 / INTEGER16 (firmware_model/node_objects.py):
round half to even, saturate, NaN as 0, written with comparisons for speed; here against the
plain definition over any float, and an infinity saturates (it used to raise)."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from firmware_model.node_objects import _int16, _int32


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_the_conversions_are_round_then_saturate(x):
    assert _int32(x) == max(-0x80000000, min(0x7FFFFFFF, round(x)))
    assert _int16(x) == max(-0x8000, min(0x7FFF, round(x)))


def test_infinities_saturate_and_nan_is_zero():
    assert (_int32(math.inf), _int32(-math.inf)) == (0x7FFFFFFF, -0x80000000)
    assert (_int16(math.inf), _int16(-math.inf)) == (0x7FFF, -0x8000)
    assert (_int32(math.nan), _int16(math.nan)) == (0, 0)
