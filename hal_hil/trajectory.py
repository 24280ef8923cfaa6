"""Trajectory tables: quintic location segments through via points, as the seed's move tables.

A move is a list of via points (joint positions) with a duration per segment. Each joint gets
one quintic per segment, normalised on s in [0, 1] (the seed's location-joint-segment table:
a5..a0, duration in ms, THEN tag). The quintics form the **clamped quintic spline** through the
vias: continuous in position, velocity, acceleration, jerk and snap at every via (C4), with zero
velocity and acceleration at both ends. That is the unique piecewise quintic with those
properties, found by one linear solve per joint (6 unknowns per segment, 6n conditions).

:func:`check_limits` refuses a table that would take a joint beyond its limit L1/L2 (set points
inside a warning track are allowed: the drive deflects them), naming the joint and the segment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


class TrajectoryError(ValueError):
    """A move that cannot be built or would break a limit; the message names what and where."""


Quintic = tuple[float, float, float, float, float, float]  # a5..a0


def _quintic(c: Sequence[float]) -> Quintic:
    """Six coefficients as plain floats (from a numpy row)."""
    return float(c[0]), float(c[1]), float(c[2]), float(c[3]), float(c[4]), float(c[5])


@dataclass(frozen=True)
class LocationSegment:
    """One joint, one segment: p(s) = a5 s^5 + ... + a0, s in [0, 1] over ``duration_ms``."""

    coefficients: Quintic  # a5..a0
    duration_ms: int
    then_tag: int = 0
    frame: int = 0  # the frame word: the id of the frame the segment ends at (0: none)

    def position(self, s: float | np.ndarray) -> float | np.ndarray:
        return np.polyval(self.coefficients, s)

    def derivative(self, s: float | np.ndarray, order: int) -> float | np.ndarray:
        """d^order p / dt^order at normalised time s (in the joint's SI unit per s^order)."""
        c = np.polyder(np.array(self.coefficients), order)
        return np.polyval(c, s) / (self.duration_ms * 1e-3) ** order


@dataclass(frozen=True)
class Via:
    """A via point of a GO table: joint positions, the time to reach it, the THEN code to run
    on reaching it (0 none). The seed's GO table ends its list with interpreter address -1;
    here the list simply ends."""

    positions: tuple[float, ...]
    duration_ms: int
    then_tag: int = 0
    frame: int = 0  # the id of the frame this via is (0: a joint via): the segments' frame word


@dataclass(frozen=True)
class GoTable:
    """Where a move starts and the vias it goes through (the last one is its destination)."""

    start: tuple[float, ...]
    vias: tuple[Via, ...]

    def joints(self) -> int:
        return len(self.start)


# Rows of d^k/ds^k of [s^5, s^4, s^3, s^2, s, 1] at s = 0 and s = 1, for k = 0..4.
def _basis(s: float, k: int) -> np.ndarray:
    row = np.zeros(6)
    for i, power in enumerate(range(5, -1, -1)):
        if power >= k:
            coef = 1.0
            for j in range(k):
                coef *= power - j
            row[i] = coef * s ** (power - k)
    return row


_B0 = [_basis(0.0, k) for k in range(5)]
_B1 = [_basis(1.0, k) for k in range(5)]


def quintic_spline(points: Sequence[float], durations_s: Sequence[float]) -> np.ndarray:
    """Coefficients (n x 6, a5..a0 on s in [0, 1]) of the clamped C4 quintic spline."""
    n = len(durations_s)
    if len(points) != n + 1:
        raise TrajectoryError(f"{len(points)} points for {n} segments")
    if n == 0:
        raise TrajectoryError("a move needs at least one segment")
    T = np.asarray(durations_s, dtype=float)
    if not np.all(np.isfinite(T)) or np.any(T <= 0):
        raise TrajectoryError("segment durations must be positive")
    A = np.zeros((6 * n, 6 * n))
    b = np.zeros(6 * n)
    r = 0

    def put(seg: int, row: np.ndarray, scale: float) -> None:
        A[r, 6 * seg:6 * seg + 6] += row * scale

    for i in range(n):  # positions at both ends of every segment
        put(i, _B0[0], 1.0)
        b[r] = points[i]
        r += 1
        put(i, _B1[0], 1.0)
        b[r] = points[i + 1]
        r += 1
    for i in range(n - 1):  # derivatives 1..4 in time agree at interior vias
        for k in range(1, 5):
            put(i, _B1[k], 1.0 / T[i] ** k)
            put(i + 1, _B0[k], -1.0 / T[i + 1] ** k)
            r += 1
    for k in (1, 2):  # rest at both ends
        put(0, _B0[k], 1.0)
        r += 1
        put(n - 1, _B1[k], 1.0)
        r += 1
    return np.linalg.solve(A, b).reshape(n, 6)


def location_tables(go: GoTable) -> list[list[LocationSegment]]:
    """One table of location segments per joint for a GO table."""
    if not go.vias:
        raise TrajectoryError("a GO table needs at least one via")
    m = go.joints()
    for k, via in enumerate(go.vias):
        if len(via.positions) != m:
            raise TrajectoryError(f"via {k} has {len(via.positions)} joints, the start has {m}")
        if via.duration_ms <= 0:
            raise TrajectoryError(f"via {k}: duration must be positive, got {via.duration_ms}")
    durations = [v.duration_ms * 1e-3 for v in go.vias]
    tables = []
    for j in range(m):
        pts = [go.start[j], *(v.positions[j] for v in go.vias)]
        coef = quintic_spline(pts, durations)
        tables.append([LocationSegment(_quintic(coef[i]), v.duration_ms, v.then_tag,
                                       v.frame)
                       for i, v in enumerate(go.vias)])
    return tables


class Plan:
    """A joint's table made ready to be evaluated at every SYNC: where each segment starts
    and ends and its coefficients as floats, worked out once instead of at each call (the host
    evaluates each streamed joint's plan several times per SYNC: its target, the inverse
    dynamics' motion, the recorder's sample). The sums are those of :func:`plan_at`, which is
    this class used once."""

    __slots__ = ("_segments", "table")

    def __init__(self, table: Sequence[LocationSegment]) -> None:
        self.table = table
        segments = []
        start = 0.0
        for seg in table:
            T = seg.duration_ms * 1e-3
            segments.append((start, start + T, T, tuple(float(c) for c in seg.coefficients)))
            start += T
        self._segments = segments

    def locate(self, t: float) -> tuple[int, float]:
        """The segment the table is in at time t (s since its start) and the normalised
        time in it; past the end: the last segment at s = 1."""
        for k, (start, end, T, _) in enumerate(self._segments):
            if t < end:
                s = (t - start) / T
                return k, s if s > 0.0 else 0.0  # (max(0.0, s), without the call)
        return len(self._segments) - 1, 1.0

    def at(self, t: float) -> tuple[int, float, float, float]:
        """The segment, and the position, velocity and acceleration the table asks for at
        time t: Horner's rule in plain floats."""
        k, s = self.locate(t)
        segments = self._segments
        _, _, T, c = segments[k]
        a5, a4, a3, a2, a1, a0 = c
        if s >= 1.0 and k == len(segments) - 1:
            return k, a5 + a4 + a3 + a2 + a1 + a0, 0.0, 0.0
        p = ((((a5 * s + a4) * s + a3) * s + a2) * s + a1) * s + a0
        v = (((5 * a5 * s + 4 * a4) * s + 3 * a3) * s + 2 * a2) * s + a1
        a = ((20 * a5 * s + 12 * a4) * s + 6 * a3) * s + 2 * a2
        return k, p, v / T, a / (T * T)


def segment_at(table: Sequence[LocationSegment], t: float) -> tuple[int, float]:
    """The segment a joint's table is in at time t (s since its start) and the normalised
    time in it; past the end: the last segment at s = 1."""
    return Plan(table).locate(t)


def plan_at(table: Sequence[LocationSegment], t: float) -> tuple[float, float, float]:
    """Position, velocity and acceleration a joint's table asks for at time t. Horner's rule
    in plain floats (:class:`Plan`): the host calls this per joint and SYNC, where numpy's
    polyval and polyder on six coefficients cost some 15 us a call (tests compare it with
    them)."""
    _, p, v, a = Plan(table).at(t)
    return p, v, a


def segment_range(seg: LocationSegment) -> tuple[float, float]:
    """Exact minimum and maximum of a segment's position over s in [0, 1]."""
    c = np.array(seg.coefficients)
    candidates = [0.0, 1.0]
    for root in np.roots(np.polyder(c)) if np.any(c[:5]) else []:
        if abs(root.imag) < 1e-12 and 0.0 < root.real < 1.0:
            candidates.append(float(root.real))
    values = np.polyval(c, candidates)
    return float(values.min()), float(values.max())


def check_limits(tables: Sequence[Sequence[LocationSegment]],
                 limits: Sequence[tuple[float, float]], names: Sequence[str],
                 start: Sequence[float] | None = None,
                 joints: Sequence[int] | None = None) -> None:
    """Refuse tables that leave [L1, L2] anywhere; entering a warning track is allowed. Only
    the ``joints`` that move are checked (default: all); a joint measured just outside a
    limit where the move begins (a boom resting on its end stop) may start there, but not go
    further out."""
    for j, (table, (lo, hi)) in enumerate(zip(tables, limits, strict=True)):
        if joints is not None and j not in joints:
            continue
        if start is not None:
            lo, hi = min(lo, start[j]), max(hi, start[j])
        eps = 1e-9 * (hi - lo)  # rounding of a move that starts or ends at a limit
        for i, seg in enumerate(table):
            a, b = segment_range(seg)
            if a < lo - eps or b > hi + eps:
                side = f"below L1 = {lo:g}" if a < lo - eps else f"above L2 = {hi:g}"
                reached = a if a < lo - eps else b
                raise TrajectoryError(f"joint {names[j]}, segment {i}: reaches {reached:.4g}, "
                                      f"{side}")
