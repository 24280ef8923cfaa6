"""Interpretable code: the instruction set, plain data that can be listed.

A program is a :class:`Code`: a flat list of :class:`Instr` with an explicit program counter
(the seed's PROCESSID.PC indexes it), labels naming instruction indices, and tables the
instructions refer to by index: moves (:class:`MoveSpec`, the seed's move tables before prepare
move), on-monitors (:class:`MonitorSpec`, one copy each), events, groups of joints. Every
instruction carries the ``(line, column)`` of the source it came from, so a run-time error names
a place in the program. ``disassemble`` lists it, for error messages and tests.

Expressions are trees of tuples (see ``expressions``), values in SI units (rad, m, s, N m).

Instructions (``op``: ``args``):

========================  ==========================================================================
``PREPARE_MOVE``  m       trajectory of move m from where its joints are now, with the current
                          values of its via expressions (the seed's prepare move); joint loading
``START_MOVE``    m       start prepared move m as a device on its group's joints; the device is
                          a dependent of this process (start move acts like a sprout)
``WAIT``                  dependent wait: until every dependent (sprouted process, device,
                          THEN code, monitor conclusion) has terminated; enables the wait-ons
``WAIT_ENABLE``   k       monitor k joins this process's wait-ons (active only during its waits)
``RUN_ENABLE``    k       enable run-type monitor k now (until disabled)
``DISABLE``       k       set monitor k's kill bit
``SPROUT``        label   a new process at label, a dependent of this one (runs when dequeued)
``TERMINATE``             end this process (an error while it has dependents)
``SIGNAL``        e       event e: wake its first waiter, else count one
``WAIT_EVENT``    e       event wait: take one count of e, else wait for a signal
``STOP``          g       stop every device moving a joint of group g (joints STOPPED)
``PAUSE``         x       event wait for x seconds
``ASSIGN``        v, x    variable v = value of x
``JUMP``          label
``JUMP_IF_NOT``   x, label
``PRINT``         x, ...  one line: the values (strings as they are) separated by spaces
``HAND``          a, h,   OPEN, CLOSE or CENTER (a) hand h, to width w (m, None: the hand's
                  w, f    own) with grip force f (N, None: the hand's own); waits until done
``AFFIX``         v, g    frame v is carried by g (a frame variable, or the hand: the tool
                          frame now): read as g * (where v was in g at the AFFIX)
``UNFIX``         v       v keeps the value it has now
========================  ==========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

Expr = tuple  # ("num", v) | ("str", s) | ("var", name) | ("bin", op, a, b) | ... (expressions)
Pos = tuple[int, int]  # (line, column) in the program's source, 1-based; (0, 0) when built

OPS = {  # op -> names of its arguments (one source of truth for building and listing)
    "PREPARE_MOVE": ("move",), "START_MOVE": ("move",), "WAIT": (),
    "WAIT_ENABLE": ("monitor",), "RUN_ENABLE": ("monitor",), "DISABLE": ("monitor",),
    "SPROUT": ("label",), "TERMINATE": (), "SIGNAL": ("event",), "WAIT_EVENT": ("event",),
    "STOP": ("group",), "PAUSE": ("seconds",), "ASSIGN": ("variable", "value"),
    "JUMP": ("label",), "JUMP_IF_NOT": ("condition", "label"), "PRINT": ("values",),
    "HAND": ("action", "hand", "width", "force"),
    "AFFIX": ("variable", "parent"), "UNFIX": ("variable",),
}


@dataclass(frozen=True)
class Instr:
    op: str
    args: tuple[Any, ...] = ()
    pos: Pos = (0, 0)

    def __post_init__(self) -> None:
        if self.op not in OPS:
            raise ValueError(f"unknown instruction {self.op}")
        if len(self.args) != len(OPS[self.op]):
            raise ValueError(f"{self.op} takes {len(OPS[self.op])} arguments: "
                             f"{', '.join(OPS[self.op]) or 'none'}")


@dataclass(frozen=True)
class ViaSpec:
    """One via (or the goal, the last one): a position per joint of the move's group (or, in
    a move to frames, one frame expression), the segment's duration in seconds (None: the
    move's duration shared out), THEN code label; for a frame its id (``Code.frames``, the
    location segments' frame word) and its source text (refusals name it)."""

    goal: tuple[Expr, ...]
    duration: Expr | None = None
    then: str | None = None
    pos: Pos = (0, 0)
    frame: int = 0
    name: str = ""


