"""The motion-language compiler: a program's text -> interpretable :class:`Code`.

It checks what the runtime cannot afford to find out half-way through a motion: names, the
number of coordinates of a goal, units and dimensions, constant goals beyond a joint's limits,
moves without a duration. Statements are compiled in source order (so "declared before use" and
"a variable's dimension is fixed by its first value" mean what they say), but code that runs as
a process of its own (a COBEGIN branch, THEN code, a monitor's conclusion) is laid out after the
code that sprouts it: each such chunk is built in its own buffer and the buffers are
concatenated, the root process first (``Code.entry`` 0), then the chunks in the order they were
opened. No JUMP around in-line code is needed.

Every block (the program, BEGIN...END, a branch, THEN code, a conclusion) ends with a DISABLE of
each monitor declared in it (the seed: "at the end of a block, the compiler includes code to
disable all on-monitors within that block") and a WAIT, so that the conclusions the block's
monitors started finish before the block is left; a process then TERMINATEs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hal_hil.config import JointConfig, RobotConfig
from hal_hil.frames import Frame
from hal_hil.language import syntax
from hal_hil.language import tree as syn
from hal_hil.language import units as u
from hal_hil.language.geometry import kind_name
from hal_hil.language.moves import MoveCompiler
from hal_hil.language.syntax import CompileError
from hal_hil.language.tree import Block, Ident, Name, Pos, Stmt
from hal_hil.runtime.code import Builder, Code, MonitorSpec

_ARTICLE = {"joint": "a joint", "group": "a group", "event": "an event",
            "variable": "a variable", "monitor": "a monitor", "hand": "a hand"}


@dataclass(frozen=True)
class _Decl:
    kind: str
    canon: str  # the spelling the declaration used (names are case-insensitive)
    where: str  # for "already declared" messages
    index: int = -1  # event or monitor index


class _Compiler(MoveCompiler):
    def __init__(self, source: str, joints: Sequence[JointConfig],
                 hands: Sequence[str] = (), sensor: bool = False) -> None:
        self.source = source
        self.hands, self.sensor = tuple(hands), sensor
        self.b = Builder(source)
        self.joints = {j.name: j for j in joints}
        self.names: dict[str, _Decl] = {}
        self.dims: dict[str, u.Dim | None] = {}  # variable -> dimension (None: not yet known)
        self.kinds: dict[str, str] = {}  # variable -> "frame", "vector", "rot" (else a number)
        self.buffers: list[list[Any]] = [[]]  # str: a label; tuple: (op, args, pos)
        self.buf = self.buffers[0]
        for j in joints:
            self.names[j.name.lower()] = _Decl("joint", j.name, "as a joint of the robot")
            self.b.group(j.name, (j.name,))
        self.names["arm"] = _Decl("group", "ARM", "as the group of all the robot's joints")
        for h in hands:
            self.names[h.lower()] = _Decl("hand", h, "as the robot's hand")
        self.b.group("ARM", tuple(j.name for j in joints))

    # ---- plumbing ------------------------------------------------------------------------
    def err(self, pos: Pos, reason: str) -> CompileError:
        return CompileError(self.source, pos[0], pos[1], reason)

    def emit(self, op: str, *args: Any, pos: Pos) -> None:
        self.buf.append((op, args, pos))

    def place(self, label: str) -> None:
        self.buf.append(label)

    def chunk(self, stem: str, body: Stmt | Sequence[Stmt], end: Pos, group: str | None) -> str:
        """Code for a new process (at a fresh label, laid out later): a block, TERMINATE."""
        label = self.b.fresh(stem)
        saved, self.buf = self.buf, [label]
        self.buffers.append(self.buf)
        if isinstance(body, Block):
            body, end = body.body, body.end
        self.block(body if isinstance(body, Sequence) else (body,), end, group)
        self.emit("TERMINATE", pos=end)
        self.buf = saved
        return label

    def build(self) -> Code:
        for buf in self.buffers:
            for item in buf:
                if isinstance(item, str):
                    self.b.label(item)
                else:
                    self.b.emit(item[0], *item[1], pos=item[2])
        return self.b.build()

    # ---- names ---------------------------------------------------------------------------
    def declare(self, ident: Ident, kind: str, index: int = -1) -> _Decl:
        if ident.name.upper() in syntax.KEYWORDS:
            raise self.err(ident.pos, f"'{ident.name}' is a keyword, not a name")
        old = self.names.get(ident.name.lower())
        if old is not None:
            raise self.err(ident.pos, f"'{ident.name}' is already declared {old.where}")
        where = f"as {_ARTICLE[kind]} at {ident.pos[0]}:{ident.pos[1]}"
        decl = self.names[ident.name.lower()] = _Decl(kind, ident.name, where, index)
        if kind == "variable":
            self.b.code.declared[ident.name] = ident.pos
        return decl

    def lookup(self, ident: Ident | Name, kind: str) -> _Decl:
        name = ident.name
        decl = self.names.get(name.lower())
        ok = {"group": ("group", "joint")}.get(kind, (kind,))
        if decl is None:
            what = "joint or group" if kind == "group" else kind  # a group may be one joint
            raise self.err(ident.pos, f"unknown {what} '{name}'")
        if decl.kind not in ok:
            hint = f"; THETA({decl.canon}) is its position" if decl.kind == "joint" else ""
            raise self.err(ident.pos, f"'{name}' is {_ARTICLE[decl.kind]}, "
                                      f"not {_ARTICLE[kind]}{hint}")
        return decl

    def group_of(self, ident: Ident) -> str:
        return self.lookup(ident, "group").canon

    def variable(self, e: Name) -> tuple[str, u.Dim]:
        name = self.lookup(e, "variable").canon
        dim = self.dims[name]
        if dim is None:  # never given a value: a plain number from now on
            dim = self.dims[name] = u.NONE
        return name, dim

    def value_kind(self, name: str) -> str:
        return self.kinds.get(name, "scalar")

    def joint(self, e: Name) -> JointConfig:
        return self.joints[self.lookup(e, "joint").canon]

    def event(self, e: Name) -> int:
        return self.lookup(e, "event").index

    # ---- blocks and statements -----------------------------------------------------------
    def program(self, stmts: Sequence[Stmt], end: Pos) -> Code:
        self.block(stmts, end, None)
        self.emit("TERMINATE", pos=end)
        return self.build()

    def block(self, stmts: Sequence[Stmt], end: Pos, group: str | None) -> None:
        declared: list[int] = []
        for s in stmts:
            self.stmt(s, group, declared)
        for k in declared:
            self.emit("DISABLE", k, pos=end)
        self.emit("WAIT", pos=end)

    def stmt(self, s: Stmt, group: str | None, declared: list[int]) -> None:
        """One statement; ``group`` is the enclosing move's (bare STOP), ``declared`` collects
        the enclosing block's monitors."""
        p = s.pos
        if isinstance(s, syn.GroupDecl):
            self.group_decl(s)
        elif isinstance(s, syn.EventDecl):
            for ident in s.names:
                self.declare(ident, "event", self.b.event(ident.name))
        elif isinstance(s, syn.ScalarDecl):
            for ident, value in s.items:
                self.scalar(ident, value)
        elif isinstance(s, syn.ValueDecl):
            for ident, value in s.items:
                self.value_decl(s.kind, ident, value)
        elif isinstance(s, syn.MonitorDecl):
            k = self.b.monitor(MonitorSpec(s.name.name, ("num", 0.0)))
            self.declare(s.name, "monitor", k)
            self.monitor(k, s.name.name, s.on, None, p)
            declared.append(k)
        elif isinstance(s, syn.Switch):
            k = self.lookup(s.name, "monitor").index
            self.emit("RUN_ENABLE" if s.enable else "DISABLE", k, pos=p)
        elif isinstance(s, syn.Move):
            self.move(s)
        elif isinstance(s, syn.EventStmt):
            e = self.lookup(s.event, "event").index
            self.emit("SIGNAL" if s.signal else "WAIT_EVENT", e, pos=p)
        elif isinstance(s, syn.Stop):
            self.emit("STOP", self.stop_group(s, group), pos=p)
        elif isinstance(s, syn.HandStmt):
            self.hand(s)
        elif isinstance(s, syn.Affix):
            self.affix(s)
        elif isinstance(s, syn.Pause):
            self.emit("PAUSE", self.time(s.seconds, "a PAUSE", zero=True).tree, pos=p)
        elif isinstance(s, syn.Assign):
            self.assign(s)
        elif isinstance(s, syn.If):
            self.if_stmt(s, group, declared)
        elif isinstance(s, syn.While):
            top, done = self.b.fresh("while"), self.b.fresh("endwhile")
            self.place(top)
            self.emit("JUMP_IF_NOT", self.condition(s.condition).tree, done, pos=p)
            self.stmt(s.body, group, declared)
            self.emit("JUMP", top, pos=p)
            self.place(done)
        elif isinstance(s, syn.Print):
            self.emit("PRINT", tuple(("str", x.value) if isinstance(x, syn.Str) else
                                     self.expr(x).tree for x in s.items), pos=p)
        elif isinstance(s, Block):
            self.block(s.body, s.end, group)
        elif isinstance(s, syn.Cobegin):
            for branch in s.branches:
                self.emit("SPROUT", self.chunk("cobegin", branch, branch.pos, group),
                          pos=branch.pos)
            self.emit("WAIT", pos=s.end)
        else:  # pragma: no cover - the grammar has no other statement
            raise self.err(p, f"cannot compile {type(s).__name__}")

    def group_decl(self, s: syn.GroupDecl) -> None:
        joints: list[str] = []
        for m in s.members:
            for j in self.b.code.groups[self.group_of(m)]:
                if j in joints:
                    raise self.err(m.pos, f"{j} is in GROUP {s.name.name} twice")
                joints.append(j)
        self.declare(s.name, "group")
        self.b.group(s.name.name, tuple(joints))

    def scalar(self, ident: Ident, value: syn.Expr | None) -> None:
        self.declare(ident, "variable")
        if value is None:
            self.dims[ident.name] = None
            self.b.variable(ident.name, 0.0)
            return
        v = self.number(self.expr(value), value, f"the value of SCALAR {ident.name}")
        if v.const is None:
            raise self.err(value.pos, f"the value of SCALAR {ident.name} must be a constant "
                                      f"(it is set before the program runs); assign "
                                      f"{ident.name} = {value.text} in a statement instead")
        self.dims[ident.name] = v.dim
        self.b.variable(ident.name, v.const)

    def value_decl(self, kind: str, ident: Ident, value: syn.Expr | None) -> None:
        """FRAME, VECTOR, ROT: a frame or rotation starts as the identity, a vector as zero
        (its dimension then fixed by its first value); a value given is assigned when the
        program reaches the declaration."""
        self.declare(ident, "variable")
        self.kinds[ident.name] = kind
        self.dims[ident.name] = None if kind == "vector" else u.NONE
        self.b.variable(ident.name, np.zeros(3) if kind == "vector" else Frame())
        if value is not None:
            self.assign(syn.Assign(ident.pos, ident, value))

    def assign(self, s: syn.Assign) -> None:
        name = self.lookup(s.name, "variable").canon
        v = self.expr(s.value)
        kind = self.value_kind(name)
        if v.kind != kind:
            holds = {"frame": "a frame", "vector": "a vector", "rot": "a rotation"}
            raise self.err(s.value.pos, f"{name} holds {holds.get(kind, 'a number')}, so it "
                                        f"cannot be given {kind_name(v)} ({s.value.text})")
        had = self.dims[name]
        if had is None:
            self.dims[name] = v.dim
        elif had != v.dim:
            what = kind_name(u.Val((), had, kind=kind))
            raise self.err(s.value.pos, f"{name} holds {what} (its first value), so it "
                                        f"cannot be given {kind_name(v)} ({s.value.text})")
        self.emit("ASSIGN", name, v.tree, pos=s.pos)

    def if_stmt(self, s: syn.If, group: str | None, declared: list[int]) -> None:
        cond = self.condition(s.condition).tree
        done = self.b.fresh("endif")
        if s.otherwise is None:
            self.emit("JUMP_IF_NOT", cond, done, pos=s.pos)
            self.stmt(s.then, group, declared)
        else:
            other = self.b.fresh("else")
            self.emit("JUMP_IF_NOT", cond, other, pos=s.pos)
            self.stmt(s.then, group, declared)
            self.emit("JUMP", done, pos=s.pos)
            self.place(other)
            self.stmt(s.otherwise, group, declared)
        self.place(done)

    def hand_name(self, e: Ident | Name) -> str:
        decl = self.names.get(e.name.lower())
        if decl is None:
            hands = f"the hand is {self.hands[0]}" if self.hands else \
                "the robot config has no hand:"
            raise self.err(e.pos, f"unknown hand '{e.name}' ({hands})")
        if decl.kind != "hand":
            raise self.err(e.pos, f"'{e.name}' is {_ARTICLE[decl.kind]}, not a hand")
        return decl.canon

    def hand(self, s: syn.HandStmt) -> None:
        """OPEN, CLOSE, CENTER: a move of the hand's own drive; the process waits for it."""
        canon = self.hand_name(s.hand)
        width = force = None
        if s.width is not None:
            if s.action == "CENTER":
                raise self.err(s.width.pos, "CENTER closes until the fingers meet resistance: "
                                            "it takes no TO")
            width = self.number(self.expr(s.width), s.width, "a hand's opening")
            if width.dim != u.LENGTH:
                raise self.err(s.width.pos, f"a hand's opening is a length, got "
                                            f"{u.dim_name(width.dim)} ({s.width.text})")
        if s.force is not None:
            if s.action == "OPEN":
                raise self.err(s.force.pos, "OPEN takes no FORCE (the fingers grip closing)")
            force = self.number(self.expr(s.force), s.force, "a grip force")
            if force.dim != u.FORCE or (force.const is not None and force.const <= 0):
                raise self.err(s.force.pos, f"a grip force is a positive force, got "
                                            f"{s.force.text}")
        self.emit("HAND", s.action, canon, width.tree if width else None,
                  force.tree if force else None, pos=s.pos)

    def affix(self, s: syn.Affix) -> None:
        """AFFIX f TO g: from now on f is carried by g (read as g's frame now times where f
        was in g when affixed); UNFIX f: f keeps the value it has then."""
        name = self.lookup(s.frame, "variable").canon
        kind = self.value_kind(name)
        if kind != "frame":
            holds = {"vector": "a vector", "rot": "a rotation"}.get(kind, "a number")
            raise self.err(s.frame.pos, f"only a FRAME can be affixed: {name} holds {holds}")
        if s.parent is None:
            self.emit("UNFIX", name, pos=s.pos)
            return
        decl = self.names.get(s.parent.name.lower())
        if decl is not None and decl.kind == "hand":
            parent = decl.canon
        else:
            parent = self.lookup(s.parent, "variable").canon
            if self.value_kind(parent) != "frame":
                raise self.err(s.parent.pos, f"a frame is affixed to a FRAME or to the hand, "
                                             f"not to {parent}")
            if parent == name:
                raise self.err(s.parent.pos, f"{name} cannot be affixed to itself")
        self.emit("AFFIX", name, parent, pos=s.pos)

    def uses_sensor(self, e: syn.Call) -> None:
        if not self.sensor:
            raise self.err(e.pos, f"{e.name.upper()}() reads the wrist force sensor: the robot "
                                  "config has no force_sensor:")

    def stop_group(self, s: syn.Stop, group: str | None) -> str:
        if s.group is not None:
            return self.group_of(s.group)
        if group is None:
            raise self.err(s.pos, "STOP needs a group here (a bare STOP only means the move's "
                                  "own group inside a move's ON or THEN clause)")
        return group

    # ---- monitors ----------------------------------------------------------------------
    def monitor(self, k: int, name: str, on: syn.OnClause, group: str | None, pos: Pos) -> None:
        """Monitor k: a leading STOP is its immediate action, the rest its conclusion."""
        cond = self.condition(on.condition)
        every = None
        if on.every is not None:
            v = self.time(on.every, "an EVERY interval")
            if v.const is None:
                raise self.err(on.every.pos, f"EVERY needs a constant time, not {on.every.text}")
            every = v.const
        body, end = ((on.body.body, on.body.end) if isinstance(on.body, Block)
                     else ((on.body,), on.body.pos))
        stop = None
        if body and isinstance(body[0], syn.Stop):
            stop, body = self.stop_group(body[0], group), body[1:]
        conclusion = self.chunk("conclusion", body, end, group) if body else None
        self.b.code.monitors[k] = MonitorSpec(name, cond.tree, every, stop, conclusion, pos)


def compile_program(text: str, source: str, joints: Sequence[JointConfig],
                    hands: Sequence[str] = (), sensor: bool = False) -> Code:
    """Compile a program's text for a robot with these joints (``Code.source`` = source),
    these hands (names for OPEN, CLOSE, CENTER) and, if ``sensor``, a wrist force sensor.

    Raises ``CompileError`` (``file:line:column: reason``) for anything malformed."""
    program = syntax.parse(text, source)
    return _Compiler(source, joints, hands, sensor).program(program.body, program.end)


def compile_file(path: str | Path, joints: Sequence[JointConfig], hands: Sequence[str] = (),
                 sensor: bool = False) -> Code:
    """Compile a program file; its path as given names it in errors and ``Code.source``."""
    return compile_program(Path(path).read_text(), str(path), joints, hands, sensor)


def robot_parts(cfg: RobotConfig) -> dict[str, Any]:
    """What a program may name besides the joints, from a robot config: its hand and whether
    it has a wrist force sensor (``compile_file(path, cfg.joints, **robot_parts(cfg))``)."""
    return {"hands": (cfg.hand.name,) if cfg.hand is not None else (),
            "sensor": cfg.force_sensor is not None}
