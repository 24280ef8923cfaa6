"""Affixment: a frame carried by another (AL's AFFIX), where it is cheap (issue 12).

``AFFIX block TO hand`` (after the hand has closed on the block) makes the variable ``block``
hold a :class:`Carried`: its parent (a frame variable, or the hand: the tool frame where the
joints are now) and where it was in the parent at that moment. Reading the variable then gives
the parent's frame now times that offset, so the block's frame moves with the hand and a later
``MOVE ARM TO (block + lift)`` means where the block is now. ``UNFIX block`` (or any assignment
to it) leaves the frame where it is, as a plain value again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hal_hil.frames import Frame
from hal_hil.runtime.expressions import ProgramError


@dataclass(frozen=True)
class Carried:
    parent: str  # a frame variable, or the hand's name
    offset: Frame  # where the frame was in its parent when affixed


class Affixments:
    """Reads and makes carried frames; ``raw`` gives a variable's stored value, ``tool`` the
    tool frame now (None: no kinematics), ``hand`` the hand's name (or None)."""

    def __init__(self, raw: Callable[[str], Any], tool: Callable[[], Frame] | None,
                 hand: str | None) -> None:
        self.raw, self.tool, self.hand = raw, tool, hand

    def value(self, name: str) -> Any:
        v = self.raw(name)
        return self.frame_of(v.parent) * v.offset if isinstance(v, Carried) else v

    def frame_of(self, parent: str) -> Frame:
        if parent == self.hand:
            if self.tool is None:
                raise ProgramError("AFFIX to the hand needs the arm's kinematics: the robot "
                                   "config has no model:")
            return self.tool()
        value = self.value(parent)
        if not isinstance(value, Frame):
            raise ProgramError(f"{parent} is not a frame")
        return value

    def affix(self, name: str, parent: str) -> Carried:
        """The record to store in ``name``: refused if ``parent`` is carried by ``name``."""
        p: Any = parent
        while p != self.hand:
            v = self.raw(p)
            if not isinstance(v, Carried):
                break
            if v.parent == name:
                raise ProgramError(f"AFFIX {name} TO {parent}: {parent} is carried by {name}")
            p = v.parent
        here = self.value(name)
        return Carried(parent, ~self.frame_of(parent) * here)
