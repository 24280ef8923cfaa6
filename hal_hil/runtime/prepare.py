"""Prepare move: a move's spec and the values of its expressions now -> a joint GO table.

The seed's prepare move "modifies the trajectory to conform to current locations of via
points": here every via expression is evaluated when the program reaches the move, from where
the joints are at that moment. A joint move's vias are joint values; a move to frames
(issue 12) has each frame solved for joint values by the arm's inverse kinematics, nearest the
via before it, with the departure (the start frame backed off along the tool axis) first and
the approach (the goal backed off) before the goal (``hal_hil.frame_moves``). Each segment
ending at a frame carries the frame's id in its frame word (the approach's is its goal's; the
departure's, from a start that is no named frame, is 0).

Pure logic: the environment gives the values (``Environment``), the kinematics the joints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hal_hil.frame_moves import (
    TOOL_AXIS,
    FrameVia,
    deproached,
    numeric_solver,
    solve_frames,
    stanford_solver,
)
from hal_hil.frames import Frame
from hal_hil.kinematics import ArmKinematics, KinematicsError, StanfordArmIK
from hal_hil.runtime.code import Code, MoveSpec
from hal_hil.runtime.expressions import Environment, ProgramError, Unknown, evaluate
from hal_hil.straight import straight_go_table
from hal_hil.trajectory import GoTable, Via


@dataclass(frozen=True)
class Prepared:
    """A GO table and, per via, its time from the start (s, cumulative) and THEN label."""

    table: GoTable
    times: list[float]
    thens: list[str | None]


def segment_durations(spec: MoveSpec, env: Environment) -> list[float]:
    """Each segment's duration (s) in GO-table order (``MoveSpec.segments``): its WHERE, or
    an equal share of what the WHEREs leave of WITH DURATION."""
    given = [None if s.duration is None else float(evaluate(s.duration, env))
             for s in spec.segments()]
    if all(x is not None for x in given):
        return [float(x) for x in given]  # type: ignore[arg-type]
    if spec.duration is None:
        raise ProgramError("a move needs a DURATION")
    total = float(evaluate(spec.duration, env))
    share = (total - sum(x for x in given if x is not None)) / given.count(None)
    if share <= 0:
        raise ProgramError(f"DURATION {total:g} s leaves no time for the vias without one")
    return [share if x is None else x for x in given]


def _ms(seconds: float) -> int:
    return max(1, round(seconds * 1000))


def _cumulative(durations: Sequence[float]) -> list[float]:
    out, t = [], 0.0
    for d in durations:
        t += d
        out.append(t)
    return out


def joint_table(spec: MoveSpec, group: Sequence[str], index: dict[str, int],
                here: Sequence[float], env: Environment) -> Prepared:
    """A joint move: the group's coordinates now, the other joints where they are."""
    durations = segment_durations(spec, env)
    vias = []
    for i, (v, dur) in enumerate(zip(spec.vias, durations, strict=True)):
        pos = list(here)
        for name, x in zip(group, v.goal, strict=True):
            pos[index[name]] = float(evaluate(x, env))
        vias.append(Via(tuple(pos), _ms(dur), i + 1))
    return Prepared(GoTable(tuple(here), tuple(vias)), _cumulative(durations),
                    [v.then for v in spec.vias])


