"""Frames: a rotation and a translation, as AL had them (issue 12).

A :class:`Frame` maps coordinates in its own system to the system it is given in: ``f * v`` is
``R v + p``. Composition is the product (``a * b`` is b expressed through a: first b, then a),
``~f`` the inverse, ``f.apply(v)`` the same as ``f * v`` for a vector. Angles are radians and
lengths metres (the language's units convert on the way in). Rotations are 3x3 orthonormal
matrices; :func:`rot` builds one about an axis (``X``, ``Y``, ``Z`` or any vector), as AL's
``ROT(axis, angle)``.

Pure logic: numpy, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

X = (1.0, 0.0, 0.0)
Y = (0.0, 1.0, 0.0)
Z = (0.0, 0.0, 1.0)
AXES = {"X": X, "Y": Y, "Z": Z}


class FrameError(ValueError):
    """A rotation that is not one, a zero axis, a malformed vector."""


def rot(axis: Sequence[float] | str, angle: float) -> np.ndarray:
    """The rotation by ``angle`` (rad, right-handed) about ``axis`` (Rodrigues)."""
    a = np.asarray(AXES[axis.upper()] if isinstance(axis, str) else axis, dtype=float)
    if a.shape != (3,):
        raise FrameError(f"an axis has 3 components, not {a.size}")
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise FrameError("a rotation's axis must not be the zero vector")
    x, y, z = a / n
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return np.array([[c + x * x * t, x * y * t - z * s, x * z * t + y * s],
                     [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
                     [z * x * t - y * s, z * y * t + x * s, c + z * z * t]])


def _vector(v: Sequence[float] | np.ndarray) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise FrameError(f"a vector has 3 components, not {a.size}")
    return a


@dataclass(frozen=True, eq=False)
class Frame:
    """Rotation ``rotation`` (3x3) and translation ``position`` (metres)."""

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=float)
        if r.shape != (3, 3) or not _proper_rotation(r.tolist()):
            raise FrameError("a frame's rotation must be a proper 3x3 rotation matrix")
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "position", _vector(self.position))

    @classmethod
    def at(cls, position: Sequence[float], rotation: np.ndarray | None = None) -> Frame:
        return cls(np.eye(3) if rotation is None else rotation, _vector(position))

    def __mul__(self, other: Frame | np.ndarray) -> Frame | np.ndarray:
        """A frame composed with ``other``; a vector (a point given in this frame) mapped
        into the outer frame, as the language's ``f * v``."""
        if isinstance(other, Frame):
            return Frame(self.rotation @ other.rotation,
                         self.rotation @ other.position + self.position)
        if isinstance(other, np.ndarray):
            return self.apply(other)
        return NotImplemented

    def __add__(self, d: np.ndarray) -> Frame:
        """The language's ``f + v``: this frame shifted by ``v`` in the outer frame."""
        if isinstance(d, np.ndarray):
            return self.shifted(d)
        return NotImplemented

    def __sub__(self, d: np.ndarray) -> Frame:
        if isinstance(d, np.ndarray):
            return self.shifted(-d)
        return NotImplemented

    def apply(self, v: Sequence[float]) -> np.ndarray:
        """The point ``v`` (given in this frame) in the frame this one is given in."""
        return self.rotation @ _vector(v) + self.position

    def turn(self, v: Sequence[float]) -> np.ndarray:
        """The direction ``v``: rotated, not moved."""
        return self.rotation @ _vector(v)

    def __invert__(self) -> Frame:
        rt = self.rotation.T
        return Frame(rt, -rt @ self.position)

    def shifted(self, d: Sequence[float]) -> Frame:
        """This frame moved by ``d`` (given in the outer frame), its rotation kept."""
        return Frame(self.rotation, self.position + _vector(d))

    def along(self, axis: Sequence[float], distance: float) -> Frame:
        """This frame moved ``distance`` along its own ``axis`` (the tool axis: AL's approach
        and departure points are such shifts of the goal and of the start)."""
        return Frame(self.rotation, self.position + self.rotation @ _vector(axis) * distance)

    def close_to(self, other: Frame, pos_tol: float = 1e-9, rot_tol: float = 1e-9) -> bool:
        """Equal within ``pos_tol`` metres and ``rot_tol`` radians of rotation."""
        return (float(np.linalg.norm(self.position - other.position)) <= pos_tol
                and rotation_angle(self.rotation.T @ other.rotation) <= rot_tol)

    def __repr__(self) -> str:
        p = ", ".join(f"{x:.6g}" for x in self.position)
        return f"Frame(position=({p}), rotation={np.round(self.rotation, 6).tolist()})"


def axis_angle(r: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit axis and angle (0 to pi) of the rotation ``r`` (the axis is Z for none)."""
    angle = rotation_angle(r)
    if angle < 1e-12:
        return np.array(Z), 0.0
    if math.pi - angle < 1e-6:  # half a turn: the axis from the symmetric part
        m = (r + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(m)))
        a = m[:, k] / math.sqrt(max(m[k, k], 1e-300))
    else:
        a = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return a / float(np.linalg.norm(a)), angle


def text(value: object) -> str:
    """A value as PRINT shows it, in SI: a vector ``(x, y, z)``, a frame
    ``FRAME(ROT((ax, ay, az), angle), (x, y, z))`` with the angle in rad, a number ``%.6g``."""
    if isinstance(value, str):
        return value
    if isinstance(value, Frame):
        a, angle = axis_angle(value.rotation)
        return f"FRAME(ROT({text(a)}, {angle:.6g}), {text(value.position)})"
    if isinstance(value, np.ndarray):
        return "(" + ", ".join(f"{x:.6g}" for x in value) + ")"
    return f"{value:.6g}"


def _proper_rotation(m: list[list[float]], tol: float = 1e-9) -> bool:
    """Orthonormal rows, determinant +1 (in floats: numpy's small-matrix calls cost more)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    rows = ((a, b, c), (d, e, f), (g, h, i))
    for j in range(3):
        for k in range(j, 3):
            dot = sum(x * y for x, y in zip(rows[j], rows[k], strict=True))
            if abs(dot - (1.0 if j == k else 0.0)) > tol:
                return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0


def rotation_angle(r: np.ndarray) -> float:
    """The angle (rad) of the rotation ``r`` about its axis, 0 to pi (by atan2 of the sine
    and the cosine: acos alone loses half the digits near 0)."""
    s = 0.5 * math.sqrt((r[2, 1] - r[1, 2]) ** 2 + (r[0, 2] - r[2, 0]) ** 2
                        + (r[1, 0] - r[0, 1]) ** 2)
    return math.atan2(s, (float(np.trace(r)) - 1.0) / 2.0)


IDENTITY = Frame()
