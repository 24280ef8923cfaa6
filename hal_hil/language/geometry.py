"""Checking the language's geometric values: vectors, rotations and frames (issue 12).

A value has a *kind* besides its dimension: ``scalar`` (what the rest of the checker deals
in), ``vector`` (three components of one dimension: a position in metres, an axis without
dimension, a force), ``rot`` (a rotation) or ``frame`` (a rotation and a position in metres).
The rules, as AL had them:

* ``FRAME(r, v)``: r a rotation, v a length vector; ``ROT(axis, angle)``: the axis a vector of
  any dimension (only its direction counts; ``X``, ``Y`` and ``Z`` there are the unit axes),
  the angle an angle; ``VECTOR(a, b, c)``: three numbers of one dimension.
* ``INV(f)`` (a frame or rotation), ``POS(f)`` its position vector, ``ORIENT(f)`` its rotation,
  ``NORM(v)`` a vector's length (a number of the vector's dimension).
* ``*``: frame or rotation times frame or rotation composes (a frame unless both are
  rotations); a frame or rotation times a vector maps the vector (a frame only maps a length
  vector: a point); a vector times or divided by a number scales it.
* ``+``, ``-`` of two vectors of one dimension; ``frame + v`` and ``frame - v`` shift a frame
  by a length vector in the outer frame; unary ``-`` of a vector.
* Nothing else: no comparison, truth value or joint coordinate is a vector or a frame.

At run time (``hal_hil.runtime.expressions``) a vector is a numpy array and a rotation a
:class:`~hal_hil.frames.Frame` with no translation, so the trees are the ordinary ``bin`` and
``call`` forms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hal_hil.language import units as u  # (units uses this module: names read at call time)
from hal_hil.language.tree import Bin, Call, Name

if TYPE_CHECKING:
    from hal_hil.language.units import ExpressionChecker, Val

FUNCTIONS = ("FRAME", "ROT", "VECTOR", "INV", "POS", "ORIENT", "NORM")
AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
KINDS = {"scalar": "a number", "vector": "a vector", "rot": "a rotation", "frame": "a frame"}


def kind_name(v: Val) -> str:
    """A value's kind in words, with its dimension for numbers and vectors."""
    if v.kind == "vector":
        return "a vector" if v.dim == u.NONE else f"a vector of {u.dim_name(v.dim)[2:]}s"
    if v.kind == "scalar":
        return u.dim_name(v.dim)
    return KINDS[v.kind]


def _want(ck: ExpressionChecker, v: Val, e, kinds: tuple[str, ...], what: str) -> None:
    if v.kind not in kinds:
        raise ck.err(e.pos, f"{what} must be {' or '.join(KINDS[k] for k in kinds)}, "
                            f"got {kind_name(v)} ({e.text})")


def axis(ck: ExpressionChecker, e) -> Val:
    """ROT's first argument: X, Y, Z or a vector expression."""
    if isinstance(e, Name) and e.name.lower() in AXES:
        return u.Val(("vec", AXES[e.name.lower()]), u.NONE, kind="vector")
    v = ck.expr(e)
    _want(ck, v, e, ("vector",), "ROT's axis")
    return v


def call(ck: ExpressionChecker, e: Call) -> Val:
    fn, args = e.name.upper(), e.args
    arity = {"FRAME": 2, "ROT": 2, "VECTOR": 3}.get(fn, 1)
    if len(args) != arity:
        raise ck.err(e.pos, f"{fn} takes {arity} argument{'s' * (arity != 1)}, got {len(args)}")
    if fn == "ROT":
        a, angle = axis(ck, args[0]), ck.expr(args[1])
        if angle.kind != "scalar" or angle.dim != u.ANGLE:
            raise ck.err(args[1].pos, f"ROT's angle must be an angle, got {kind_name(angle)} "
                                      f"({args[1].text})")
        return u.Val(("call", fn, (a.tree, angle.tree)), u.NONE, kind="rot")
    vals = [ck.expr(a) for a in args]
    if fn == "VECTOR":
        for v, a in zip(vals, args, strict=True):
            _want(ck, v, a, ("scalar",), "a VECTOR component")
        if len({v.dim for v in vals}) > 1:
            raise ck.err(e.pos, "a VECTOR's components must have one dimension: "
                                + ", ".join(f"{a.text} is {u.dim_name(v.dim)}"
                                            for v, a in zip(vals, args, strict=True)))
        return u.Val(("call", fn, tuple(v.tree for v in vals)), vals[0].dim, kind="vector")
    if fn == "FRAME":
        _want(ck, vals[0], args[0], ("rot",), "FRAME's first argument (its rotation)")
        _want(ck, vals[1], args[1], ("vector",), "FRAME's second argument (its position)")
        if vals[1].dim != u.LENGTH:
            raise ck.err(args[1].pos, f"a frame's position is a vector of lengths, got "
                                      f"{kind_name(vals[1])} ({args[1].text})")
        return u.Val(("call", fn, (vals[0].tree, vals[1].tree)), u.NONE, kind="frame")
    v, a = vals[0], args[0]
    if fn == "NORM":
        _want(ck, v, a, ("vector",), "NORM's argument")
        return u.Val(("call", fn, (v.tree,)), v.dim)
    _want(ck, v, a, ("frame", "rot") if fn == "INV" else ("frame",), f"{fn}'s argument")
    kind, dim = {"INV": (v.kind, u.NONE), "POS": ("vector", u.LENGTH),
                 "ORIENT": ("rot", u.NONE)}[fn]
    return u.Val(("call", fn, (v.tree,)), dim, kind=kind)


def scaled(ck: ExpressionChecker, e: Call, v: Val) -> Val:
    """A call followed by a unit (``VECTOR(400, 0, 200) mm``): its value times the unit."""
    assert e.unit is not None
    factor, dim, shown = u.unit(e.unit)
    if v.kind not in ("scalar", "vector"):
        raise ck.err(e.pos, f"a unit scales a number or a vector, not {kind_name(v)} "
                            f"({e.text})")
    return u.Val(("bin", "*", v.tree, ("num", factor)), u.mul(v.dim, dim), None, shown, v.kind)


def binary(ck: ExpressionChecker, e: Bin, a: Val, b: Val) -> Val:
    """``a op b`` where either side is a vector, a rotation or a frame."""
    op, ka, kb = e.op, a.kind, b.kind
    tree = ("bin", op, a.tree, b.tree)
    what = f"{kind_name(a)} ({e.left.text}) {op} {kind_name(b)} ({e.right.text})"
    if op == "*":
        if ka in ("frame", "rot") and kb in ("frame", "rot"):
            return u.Val(tree, u.NONE, kind="rot" if ka == kb == "rot" else "frame")
        if ka in ("frame", "rot") and kb == "vector":
            if ka == "frame" and b.dim != u.LENGTH:
                raise ck.err(e.op_pos, f"a frame maps a point (a vector of lengths): {what}")
            return u.Val(tree, b.dim, kind="vector")
        if {ka, kb} == {"vector", "scalar"}:
            return u.Val(tree, u.mul(a.dim, b.dim), kind="vector")
    elif op == "/" and ka == "vector" and kb == "scalar":
        return u.Val(tree, u.div(a.dim, b.dim), kind="vector")
    elif op in ("+", "-"):
        if ka == kb == "vector" and a.dim == b.dim:
            return u.Val(tree, a.dim, kind="vector")
        if ka == "frame" and kb == "vector" and b.dim == u.LENGTH:
            return u.Val(tree, u.NONE, kind="frame")
    raise ck.err(e.op_pos, f"cannot compute {what}")
