"""What a program needs of the robot, checked before anything moves.

* ``TORQUE(j)`` read by the host needs ``j``'s drive to report its actual torque 0x6077 in a
  TPDO (the layout the master configured); a monitor its drive checks itself does not.
* A move to frames needs the arm's kinematics (the robot config's ``model:``), and its constant
  frames must be reachable (``hal_hil.runtime.prepare.FramePlanner.check_reachable``).

Each refusal is a ``ProgramError`` naming the first place in the program that asks.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from hal_hil.drives import TORQUE_ACTUAL
from hal_hil.joint_link import JointLink
from hal_hil.runtime.code import Code
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.prepare import FramePlanner


def check_feedback_mapped(code: Code, links: dict[str, JointLink],
                          skip: frozenset[int] = frozenset()) -> None:
    """Refuse at the first place that reads the TORQUE of a joint whose drive does not map
    0x6077 (``skip``: the monitors the drives check)."""
    places = [(ins.pos, a) for ins in code.instructions for a in ins.args]
    places += [(m.pos, m.condition) for k, m in enumerate(code.monitors) if k not in skip]
    places += [(v.pos, (v.goal, v.duration)) for mv in code.moves for v in mv.vias]
    for (line, col), value in sorted(places, key=lambda x: x[0]):
        for name in torque_joints(value):
            link = links[name]
            if not any(e.index == TORQUE_ACTUAL for p in link.layout.tpdos.values()
                       for e in p.entries):
                raise ProgramError(
                    f"{code.source}:{line}:{col}: TORQUE({name}): {name}'s drive does not "
                    "report its actual "
                    "torque 0x6077 (map it: the joint's drive profile, pdo: tpdo2)")


def frame_planner(code: Code, model: Path | None, joints: Sequence[str]) -> FramePlanner | None:
    """For a program that moves to frames or affixes one: the arm's kinematics from
    ``model``, its constant frames checked reachable (None for a program without either)."""
    to_frames = [mv.pos for mv in code.moves if mv.to_frames]
    to_frames += [ins.pos for ins in code.instructions if ins.op == "AFFIX"]
    if not to_frames:
        return None
    if model is None:
        line, col = min(to_frames)
        raise ProgramError(f"{code.source}:{line}:{col}: a move to a frame (or an AFFIX) needs "
                           "the arm's kinematics: the robot config has no model:")
    planner = FramePlanner(model, joints)
    planner.check_reachable(code)
    return planner


def torque_joints(value: object) -> list[str]:
    """The joints whose TORQUE an expression (or a nest of tuples of them) reads."""
    out: list[str] = []
    if isinstance(value, tuple):
        if len(value) == 3 and value[0] == "call" and value[1] == "TORQUE":
            out += [a[1] for a in value[2] if isinstance(a, tuple) and a[:1] == ("joint",)]
        for v in value:
            out += torque_joints(v)
    elif isinstance(value, list):
        for v in value:
            out += torque_joints(v)
    return out
