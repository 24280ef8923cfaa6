"""The swing-time set point of the 1974 runtime: warning tracks that keep a joint off its limits.

From PRIVRN.DOC, "SWING-TIME Calculation of set points": each joint has limits L1 < L2 and
warning tracks W1, W2 just inside them (L1 < W1 < W2 < L2). A set point S inside the tracks is
used as it is; one that enters a track is deflected so that it can never reach the limit::

    S <- IF S > W2 THEN L2 - (L2-W2)^2 / ((L2-W2) + (S-W2))
         ELSE IF S < W1 THEN L1 - (L1-W1)^2 / ((L1-W1) + (S-W1))
         ELSE S

(Computed in an algebraically identical, better-conditioned form; see the function.) The map
is continuous, monotonic, has slope 1 at the tracks and tends to the limits only as S
goes to infinity. In floating point a huge S would round onto the limit itself, so the result is
held one ulp inside it: the invariant "never reaches a limit" holds for every finite input.

One piece of pure maths for both sides of the bus: a drive with warning-track objects applies it
in its servo (``firmware_model`` imports it from here, the only thing it takes from the host
package), and the host applies it to the targets it streams in CSP to a drive without them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class WarningTrackError(ValueError):
    """Limits and warning tracks out of order (need L1 < W1 < W2 < L2, all finite)."""


@dataclass(frozen=True)
class WarningTracks:
    """One joint's limits and warning tracks, in the joint's SI unit (rad or m)."""

    l1: float
    w1: float
    w2: float
    l2: float

    def __post_init__(self) -> None:
        values = (self.l1, self.w1, self.w2, self.l2)
        if not all(math.isfinite(v) for v in values):
            raise WarningTrackError(f"limits and tracks must be finite, got {values}")
        if not self.l1 < self.w1 < self.w2 < self.l2:
            raise WarningTrackError(
                f"need L1 < W1 < W2 < L2, got L1={self.l1} W1={self.w1} W2={self.w2} L2={self.l2}")

    def clamp(self, s: float) -> float:
        """The seed's formula. Raises ValueError for NaN (a set point must be a number)."""
        return swing_time_set_point(s, self.l1, self.w1, self.w2, self.l2)

    def in_track(self, s: float) -> bool:
        """True when the set point is deflected (it lies in a warning track or beyond)."""
        return s > self.w2 or s < self.w1


def swing_time_set_point(s: float, l1: float, w1: float, w2: float, l2: float) -> float:
    """Deflect set point ``s`` away from the limits ``l1``/``l2`` beyond tracks ``w1``/``w2``."""
    # L - D^2 / (D + X) with D = L - W, X = S - W is computed as W + D / (1 + D / X): the same
    # value, but without the cancellation of L - D^2/(D + X) when X is small, and built only
    # of monotonic floating-point steps, so the result is monotonic in S to the last bit.
    if s > w2:
        d = l2 - w2
        out = w2 + d / (1.0 + d / (s - w2))
        return out if out < l2 else math.nextafter(l2, -math.inf)
    if s < w1:
        d = l1 - w1
        out = w1 + d / (1.0 + d / (s - w1))
        return out if out > l1 else math.nextafter(l1, math.inf)
    if s != s:
        raise ValueError("set point is NaN")
    return s
