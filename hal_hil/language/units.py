"""Units, dimensions, and the dimension checking of expressions.

A program's numbers carry units (``30 deg``, ``250 mm``, ``20 N*m``); the compiler converts them
to SI (rad, m, s, N m, N), the units the runtime computes in, and checks dimensions through
every expression so that a length never reaches a revolute joint. Angles count as a dimension of
their own (not SI's dimensionless radian): that is what tells a revolute coordinate from a
prismatic one. A dimension is a vector of exponents over (angle, length, time, force); torque is
force times length, so ``15 N * 0.2 m`` is a torque. Truth values are dimensionless numbers (0
false, else true), as the runtime's expressions have them.

Constant subexpressions are folded with the runtime's own ``evaluate``, so the compiler and the
runtime agree on what a constant is, and a constant goal can be checked against joint limits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from hal_hil.language import geometry
from hal_hil.language.syntax import CompileError
from hal_hil.language.tree import Bin, Call, Expr, Name, Num, Pos, Unary
from hal_hil.runtime.expressions import (
    FUNCTIONS,
    HAND_FUNCTIONS,
    JOINT_FUNCTIONS,
    SENSOR_FUNCTIONS,
    ProgramError,
    Unknown,
    evaluate,
)

Dim = tuple[int, int, int, int]  # exponents of angle, length, time, force

NONE: Dim = (0, 0, 0, 0)
ANGLE: Dim = (1, 0, 0, 0)
LENGTH: Dim = (0, 1, 0, 0)
TIME: Dim = (0, 0, 1, 0)
FORCE: Dim = (0, 0, 0, 1)
TORQUE: Dim = (0, 1, 0, 1)
ANGULAR_VELOCITY: Dim = (1, 0, -1, 0)
LINEAR_VELOCITY: Dim = (0, 1, -1, 0)

# unit spelling (lower case, as the lexer's UNIT token allows) -> (SI factor, dimension, shown as)
UNITS: dict[str, tuple[float, Dim, str]] = {
    "deg": (math.pi / 180.0, ANGLE, "deg"),
    "rad": (1.0, ANGLE, "rad"),
    "mm": (1e-3, LENGTH, "mm"),
    "cm": (1e-2, LENGTH, "cm"),
    "m": (1.0, LENGTH, "m"),
    "ms": (1e-3, TIME, "ms"),
    "s": (1.0, TIME, "s"),
    "sec": (1.0, TIME, "s"),
    "n*m": (1.0, TORQUE, "N*m"),
    "nm": (1.0, TORQUE, "N*m"),
    "n": (1.0, FORCE, "N"),
    "rad/s": (1.0, ANGULAR_VELOCITY, "rad/s"),
    "deg/s": (math.pi / 180.0, ANGULAR_VELOCITY, "deg/s"),
    "m/s": (1.0, LINEAR_VELOCITY, "m/s"),
    "mm/s": (1e-3, LINEAR_VELOCITY, "mm/s"),
}

_NAMES = {
    NONE: "a dimensionless number", ANGLE: "an angle", LENGTH: "a length", TIME: "a time",
    FORCE: "a force", TORQUE: "a torque", ANGULAR_VELOCITY: "an angular velocity",
    LINEAR_VELOCITY: "a linear velocity",
}
_SI = {ANGLE: "rad", LENGTH: "m", TIME: "s", FORCE: "N", TORQUE: "N*m",
       ANGULAR_VELOCITY: "rad/s", LINEAR_VELOCITY: "m/s"}
_BASE = ("rad", "m", "s", "N")


def unit(spelling: str) -> tuple[float, Dim, str]:
    """The factor to SI, the dimension and the display name of a unit as written."""
    return UNITS[spelling.lower()]


def dim_name(dim: Dim) -> str:
    """A dimension in words, with its article, for error messages."""
    if dim in _NAMES:
        return _NAMES[dim]
    parts = [b if e == 1 else f"{b}^{e}" for b, e in zip(_BASE, dim, strict=True) if e]
    return f"a quantity in {'*'.join(parts)}"


def si_unit(dim: Dim) -> str:
    """The SI unit a value of this dimension is shown in ('' when there is none)."""
    return _SI.get(dim, "")


def mul(a: Dim, b: Dim) -> Dim:
    return tuple(x + y for x, y in zip(a, b, strict=True))  # type: ignore[return-value]


def div(a: Dim, b: Dim) -> Dim:
    return tuple(x - y for x, y in zip(a, b, strict=True))  # type: ignore[return-value]


def show(value_si: float, shown_as: str | None, dim: Dim) -> str:
    """A constant as the program wrote it (in ``shown_as``), with SI beside it when different:
    ``120 deg``, ``80.21 deg (1.4 rad)``."""
    si = si_unit(dim)
    if shown_as is None or shown_as == si:
        return f"{value_si:.4g} {si}".rstrip()
    factor = UNITS[shown_as.lower()][0]
    return f"{value_si / factor:.4g} {shown_as} ({value_si:.4g} {si})"


def show_plain(value_si: float, shown_as: str | None, dim: Dim) -> str:
    """A constant in the unit it was written in, without the SI equivalent."""
    if shown_as is None:
        return f"{value_si:.4g} {si_unit(dim)}".rstrip()
    return f"{value_si / UNITS[shown_as.lower()][0]:.4g} {shown_as}"


@dataclass(frozen=True)
class Val:
    """A checked expression: its tree, dimension, value if constant (SI), unit to show it in."""

    tree: tuple
    dim: Dim
    const: float | None = None
    shown: str | None = None
    kind: str = "scalar"  # or "vector", "rot", "frame" (hal_hil.language.geometry)


class JointLike(Protocol):
    name: str
    prismatic: bool


_COMPARE = {"<", "<=", ">", ">=", "==", "!="}


class ExpressionChecker:
    """Expressions -> trees with dimensions; the compiler supplies names and errors."""

    def err(self, pos: Pos, reason: str) -> CompileError:
        raise NotImplementedError

    def variable(self, e: Name) -> tuple[str, Dim]:
        """The variable's spelling in code and its dimension now."""
        raise NotImplementedError

    def joint(self, e: Name) -> JointLike:
        raise NotImplementedError

    def event(self, e: Name) -> int:
        """The index of a declared event (the compiler's)."""
        raise NotImplementedError

    def hand_name(self, e: Name) -> str:
        """The hand a GRIP or OPENING names (the compiler's)."""
        raise NotImplementedError

    def uses_sensor(self, e: Call) -> None:
        """A FORCE or MOMENT call (the compiler checks there is a sensor to ask)."""

    def value_kind(self, name: str) -> str:
        """A variable's kind: "scalar" unless declared FRAME, VECTOR or ROT."""
        return "scalar"

    def number(self, v: Val, e: Expr, what: str) -> Val:
        """``v`` if it is a number (not a vector, rotation or frame)."""
        if v.kind != "scalar":
            raise self.err(e.pos, f"{what} must be a number, got {geometry.kind_name(v)} "
                                  f"({e.text})")
        return v

    def time(self, e: Expr, what: str = "a DURATION", zero: bool = False) -> Val:
        v = self.number(self.expr(e), e, what)
        if v.dim != TIME:
            raise self.err(e.pos, f"{what} must be a time, got {dim_name(v.dim)} ({e.text})")
        if v.const is not None and (v.const < 0 or (v.const == 0 and not zero)):
            raise self.err(e.pos, f"{what} must be {'>= 0' if zero else 'positive'}, "
                                  f"got {e.text}")
        return v

    def condition(self, e: Expr) -> Val:
        v = self.number(self.expr(e), e, "a condition")
        if v.dim != NONE:
            raise self.err(e.pos, f"a condition must be a comparison or a dimensionless "
                                  f"number, got {dim_name(v.dim)} ({e.text})")
        return v

    def fold(self, tree: tuple, parts: Sequence[Val], dim: Dim, shown: str | None,
             pos: Pos) -> Val:
        if any(p.const is None for p in parts):
            return Val(tree, dim, None, shown)
        try:
            value = float(evaluate(tree, Unknown()))  # (a constant tree asks nothing)
        except ProgramError as exc:
            raise self.err(pos, str(exc)) from None
        return Val(("num", value), dim, value, shown)

    def expr(self, e: Expr) -> Val:
        if isinstance(e, Num):
            if e.unit is None:
                return Val(("num", e.value), NONE, e.value)
            factor, dim, shown = unit(e.unit)
            return Val(("num", e.value * factor), dim, e.value * factor, shown)
        if isinstance(e, Name):
            name, dim = self.variable(e)
            return Val(("var", name), dim, kind=self.value_kind(name))
        if isinstance(e, Unary):
            v = self.expr(e.operand)
            if e.op == "NOT":
                self.truth(v, e.operand, "NOT")
                return self.fold(("not", v.tree), [v], NONE, None, e.pos)
            if v.kind == "vector":
                return Val(("neg", v.tree), v.dim, kind="vector")
            self.number(v, e.operand, "what unary '-' negates")
            return self.fold(("neg", v.tree), [v], v.dim, v.shown, e.pos)
        if isinstance(e, Bin):
            return self.binary(e)
        if isinstance(e, Call):
            return self.call(e)
        raise self.err(e.pos, "a string can only be PRINTed")

    def truth(self, v: Val, e: Expr, op: str) -> None:
        if v.dim != NONE or v.kind != "scalar":
            raise self.err(e.pos, f"{op} needs truth values, got {dim_name(v.dim)} ({e.text})")

    def binary(self, e: Bin) -> Val:
        a, b = self.expr(e.left), self.expr(e.right)
        if a.kind != "scalar" or b.kind != "scalar":
            return geometry.binary(self, e, a, b)
        da, db = dim_name(a.dim), dim_name(b.dim)
        ta, tb = e.left.text, e.right.text
        op, shown = e.op, None
        if op in ("AND", "OR"):
            self.truth(a, e.left, op)
            self.truth(b, e.right, op)
            dim = NONE
        elif op in ("+", "-") or op in _COMPARE:
            if a.dim != b.dim:
                reason = {"+": f"cannot add {da} ({ta}) and {db} ({tb})",
                          "-": f"cannot subtract {db} ({tb}) from {da} ({ta})"}
                raise self.err(e.op_pos, reason.get(op, f"cannot compare {da} ({ta}) "
                                                        f"with {db} ({tb})"))
            dim, shown = (NONE, None) if op in _COMPARE else (a.dim, a.shown or b.shown)
        elif op == "*":
            dim = mul(a.dim, b.dim)
            shown = a.shown if b.dim == NONE else b.shown if a.dim == NONE else None
        else:
            dim = div(a.dim, b.dim)
            shown = a.shown if b.dim == NONE else None
        return self.fold(("bin", op, a.tree, b.tree), [a, b], dim, shown, e.op_pos)

    def call(self, e: Call) -> Val:
        v = self.plain_call(e)
        return v if e.unit is None else geometry.scaled(self, e, v)

    def plain_call(self, e: Call) -> Val:
        fn, args = e.name.upper(), e.args
        if fn in geometry.FUNCTIONS:
            return geometry.call(self, e)
        if fn in JOINT_FUNCTIONS:
            if len(args) != 1 or not isinstance(args[0], Name):
                raise self.err(e.pos, f"{fn} takes one joint, as in {fn}(j1_waist)")
            j = self.joint(args[0])
            base = LENGTH if j.prismatic else ANGLE
            dim = {"THETA": base, "ERROR": base, "VELOCITY": div(base, TIME),
                   "TORQUE": FORCE if j.prismatic else TORQUE}[fn]
            return Val(("call", fn, (("joint", j.name),)), dim)
        if fn in SENSOR_FUNCTIONS:
            axis = args[0].name.lower() if len(args) == 1 and isinstance(args[0], Name) else ""
            if axis not in ("x", "y", "z"):
                raise self.err(e.pos, f"{fn} takes one of the sensor's axes X, Y, Z, as in "
                                      f"{fn}(Z)")
            self.uses_sensor(e)
            return Val(("call", fn, (("axis", "xyz".index(axis)),)),
                       FORCE if fn == "FORCE" else TORQUE)
        if fn in HAND_FUNCTIONS:
            if len(args) != 1 or not isinstance(args[0], Name):
                raise self.err(e.pos, f"{fn} takes the hand, as in {fn}(hand)")
            return Val(("call", fn, (("hand", self.hand_name(args[0])),)),
                       FORCE if fn == "GRIP" else LENGTH)
        if fn == "SIGNALS":
            if len(args) != 1 or not isinstance(args[0], Name):
                raise self.err(e.pos, "SIGNALS takes one event, as in SIGNALS(ready)")
            return Val(("call", "SIGNALS", (("event", self.event(args[0])),)), NONE)
        if fn == "TIME":
            if args:
                raise self.err(e.pos, "TIME takes no arguments: TIME()")
            return Val(("call", "TIME", ()), TIME)
        if fn not in FUNCTIONS:
            names = ", ".join((*JOINT_FUNCTIONS, "TIME", "SIGNALS", *FUNCTIONS,
                               *geometry.FUNCTIONS, *SENSOR_FUNCTIONS, *HAND_FUNCTIONS))
            raise self.err(e.pos, f"unknown function '{e.name}' (the functions are {names})")
        arity = FUNCTIONS[fn][0]
        if len(args) != arity:
            raise self.err(e.pos, f"{fn} takes {arity} argument{'s' * (arity != 1)}, "
                                  f"got {len(args)}")
        vals = [self.number(self.expr(a), a, f"{fn}'s argument") for a in args]
        if arity == 2 and vals[0].dim != vals[1].dim:
            raise self.err(e.pos, f"{fn} of {dim_name(vals[0].dim)} ({args[0].text}) and "
                                  f"{dim_name(vals[1].dim)} ({args[1].text})")
        return self.fold(("call", fn, tuple(v.tree for v in vals)), vals, vals[0].dim,
                         vals[0].shown, e.pos)
