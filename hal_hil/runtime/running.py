"""A device a program started, as the program runtime keeps it: its scheduler record, its
THEN points and when they ran, and what prepare move made of the move."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

from hal_hil.joint_drivers import status_text
from hal_hil.motion import Device, Move
from hal_hil.runtime.scheduler import Process


@dataclass(eq=False)
class Running:
    """A device a program started: its scheduler record and its THEN points."""

    device: Device
    record: Process
    group: str
    via_times: list[float]  # s from the start, cumulative
    thens: list[str | None]  # label per via
    move: Move  # what prepare move made of it (its GO table: the vias in joint values)
    fired: set[int] = field(default_factory=set)
    terminating: bool = False
    then_at: dict[int, float] = field(default_factory=dict)  # via -> clock time its THEN ran
    started_at: float | None = None  # clock time of the start SYNC

    @cached_property
    def host_timed(self) -> bool:
        """A joint in a standard mode (CSP): the host times the THEN points on its own clock;
        else (segment mode) the drives report them."""
        return any(d.mode > 0 for d in self.device.drivers)

    def status_line(self) -> str:
        return ", ".join(f"{n} {status_text(b)}" for n, b in self.device.status().items())