@dataclass(frozen=True)
class DeproachSpec:
    """WITH APPROACH or WITH DEPARTURE: a distance (m) along the tool axis and the duration
    of its own segment (None: shared out of the move's)."""

    distance: Expr
    duration: Expr | None = None
    pos: Pos = (0, 0)


@dataclass(frozen=True)
class MoveSpec:
    """A move before prepare move: the group it moves, its vias (the goal last) and its total
    duration in seconds (None: each via says its own)."""

    group: str
    vias: tuple[ViaSpec, ...]
    duration: Expr | None = None
    pos: Pos = (0, 0)
    to_frames: bool = False  # the vias are frames: prepare move solves them (issue 12)
    departure: DeproachSpec | None = None
    approach: DeproachSpec | None = None
    straight: Expr | None = None  # WITH STRAIGHT: the tool's largest deviation (m) from the line

    def segments(self) -> tuple[ViaSpec | DeproachSpec, ...]:
        """What gives each segment of the GO table its duration, in the table's order (what
        a WITH DURATION is shared out over): the departure (start to the departure point),
        each via (the segment ending there), the goal (the segment ending at the goal, or at
        the approach point when there is one) and the approach (approach point to goal)."""
        head = (self.departure,) if self.departure else ()
        tail = (self.approach,) if self.approach else ()
        return (*head, *self.vias, *tail)


@dataclass(frozen=True)
class MonitorSpec:
    """An on-monitor (one copy, the seed's ONID): a condition checked every ``every_s`` seconds
    while enabled; when true, the immediate action (``stop``: a group whose devices stop at
    once, at servo level), then the conclusion (code at a label) as a new process."""

    name: str
    condition: Expr
    every_s: float | None = None  # None: every SYNC period
    stop: str | None = None  # group to stop at once
    conclusion: str | None = None
    pos: Pos = (0, 0)


@dataclass
class Code:
    """A whole program: instructions, labels, and the tables they index."""

    instructions: list[Instr] = field(default_factory=list)
    labels: dict[str, int] = field(default_factory=dict)
    moves: list[MoveSpec] = field(default_factory=list)
    monitors: list[MonitorSpec] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)  # name -> joint names
    variables: dict[str, Any] = field(default_factory=dict)  # name -> initial value
    frames: list[str] = field(default_factory=list)  # frame id - 1 -> its source text
    declared: dict[str, Pos] = field(default_factory=dict)  # variable -> where it is declared
    source: str = "<built>"
    entry: int = 0

    def at(self, pc: int) -> Instr:
        return self.instructions[pc]

    def where(self, pc: int) -> str:
        """``file:line:column`` of instruction pc (for run-time errors)."""
        line, col = self.instructions[pc].pos if 0 <= pc < len(self.instructions) else (0, 0)
        return f"{self.source}:{line}:{col}"


def show_expr(x: Expr) -> str:
    """An expression as text (the disassembler's and error messages' form)."""
    kind = x[0]
    if kind == "num":
        return f"{x[1]:g}"
    if kind == "str":
        return repr(x[1])
    if kind == "vec":
        return "(" + ", ".join(f"{v:g}" for v in x[1]) + ")"
    if kind in ("var", "joint"):
        return x[1]
    if kind == "event":
        return f"event#{x[1]}"
    if kind == "axis":
        return "XYZ"[x[1]]
    if kind == "hand":
        return x[1]
    if kind == "bin":
        return f"({show_expr(x[2])} {x[1]} {show_expr(x[3])})"
    if kind == "not":
        return f"NOT {show_expr(x[1])}"
    if kind == "neg":
        return f"-{show_expr(x[1])}"
    if kind == "call":
        return f"{x[1]}({', '.join(show_expr(a) for a in x[2])})"
    return repr(x)


