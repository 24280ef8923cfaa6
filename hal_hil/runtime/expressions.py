"""Expressions of interpretable code: trees of tuples, evaluated against an environment.

Forms (values in SI units: rad or m, s, N m; a condition is a number, 0 false, else true):

* ``("num", v)``, ``("str", s)`` (PRINT only), ``("var", name)``, ``("joint", name)`` (the
  argument of a joint function)
* ``("bin", op, a, b)`` with op in ``+ - * / < <= > >= == != AND OR``; ``("neg", a)``,
  ``("not", a)``
* ``("call", f, args)``: ``THETA(j)`` joint position, ``VELOCITY(j)``, ``TORQUE(j)`` actual
  torque (0x6077 where the drive maps it, in N m or N), ``ERROR(j)`` following error (planned
  minus actual while a device moves the joint, else 0), ``TIME()`` seconds since the program
  began, ``SIGNALS(e)`` signals of event e not yet taken by a WAIT (its argument
  ``("event", index)``: a monitor can watch for an event without taking it), ``ABS(x)``,
  ``MIN(a, b)``, ``MAX(a, b)``; ``FORCE(a)``, ``MOMENT(a)`` the wrist sensor's force (N) and
  moment (N m) along its axis a (``("axis", 0|1|2)``: X, Y, Z); ``GRIP(h)``, ``OPENING(h)`` the
  hand's grip force (N) and opening (m) (``("hand", name)``).
* frames (issue 12): ``("vec", (x, y, z))`` a constant vector (the axes X, Y, Z);
  ``FRAME(r, v)``, ``ROT(axis, angle)``, ``VECTOR(x, y, z)``, ``INV(f)``, ``POS(f)``,
  ``ORIENT(f)``, ``NORM(v)`` (``GEOMETRY``). At run time a vector is a numpy array of 3, a
  rotation or a frame a :class:`~hal_hil.frames.Frame` (a rotation's translation is zero), so
  ``*`` composes frames and maps a vector through one, ``f + v`` shifts a frame.

Evaluation is pure: everything outside the tree comes from the :class:`Environment`.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from hal_hil.frames import Frame, rot
from hal_hil.runtime.code import Expr


class ProgramError(RuntimeError):
    """A program failed at run time; the message names the place (file:line:column)."""


class Environment(Protocol):
    def variable(self, name: str) -> float: ...

    def joint(self, quantity: str, name: str) -> float: ...

    def now(self) -> float: ...

    def signals(self, event: int) -> int: ...

    def sensor(self, quantity: str, axis: int) -> float:
        """FORCE or MOMENT along the wrist sensor's axis 0, 1, 2 (N, N m)."""
        ...

    def hand_value(self, quantity: str, hand: str) -> float:
        """GRIP (N) or OPENING (m) of the hand."""
        ...


class Unknown:
    """The environment of a constant expression: everything outside the tree is unknown, and
    asking for it is a ProgramError naming what was asked (the compiler's constant folding;
    the check of constant frames before a run, which knows some variables: a subclass)."""

    def variable(self, name: str) -> Any:
        raise ProgramError(name)

    def joint(self, quantity: str, name: str) -> float:
        raise ProgramError(name)

    def now(self) -> float:
        raise ProgramError("TIME")

    def signals(self, event: int) -> int:
        raise ProgramError("SIGNALS")

    def sensor(self, quantity: str, axis: int) -> float:
        raise ProgramError(quantity)

    def hand_value(self, quantity: str, hand: str) -> float:
        raise ProgramError(quantity)


JOINT_FUNCTIONS = ("THETA", "VELOCITY", "TORQUE", "ERROR")
SENSOR_FUNCTIONS = ("FORCE", "MOMENT")  # the wrist force/torque sensor, its own axes
HAND_FUNCTIONS = ("GRIP", "OPENING")  # the hand's grip force (N) and opening (m)
FUNCTIONS = {"ABS": (1, abs), "MIN": (2, min), "MAX": (2, max)}
GEOMETRY: dict[str, tuple[int, Callable]] = {
    "FRAME": (2, lambda r, v: Frame(r.rotation, v)),
    "ROT": (2, lambda axis, angle: Frame(rot(axis, angle))),
    "VECTOR": (3, lambda x, y, z: np.array((x, y, z), dtype=float)),
    "INV": (1, lambda f: ~f),
    "POS": (1, lambda f: f.position.copy()),
    "ORIENT": (1, lambda f: Frame(f.rotation)),
    "NORM": (1, lambda v: float(np.linalg.norm(v))),
}
_BIN: dict[str, Callable[[float, float], float]] = {
    "+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv,
    "<": lambda a, b: float(a < b), "<=": lambda a, b: float(a <= b),
    ">": lambda a, b: float(a > b), ">=": lambda a, b: float(a >= b),
    "==": lambda a, b: float(a == b), "!=": lambda a, b: float(a != b),
}


def evaluate(x: Expr, env: Environment) -> Any:
    """A number (a truth value is one), a string, a vector or a frame."""
    kind = x[0]
    if kind == "num":
        return x[1]
    if kind == "var":
        return env.variable(x[1])
    if kind == "bin":
        op = x[1]
        if op == "AND":
            return float(bool(evaluate(x[2], env)) and bool(evaluate(x[3], env)))
        if op == "OR":
            return float(bool(evaluate(x[2], env)) or bool(evaluate(x[3], env)))
        a, b = evaluate(x[2], env), evaluate(x[3], env)
        if op == "/" and b == 0:
            raise ProgramError("division by zero")
        return _BIN[op](a, b)
    if kind == "neg":
        return -evaluate(x[1], env)
    if kind == "not":
        return float(not evaluate(x[1], env))
    if kind == "str":
        return x[1]
    if kind == "vec":
        return np.array(x[1], dtype=float)
    if kind == "call":
        name, args = x[1], x[2]
        if name in JOINT_FUNCTIONS:
            return env.joint(name, args[0][1])
        if name == "TIME":
            return env.now()
        if name == "SIGNALS":
            return float(env.signals(args[0][1]))
        if name in SENSOR_FUNCTIONS:
            return env.sensor(name, args[0][1])
        if name in HAND_FUNCTIONS:
            return env.hand_value(name, args[0][1])
        arity, fn = FUNCTIONS[name] if name in FUNCTIONS else GEOMETRY[name]
        if len(args) != arity:
            raise ProgramError(f"{name} takes {arity} argument{'s' * (arity > 1)}")
        return fn(*(evaluate(a, env) for a in args))
    raise ProgramError(f"cannot evaluate {x!r}")


def truth(x: Expr, env: Environment) -> bool:
    return bool(evaluate(x, env))
