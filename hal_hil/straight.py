"""Straight moves: the tool kept on the line between frames within a deviation (issue 12).

A joint-space spline through a move's frames takes the tool along a curve. A STRAIGHT move
keeps it on the straight line between consecutive frames (the start's tool frame, the
departure, each via, the approach, the goal) to within ``deviation`` by adding vias on that
line: positions evenly along it, rotations along the shortest turn (slerp), each added via's
time an equal share of its segment's. :func:`straight_go_table` starts with none and doubles a
segment's vias while the planned path strays further than the deviation: the planned joint
spline is sampled at the quarter points of each piece and taken through the forward
kinematics. A segment still off the line with ``MAX_PIECES`` pieces is refused, naming it.

Pure logic: the kinematics come in as functions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hal_hil.frame_moves import FrameVia, Solve, solve_frames
from hal_hil.frames import Frame, axis_angle, rot
from hal_hil.kinematics import KinematicsError
from hal_hil.trajectory import GoTable, location_tables

MAX_PIECES = 64  # vias per segment at the most (the tables hold 64 segments in all)
SAMPLES = (0.25, 0.5, 0.75)  # where each piece of the planned path is checked


def between(a: Frame, b: Frame, t: float) -> Frame:
    """The frame ``t`` (0..1) of the way from ``a`` to ``b``: on the line, turned along the
    shortest rotation from a's to b's."""
    axis, angle = axis_angle(a.rotation.T @ b.rotation)
    return Frame(a.rotation @ rot(axis, angle * t), a.position + (b.position - a.position) * t)


def _distance_to_line(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    n = float(ab @ ab)
    t = 0.0 if n == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / n))
    return float(np.linalg.norm(p - (a + ab * t)))


def _split(ms: int, n: int) -> list[int]:
    """``ms`` in ``n`` whole-millisecond shares (the first ones take the remainder)."""
    base, extra = divmod(ms, n)
    return [base + (1 if k < extra else 0) for k in range(n)]


def straight_go_table(start: Sequence[float], frames: Sequence[FrameVia], solve: Solve,
                      forward: Callable[[Sequence[float]], Frame], deviation: float
                      ) -> tuple[GoTable, list[int]]:
    """The GO table through ``frames`` (departure and approach included) with the tool
    within ``deviation`` (m) of each straight segment, and the index of each given frame's via
    in it (the others are the added ones)."""
    if deviation <= 0:
        raise ValueError("a straight move's deviation must be positive")
    origin = forward(start)
    pieces = [1] * len(frames)
    while True:
        expanded: list[FrameVia] = []
        ends: list[int] = []
        prev = origin
        for fv, n in zip(frames, pieces, strict=True):
            for k, ms in enumerate(_split(fv.duration_ms, n), 1):
                expanded.append(FrameVia(fv.frame, fv.name, ms, fv.then_tag) if k == n else
                                FrameVia(between(prev, fv.frame, k / n), fv.name, ms))
            ends.append(len(expanded) - 1)
            prev = fv.frame
        go = solve_frames(start, expanded, solve)
        worst = _worst_per_segment(go, ends, origin, frames, forward)
        over = [i for i, w in enumerate(worst) if w > deviation]
        if not over:
            return go, ends
        for i in over:
            if pieces[i] >= MAX_PIECES:
                raise KinematicsError(
                    f"{frames[i].name}: the tool cannot keep within {deviation * 1e3:g} mm of "
                    f"the straight line there ({worst[i] * 1e3:.3g} mm with "
                    f"{MAX_PIECES} pieces): a joint's spline will not follow it")
            pieces[i] *= 2


def _worst_per_segment(go: GoTable, ends: list[int], origin: Frame,
                       frames: Sequence[FrameVia],
                       forward: Callable[[Sequence[float]], Frame]) -> list[float]:
    """Per given segment: the planned tool path's largest distance from its straight line."""
    tables = location_tables(go)
    worst = []
    first = 0
    a = origin.position
    for i, end in enumerate(ends):
        b = frames[i].frame.position
        w = 0.0
        for seg in range(first, end + 1):
            for s in SAMPLES:
                q = [float(t[seg].position(s)) for t in tables]
                w = max(w, _distance_to_line(forward(q).position, a, b))
        worst.append(w)
        first, a = end + 1, b
    return worst
