"""The motion language's syntax tree: small frozen dataclasses, each with the 1-based
``(line, column)`` of its first token, and expressions with their source text, so that every
error can quote and point at what the programmer wrote. ``syntax`` builds it from lark's tree;
the compiler checks and translates it."""

from __future__ import annotations

from dataclasses import dataclass

Pos = tuple[int, int]


@dataclass(frozen=True)
class Expr:
    pos: Pos
    text: str  # the source text, for messages


@dataclass(frozen=True)
class Num(Expr):
    value: float  # as written
    unit: str | None  # as written (deg, mm, N*m ...), None for a bare number


@dataclass(frozen=True)
class Str(Expr):
    value: str


@dataclass(frozen=True)
class Name(Expr):
    name: str


@dataclass(frozen=True)
class Bin(Expr):
    op: str  # + - * / < <= > >= == != AND OR
    left: Expr
    right: Expr
    op_pos: Pos


@dataclass(frozen=True)
class Unary(Expr):
    op: str  # - or NOT
    operand: Expr


@dataclass(frozen=True)
class Call(Expr):
    name: str
    args: tuple[Expr, ...]
    unit: str | None = None  # a unit after ')' scales the value: VECTOR(400, 0, 200) mm


@dataclass(frozen=True)
class Ident:
    name: str
    pos: Pos


@dataclass(frozen=True)
class Stmt:
    pos: Pos


@dataclass(frozen=True)
class GroupDecl(Stmt):
    name: Ident
    members: tuple[Ident, ...]


@dataclass(frozen=True)
class EventDecl(Stmt):
    names: tuple[Ident, ...]


@dataclass(frozen=True)
class ScalarDecl(Stmt):
    items: tuple[tuple[Ident, Expr | None], ...]


@dataclass(frozen=True)
class ValueDecl(Stmt):
    """FRAME, VECTOR or ROT variables; a value is assigned when the program reaches it."""

    kind: str  # "frame", "vector" or "rot"
    items: tuple[tuple[Ident, Expr | None], ...]


@dataclass(frozen=True)
class OnClause:
    condition: Expr
    every: Expr | None
    body: Stmt
    pos: Pos  # of ON


@dataclass(frozen=True)
class MonitorDecl(Stmt):
    name: Ident
    on: OnClause


@dataclass(frozen=True)
class Switch(Stmt):
    """ENABLE or DISABLE of a monitor."""

    name: Ident
    enable: bool


@dataclass(frozen=True)
class Point:
    coords: tuple[Expr, ...]
    duration: Expr | None  # WHERE DURATION
    then: Stmt | None
    pos: Pos  # of the goal's '('


@dataclass(frozen=True)
class WithDuration:
    value: Expr
    pos: Pos


@dataclass(frozen=True)
class Deproach:
    """WITH APPROACH = d or WITH DEPARTURE = d (a length along the tool axis), with the
    duration of its own segment if given."""

    approach: bool  # else departure
    distance: Expr
    duration: Expr | None
    pos: Pos  # of WITH


@dataclass(frozen=True)
class Straight:
    """WITH STRAIGHT = d: the tool within d of the straight line between the move's frames."""

    deviation: Expr
    pos: Pos  # of WITH


@dataclass(frozen=True)
class Move(Stmt):
    group: Ident
    goal: Point
    # in source order; a Point is a VIA
    clauses: tuple[Point | WithDuration | Deproach | Straight | OnClause, ...]


@dataclass(frozen=True)
class EventStmt(Stmt):
    """SIGNAL or WAIT of an event."""

    event: Ident
    signal: bool


@dataclass(frozen=True)
class Affix(Stmt):
    """AFFIX frame TO parent (a frame variable or the hand), or UNFIX frame (parent None)."""

    frame: Ident
    parent: Ident | None


@dataclass(frozen=True)
class HandStmt(Stmt):
    """OPEN hand [TO width], CLOSE hand [TO width] [WITH FORCE = f], CENTER hand [WITH FORCE
    = f]."""

    action: str  # OPEN, CLOSE or CENTER
    hand: Ident
    width: Expr | None
    force: Expr | None


@dataclass(frozen=True)
class Stop(Stmt):
    group: Ident | None


@dataclass(frozen=True)
class Pause(Stmt):
    seconds: Expr


@dataclass(frozen=True)
class Assign(Stmt):
    name: Ident
    value: Expr


@dataclass(frozen=True)
class If(Stmt):
    condition: Expr
    then: Stmt
    otherwise: Stmt | None


@dataclass(frozen=True)
class While(Stmt):
    condition: Expr
    body: Stmt


@dataclass(frozen=True)
class Print(Stmt):
    items: tuple[Expr, ...]


@dataclass(frozen=True)
class Block(Stmt):
    body: tuple[Stmt, ...]
    end: Pos  # of END: where the block's DISABLEs and WAIT come from


@dataclass(frozen=True)
class Cobegin(Stmt):
    branches: tuple[Stmt, ...]
    end: Pos  # of COEND


@dataclass(frozen=True)
class Program:
    body: tuple[Stmt, ...]
    end: Pos  # of the last character (the final ';'), (1, 1) when empty