def _show_arg(code: Code, name: str, value: Any) -> str:
    if name == "move":
        spec = code.moves[value]
        if not spec.to_frames:
            return f"move#{value} {spec.group} ({len(spec.vias)} vias)"
        extra = "".join(f", {w}" for w, d in (("departure", spec.departure),
                                              ("approach", spec.approach),
                                              ("straight", spec.straight)) if d)
        return f"move#{value} {spec.group} to frames ({len(spec.vias)} vias{extra})"
    if name == "monitor":
        return f"monitor#{value} {code.monitors[value].name}"
    if name == "event":
        return f"event#{value} {code.events[value]}"
    if name == "label":
        return f"{value} (@{code.labels.get(value, '?')})"
    if name == "values":
        return ", ".join(show_expr(v) for v in value)
    if isinstance(value, tuple):
        return show_expr(value)
    if value is None:
        return "-"
    return str(value)


def disassemble(code: Code) -> str:
    """One line per instruction: pc, labels, op, arguments, source position."""
    at = {}
    for name, pc in code.labels.items():
        at.setdefault(pc, []).append(name)
    lines = []
    for pc, ins in enumerate(code.instructions):
        names = "".join(f"{n}: " for n in sorted(at.get(pc, [])))
        args = "  ".join(_show_arg(code, n, v) for n, v in zip(OPS[ins.op], ins.args,
                                                                  strict=True))
        lines.append(f"{pc:4d}  {names}{ins.op:<12} {args}".rstrip()
                     + (f"    ; {ins.pos[0]}:{ins.pos[1]}" if ins.pos != (0, 0) else ""))
    return "\n".join(lines)


class Builder:
    """Builds a :class:`Code` (the Python API the language compiler also uses): ``emit``
    instructions, place ``label``s, add moves, monitors, events and groups by name."""

    def __init__(self, source: str = "<built>") -> None:
        self.code = Code(source=source)
        self._n = 0

    def fresh(self, stem: str) -> str:
        self._n += 1
        return f"{stem}.{self._n}"

    def label(self, name: str) -> str:
        if name in self.code.labels:
            raise ValueError(f"label {name} placed twice")
        self.code.labels[name] = len(self.code.instructions)
        return name

    def emit(self, op: str, *args: Any, pos: Pos = (0, 0)) -> int:
        self.code.instructions.append(Instr(op, tuple(args), pos))
        return len(self.code.instructions) - 1

    def group(self, name: str, joints: tuple[str, ...]) -> str:
        self.code.groups[name] = tuple(joints)
        return name

    def event(self, name: str) -> int:
        if name not in self.code.events:
            self.code.events.append(name)
        return self.code.events.index(name)

    def move(self, spec: MoveSpec) -> int:
        self.code.moves.append(spec)
        return len(self.code.moves) - 1

    def monitor(self, spec: MonitorSpec) -> int:
        self.code.monitors.append(spec)
        return len(self.code.monitors) - 1

    def frame(self, text: str) -> int:
        """The id of a frame (its source text), 1 up: the location segments' frame word."""
        if text not in self.code.frames:
            self.code.frames.append(text)
        return self.code.frames.index(text) + 1

    def variable(self, name: str, initial: Any = 0.0) -> str:
        self.code.variables.setdefault(name, initial)
        return name

    def build(self) -> Code:
        for ins in self.code.instructions:
            for name, value in zip(OPS[ins.op], ins.args, strict=True):
                if name == "label" and value not in self.code.labels:
                    raise ValueError(f"{ins.op} to label {value}, which is never placed")
        return self.code
