"""The drive's modes of operation (0x6060 / 0x6061), one object per mode.

A mode owns what differs between modes: its demand (what the servo is asked to follow, or the
torque it is asked to give), what statusword bits 10, 12 and 13 mean in it, what halt and the
state machine's transitions do to its own state, and its reaction to SYNC and to the
controlword. What all modes share stays in :class:`~firmware_model.drive.Drive`: the power
state machine, the brake, stop ramps, software limits and warning tracks, the servo law, the
following-error check and the position window.

Every drive has one object of each mode its profile supports, kept for its life (a segment
table stays loaded while the drive is in another mode). The drive calls the active mode once
per servo tick (:meth:`OperationMode.demand`, :meth:`OperationMode.target_reached`) and on
events. To add a mode: subclass
:class:`OperationMode`, give it a ``code``, add it to :data:`MODE_CLASSES` and to a profile's
``modes`` (``drive_profile.py``), and the objects it reads to the object map.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Final

if TYPE_CHECKING:
    from firmware_model.drive import Drive

BIT_SETPOINT_ACK: Final = 0x1000  # bit 12: set-point ack (PP), following (CSx), running (-1)
BIT_FOLLOWING_ERROR: Final = 0x2000  # bit 13: following error (position modes)


class OperationMode:
    """A mode of operation: by default (mode 0, "no mode") the servo holds its demand."""

    code: ClassVar[int] = 0
    limited = False  # the mode's own target was limited (statusword bit 11 from the mode)

    def __init__(self, drive: Drive) -> None:
        self.drive = drive

    def demand(self, v: float) -> tuple[float, bool]:
        """One tick's demand, written into ``drive.demand``: returns (torque feed-forward N m,
        position control on). Called in Operation enabled, brake open, not halted."""
        self.drive.demand.velocity = 0.0  # hold
        return 0.0, True

    def status_bits(self) -> int:
        """Statusword bits 12 and 13 as this mode defines them."""
        return 0

    def target_reached(self, p: float, v: float) -> bool:
        """Statusword bit 10 in Operation enabled. With halt set it means "at standstill" in
        every mode that defines it (CiA 402)."""
        d = self.drive
        return d.halted and abs(v) <= d.params.standstill_velocity

    def on_sync(self) -> None:
        """SYNC received, after the synchronous RPDOs were applied."""

    def on_controlword(self, cw: int, rising_bit4: bool) -> None:
        """A controlword was written (after the state machine took it)."""

    def transition(self, number: int) -> None:
        """The state machine took transition ``number`` (called for every mode object)."""

    def switched(self) -> None:
        """The drive switched its mode of operation (called for every mode object)."""


def position_window(drive: Drive, goal: float, moving: bool, p: float) -> bool:
    """Bit 10 of a position mode: the joint within 0x6067 of ``goal`` and not ``moving`` for
    0x6068 without a break (the timer restarts whenever it leaves)."""
    prm = drive.params
    if not moving and abs(goal - p) <= prm.position_window:
        if drive.in_window_since_us is None:
            drive.in_window_since_us = drive.now_us
        return drive.now_us - drive.in_window_since_us >= prm.position_window_time_us
    drive.in_window_since_us = None
    return False


from firmware_model.modes.cyclic_position import CyclicSynchronousPosition  # noqa: E402
from firmware_model.modes.cyclic_torque import CyclicSynchronousTorque  # noqa: E402
from firmware_model.modes.profile_position import ProfilePosition  # noqa: E402
from firmware_model.modes.segment_table import SegmentTable  # noqa: E402

# code -> class: every mode the firmware has (a profile offers a subset)
MODE_CLASSES: dict[int, type[OperationMode]] = {
    m.code: m for m in (OperationMode, ProfilePosition, CyclicSynchronousPosition,
                        CyclicSynchronousTorque, SegmentTable)}

__all__ = ["BIT_FOLLOWING_ERROR", "BIT_SETPOINT_ACK", "MODE_CLASSES", "CyclicSynchronousPosition",
           "CyclicSynchronousTorque", "OperationMode", "ProfilePosition", "SegmentTable",
           "position_window"]
