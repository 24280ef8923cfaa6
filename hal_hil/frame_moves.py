"""GO tables of frames (issue 12, item 3, the planning part): frames in, a joint GO table out.

The seed's GO table is "a list of frames through which the motion is to proceed ... the first
one is the deproach of the start frame; the penultimate is the deproach of the final frame".
:func:`go_table_of_frames` makes that list and solves each frame for joint values when it runs.
Prepare move calls it each time, so a frame that a program moved after the move was written
moves the path.

* Departure ``d`` (> 0): the first via is the start frame backed off ``d`` along the tool axis.
  The start frame is the tool where the joints are now.
* Approach ``a`` (> 0): the via before the last is the goal frame backed off ``a`` along the
  tool axis, so the tool comes in along its own axis.
* Each frame is solved nearest the joint values of the via before it (the start's for the
  first), so the arm keeps its configuration through the move unless a frame forces a change.
* A frame the arm cannot take raises :class:`~hal_hil.kinematics.KinematicsError` naming it
  ("approach of place", "place"), before anything moves.

The tool axis is the tool site's own x on the Stanford arm model (``TOOL_AXIS``). Durations are
per via, as in a joint GO table: the departure's and the approach's are their own argument.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hal_hil.frames import Frame
from hal_hil.kinematics import ArmKinematics, StanfordArmIK, numeric_ik
from hal_hil.trajectory import GoTable, Via

TOOL_AXIS = (1.0, 0.0, 0.0)  # the tool points along its site's x (configs/stanford_arm.xml)

Solve = Callable[[Frame, Sequence[float], str], np.ndarray]  # (frame, near, its name) -> q


@dataclass(frozen=True)
class FrameVia:
    """A via given as a frame: where the tool is to be, its name (for errors and logs), the
    time to reach it and its THEN code."""

    frame: Frame
    name: str
    duration_ms: int
    then_tag: int = 0


def deproached(start_frame: Frame, vias: Sequence[FrameVia], *, departure: float = 0.0,
               departure_ms: int = 500, approach: float = 0.0, approach_ms: int = 500,
               tool_axis: Sequence[float] = TOOL_AXIS) -> list[FrameVia]:
    """The seed's list of frames: the start's deproach (if ``departure``), the vias, the
    goal's deproach (if ``approach``), the goal."""
    if not vias:
        raise ValueError("a GO table of frames needs at least one frame")
    if departure < 0 or approach < 0:
        raise ValueError("approach and departure are distances: not negative")
    frames: list[FrameVia] = []
    if departure > 0:
        frames.append(FrameVia(start_frame.along(tool_axis, -departure), "departure",
                               departure_ms))
    frames.extend(vias[:-1])
    last = vias[-1]
    if approach > 0:
        frames.append(FrameVia(last.frame.along(tool_axis, -approach),
                               f"approach of {last.name}", approach_ms))
    frames.append(last)
    return frames


def solve_frames(start: Sequence[float], frames: Sequence[FrameVia], solve: Solve) -> GoTable:
    """Each frame solved nearest the joint values of the one before (the start's first)."""
    near = list(start)
    joint_vias = []
    for fv in frames:
        q = solve(fv.frame, near, fv.name)
        joint_vias.append(Via(tuple(float(x) for x in q), fv.duration_ms, fv.then_tag))
        near = list(q)
    return GoTable(tuple(float(x) for x in start), tuple(joint_vias))


def go_table_of_frames(start: Sequence[float], vias: Sequence[FrameVia], solve: Solve,
                       forward: Callable[[Sequence[float]], Frame], *,
                       departure: float = 0.0, departure_ms: int = 500,
                       approach: float = 0.0, approach_ms: int = 500,
                       tool_axis: Sequence[float] = TOOL_AXIS) -> GoTable:
    """The joint GO table through ``vias`` from joint values ``start``. ``solve`` is an inverse
    kinematics (e.g. ``StanfordArmIK.inverse`` wrapped) and ``forward`` the tool frame of
    joint values."""
    return solve_frames(start, deproached(forward(start), vias, departure=departure,
                                          departure_ms=departure_ms, approach=approach,
                                          approach_ms=approach_ms, tool_axis=tool_axis), solve)


def stanford_solver(ik: StanfordArmIK) -> Solve:
    """``solve`` for :func:`go_table_of_frames` from the closed form (nearest the via before;
    refusals name the frame)."""
    def solve(frame: Frame, near: Sequence[float], name: str) -> np.ndarray:
        return ik.inverse(frame, current=near, name=name)
    return solve


def numeric_solver(kin: ArmKinematics) -> Solve:
    """``solve`` from the numeric inverse (damped least squares from the via before), for arms
    without a closed form."""
    def solve(frame: Frame, near: Sequence[float], name: str) -> np.ndarray:
        return numeric_ik(kin, frame, near, name=name)
    return solve
