"""Compiling MOVE: joint goals, frame goals, vias, durations, approach and departure.

A move whose goal is a frame (``MOVE ARM TO place``, or a one-coordinate goal whose value is a
frame, ``TO (place * grasp)``) is a move to frames: every via must be a frame too, the group
must be the whole arm (the tool's pose takes every joint), and it may say ``WITH APPROACH = d``
and ``WITH DEPARTURE = d`` (lengths along the tool axis, each optionally ``WHERE DURATION = t``
for its own segment). The frames are solved for joint values by prepare move when the program
reaches the move (``hal_hil.runtime.prepare``), so a frame the program changed after the move
was compiled moves the path. Each distinct frame expression gets an id (``Code.frames``, from
1) that the location segments ending at it carry in their frame word.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from hal_hil.config import JointConfig
from hal_hil.language import tree as syn
from hal_hil.language import units as u
from hal_hil.language.geometry import kind_name
from hal_hil.runtime.code import DeproachSpec, MonitorSpec, MoveSpec, ViaSpec

Segment = tuple[Any, u.Val | None]  # (what has the position: a Point or Deproach, duration)


class MoveCompiler(u.ExpressionChecker):
    """The MOVE part of the compiler (``compiler._Compiler`` supplies names, buffers and the
    code builder)."""

    b: Any  # the code Builder
    joints: dict[str, JointConfig]

    def group_of(self, ident: syn.Ident) -> str:
        raise NotImplementedError

    def emit(self, op: str, *args: Any, pos: syn.Pos) -> None:
        raise NotImplementedError

    def chunk(self, stem: str, body: Any, end: syn.Pos, group: str | None) -> str:
        raise NotImplementedError

    def monitor(self, k: int, name: str, on: syn.OnClause, group: str | None,
                pos: syn.Pos) -> None:
        raise NotImplementedError

    def move(self, s: syn.Move) -> None:
        group = self.group_of(s.group)
        joints = [self.joints[j] for j in self.b.code.groups[group]]
        to_frames = self.is_frame_goal(s.goal)
        if to_frames and len(joints) != len(self.joints):
            raise self.err(s.group.pos, f"a move to a frame moves the whole arm (ARM: the "
                                        f"tool's pose takes every joint), not {group}")
        vias: list[ViaSpec] = []
        totals: list[tuple[syn.WithDuration, u.Val]] = []
        deproach: dict[bool, DeproachSpec] = {}
        straight: list[u.Val] = []
        ons: list[int] = []
        goal = self.point(s.goal, "goal", group, joints, to_frames)
        durations: list[Segment] = [(s.goal, goal[1])]
        for c in s.clauses:
            if isinstance(c, syn.Point):
                spec, dur = self.point(c, "via", group, joints, to_frames)
                vias.append(spec)
                durations.insert(-1, (c, dur))
            elif isinstance(c, syn.WithDuration):
                if totals:
                    raise self.err(c.pos, "WITH DURATION is given twice")
                totals.append((c, self.time(c.value)))
            elif isinstance(c, syn.Straight):
                straight.append(self.straight(c, to_frames, bool(straight)))
            elif isinstance(c, syn.Deproach):
                spec_d, dur = self.deproach(c, to_frames, deproach)
                deproach[c.approach] = spec_d
                durations.insert(-1 if c.approach else 0, (c, dur))
            else:
                k = self.b.monitor(MonitorSpec("", ("num", 0.0)))
                self.monitor(k, f"on@{c.pos[0]}:{c.pos[1]}", c, group, c.pos)
                ons.append(k)
        self.check_durations(s, durations, totals[0] if totals else None)
        m = self.b.move(MoveSpec(group, (*vias, goal[0]),
                                 totals[0][1].tree if totals else None, s.pos, to_frames,
                                 deproach.get(False), deproach.get(True),
                                 straight[0].tree if straight else None))
        self.emit("PREPARE_MOVE", m, pos=s.pos)
        for k in ons:
            self.emit("WAIT_ENABLE", k, pos=s.pos)
        self.emit("START_MOVE", m, pos=s.pos)
        self.emit("WAIT", pos=s.pos)

    def is_frame_goal(self, p: syn.Point) -> bool:
        return len(p.coords) == 1 and self.expr(p.coords[0]).kind == "frame"

    def point(self, p: syn.Point, kind: str, group: str, joints: Sequence[JointConfig],
              to_frames: bool = False) -> tuple[ViaSpec, u.Val | None]:
        if to_frames:
            frame = self.frame_point(p, kind)
            goal, fid, name = (frame.tree,), self.b.frame(p.coords[0].text), p.coords[0].text
        else:
            if len(p.coords) != len(joints):
                if len(p.coords) == 1 and self.expr(p.coords[0]).kind == "frame":
                    raise self.err(p.pos, f"a frame {kind} needs a move TO a frame (this "
                                          "move's goal gives joint coordinates)")
                n = len(joints)
                raise self.err(p.pos, f"group {group} has {n} joint{'s' * (n != 1)} "
                                      f"({', '.join(j.name for j in joints)}), but the {kind} "
                                      f"gives {len(p.coords)} coordinate"
                                      f"{'s' * (len(p.coords) != 1)}")
            goal = tuple(self.coordinate(c, j, kind).tree
                         for c, j in zip(p.coords, joints, strict=True))
            fid, name = 0, ""
        dur = self.time(p.duration) if p.duration is not None else None
        then = self.chunk("then", p.then, p.then.pos, group) if p.then is not None else None
        return ViaSpec(goal, dur.tree if dur else None, then, p.pos, fid, name), dur

    def frame_point(self, p: syn.Point, kind: str) -> u.Val:
        v = self.expr(p.coords[0]) if len(p.coords) == 1 else None
        if v is None or v.kind != "frame":
            what = (f"{len(p.coords)} coordinates" if v is None
                    else f"{kind_name(v)} ({p.coords[0].text})")
            raise self.err(p.pos, f"a {kind} of a move to a frame must be a frame, got {what}")
        return v

    def deproach(self, c: syn.Deproach, to_frames: bool,
                 seen: dict[bool, DeproachSpec]) -> tuple[DeproachSpec, u.Val | None]:
        word = "APPROACH" if c.approach else "DEPARTURE"
        a_word = "an APPROACH" if c.approach else "a DEPARTURE"
        if not to_frames:
            raise self.err(c.pos, f"WITH {word} needs a move TO a frame (it is a distance "
                                  "along the tool axis)")
        if c.approach in seen:
            raise self.err(c.pos, f"WITH {word} is given twice")
        d = self.number(self.expr(c.distance), c.distance, a_word)
        if d.dim != u.LENGTH:
            raise self.err(c.distance.pos, f"{a_word} is a distance, got "
                                           f"{u.dim_name(d.dim)} ({c.distance.text})")
        if d.const is not None and d.const <= 0:
            raise self.err(c.distance.pos, f"{a_word} must be positive, got {c.distance.text}")
        dur = self.time(c.duration) if c.duration is not None else None
        return DeproachSpec(d.tree, dur.tree if dur else None, c.pos), dur

    def straight(self, c: syn.Straight, to_frames: bool, twice: bool) -> u.Val:
        if not to_frames:
            raise self.err(c.pos, "WITH STRAIGHT needs a move TO a frame (it keeps the tool on "
                                  "the line between frames)")
        if twice:
            raise self.err(c.pos, "WITH STRAIGHT is given twice")
        d = self.number(self.expr(c.deviation), c.deviation, "a STRAIGHT deviation")
        if d.dim != u.LENGTH or (d.const is not None and d.const <= 0):
            raise self.err(c.deviation.pos, f"a STRAIGHT deviation is a positive length, got "
                                            f"{c.deviation.text}")
        return d

    def coordinate(self, c: syn.Expr, j: JointConfig, kind: str) -> u.Val:
        v = self.number(self.expr(c), c, f"a {kind} coordinate")
        need = u.LENGTH if j.prismatic else u.ANGLE
        if v.dim != need:
            what = (c.text if isinstance(c, syn.Num) and c.unit
                    else f"{c.text} ({u.dim_name(v.dim)})")
            raise self.err(c.pos, f"{what} given for {'prismatic' if j.prismatic else 'revolute'}"
                                  f" joint {j.name}, which needs {u.dim_name(need)}")
        lo, hi = j.limits
        if v.const is not None and not lo <= v.const <= hi:
            limit = hi if v.const > hi else lo
            raise self.err(c.pos, f"{j.name} {kind} {u.show_plain(v.const, v.shown, need)} is "
                                  f"beyond its limit {u.show(limit, v.shown, need)}")
        return v

    def check_durations(self, s: syn.Move, segments: list[Segment],
                        total: tuple[syn.WithDuration, u.Val] | None) -> None:
        """A duration for every segment, from its WHERE or shared out of WITH DURATION; with
        constants, the WHEREs must fit in the WITH."""
        err = self.err
        given = [d for _, d in segments if d is not None]
        if total is None:
            if not given:
                raise err(s.pos, "a move needs a DURATION (WITH DURATION = t, or WHERE "
                                 "DURATION = t for each of its segments)")
            for p, d in segments:
                if d is None:
                    raise err(p.pos, "this segment has no WHERE DURATION and the move no "
                                     "WITH DURATION to share out")
            return
        clause, t = total
        if t.const is None or any(d.const is None for d in given) or not given:
            return
        spent = sum(d.const for d in given)  # type: ignore[misc]
        if len(given) == len(segments) and abs(spent - t.const) > 1e-9:
            raise err(clause.pos, f"the segments' WHERE DURATIONs add up to {spent:g} s, "
                                  f"but WITH DURATION is {t.const:g} s")
        if len(given) < len(segments) and spent >= t.const:
            raise err(clause.pos, f"the WHERE DURATIONs ({spent:g} s) leave nothing of "
                                  f"WITH DURATION = {t.const:g} s for the other segments")