class FramePlanner:
    """Solves moves to frames on one arm model (the robot config's ``model:``): the closed
    form when the model has the Stanford arm's geometry, else the numeric solver."""

    def __init__(self, model: str | Path, joints: Sequence[str]) -> None:
        self.kin = ArmKinematics(model, joints)
        try:
            self.solve = stanford_solver(StanfordArmIK(self.kin))
            self.closed_form = True
        except KinematicsError:  # another geometry: damped least squares from the via before
            self.solve = numeric_solver(self.kin)
            self.closed_form = False

    def table(self, spec: MoveSpec, here: Sequence[float], env: Environment) -> Prepared:
        durations = segment_durations(spec, env)
        frames = [self._frame(v.goal[0], v.name, env) for v in spec.vias]
        dep, app = spec.departure, spec.approach
        depart = float(evaluate(dep.distance, env)) if dep else 0.0
        approach = float(evaluate(app.distance, env)) if app else 0.0
        for what, spec_d, d in (("a DEPARTURE", dep, depart), ("an APPROACH", app, approach)):
            if spec_d is not None and not d > 0:  # (0 would drop a segment that is timed)
                raise ProgramError(f"{what} must be positive, got {d:g} m")
        ms = [_ms(d) for d in durations]
        k = 1 if dep else 0
        frame_vias = [FrameVia(f, v.name, m) for f, v, m in
                      zip(frames, spec.vias, ms[k:k + len(frames) - 1] + ms[-1:], strict=True)]
        frame_list = deproached(self.kin.forward(here), frame_vias, departure=depart,
                                departure_ms=ms[0], approach=approach,
                                approach_ms=ms[-2] if app else 0, tool_axis=TOOL_AXIS)
        # per frame of the seed's list: its id (the frame word) and its THEN code
        goal = spec.vias[-1]
        marks = [(0, None)] * bool(dep) + [(v.frame, v.then) for v in spec.vias[:-1]] \
            + [(goal.frame, None)] * bool(app) + [(goal.frame, goal.then)]
        try:
            if spec.straight is None:
                go, ends = solve_frames(here, frame_list, self.solve), list(range(len(marks)))
            else:
                go, ends = straight_go_table(here, frame_list, self.solve, self.kin.forward,
                                             float(evaluate(spec.straight, env)))
        except KinematicsError as exc:
            raise ProgramError(str(exc)) from None
        # a via STRAIGHT added is no frame and has no THEN code
        at = [(0, None)] * len(go.vias)
        for end, mark in zip(ends, marks, strict=True):
            at[end] = mark
        vias = tuple(Via(v.positions, v.duration_ms, i + 1, at[i][0])
                     for i, v in enumerate(go.vias))
        return Prepared(GoTable(go.start, vias),
                        _cumulative([v.duration_ms * 1e-3 for v in go.vias]),
                        [then for _, then in at])

    @staticmethod
    def _frame(x: tuple, name: str, env: Environment) -> Frame:
        value = evaluate(x, env)
        if not isinstance(value, Frame):
            raise ProgramError(f"{name} is not a frame")
        return value

    def check_reachable(self, code: Code) -> None:
        """Before anything moves: every frame of a move to frames that is a constant (no
        variable, no joint function) is solved in some configuration within the joints'
        limits, with its approach; refused naming the frame and its line. A variable counts
        as a constant when the program assigns it once, a constant (``FRAME place =
        FRAME(...)``). (The closed form only: the numeric solver's answer depends on where it
        starts.)"""
        env = _Constants(code)
        for spec in code.moves if self.closed_form else ():
            if not spec.to_frames:
                continue
            for v in spec.vias:
                try:
                    frame = self._frame(v.goal[0], v.name, env)
                    targets = [(frame, v.name)]
                    if spec.approach is not None and v is spec.vias[-1]:
                        d = float(evaluate(spec.approach.distance, env))
                        targets.append((frame.along(TOOL_AXIS, -d), f"approach of {v.name}"))
                except (ProgramError, ArithmeticError, ValueError, TypeError, LookupError):
                    continue  # not a constant: prepare move solves it when it runs
                for f, name in targets:
                    try:
                        self.solve(f, [0.0] * len(self.kin.joint_ids), name)
                    except KinematicsError as exc:
                        raise ProgramError(f"{code.source}:{v.pos[0]}:{v.pos[1]}: {exc}"
                                           ) from None


class _Constants(Unknown):
    """The environment of a constant expression, before the program runs. A variable is a
    constant when the program never changes it: never assigned (its initial value: a
    SCALAR's, a FRAME's identity), or assigned once, by its own declaration (``FRAME place =
    FRAME(...)``), and never affixed. Anything else is not known yet."""

    def __init__(self, code: Code) -> None:
        self.code = code
        self.assigned: dict[str, list[tuple[tuple, tuple[int, int]]]] = {}
        self.affixed = {ins.args[0] for ins in code.instructions if ins.op == "AFFIX"}
        for ins in code.instructions:
            if ins.op == "ASSIGN":
                self.assigned.setdefault(ins.args[0], []).append((ins.args[1], ins.pos))
        self._visiting: set[str] = set()

    def variable(self, name: str) -> Any:
        assigns = self.assigned.get(name, [])
        if name in self.affixed or name in self._visiting:
            raise ProgramError(name)
        if not assigns:
            return self.code.variables[name]
        if len(assigns) != 1 or assigns[0][1] != self.code.declared.get(name):
            raise ProgramError(name)  # (assigned by a statement: known when it has run)
        tree = assigns[0][0]
        self._visiting.add(name)
        try:
            return evaluate(tree, self)
        finally:
            self._visiting.discard(name)
