"""Profile position (mode 1): the drive's own trapezoidal profile to each new set point.

A set point is taken on the rising edge of controlword bit 4 (new set point) in Operation
enabled: absolute, or relative (bit 6) to the present target, at once (bit 5, change set
immediately) or after the present one (a single set-point buffer). Bit 12 acknowledges it until
bit 4 falls; bit 10 is set once no target is pending and the joint has been within 0x6067 of the
resting demand for 0x6068. A target beyond the software limits (or beyond the warning tracks'
L1/L2) is limited to them and bit 11 says so for that target.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_model.modes import (
    BIT_FOLLOWING_ERROR,
    BIT_SETPOINT_ACK,
    OperationMode,
    position_window,
)
from firmware_model.profile import profile_step

if TYPE_CHECKING:
    from firmware_model.drive import Drive


class ProfilePosition(OperationMode):
    code = 1

    def __init__(self, drive: Drive) -> None:
        super().__init__(drive)
        self.target: float | None = None  # the set point being moved to
        self.next: float | None = None  # the buffered one
        self.setpoint_ack = False
        self.limited = False

    def demand(self, v: float) -> tuple[float, bool]:
        if self.target is not None:
            prm = self.drive.params
            if profile_step(self.drive.demand, self.target, prm.profile_velocity,
                            prm.profile_acceleration, prm.profile_deceleration, self.drive.dt):
                self.target, self.next = self.next, None
        return 0.0, True

    def status_bits(self) -> int:
        return (BIT_SETPOINT_ACK if self.setpoint_ack else 0) | \
            (BIT_FOLLOWING_ERROR if self.drive.following_error_flag else 0)

    def target_reached(self, p: float, v: float) -> bool:
        d = self.drive
        if d.halted:
            return abs(v) <= d.params.standstill_velocity
        # while a target is pending the joint is on its way; once none is, the demand rests
        # on the last one
        return position_window(d, d.demand.position, self.target is not None, p)

    def on_controlword(self, cw: int, rising_bit4: bool) -> None:
        if not self.drive.operation_enabled:
            return
        if rising_bit4:
            self._new_setpoint(cw)
        elif not cw & 0x10:
            self.setpoint_ack = False

    def transition(self, number: int) -> None:
        if number in (4, 16):  # enable operation: no set point survives
            self.target = self.next = None
            self.setpoint_ack = False
        elif number in (5, 8, 9, 11, 13):  # leaving Operation enabled
            self.setpoint_ack = False

    def switched(self) -> None:
        self.target = self.next = None
        self.setpoint_ack = False

    def _new_setpoint(self, cw: int) -> None:
        d = self.drive
        target = d.target_position
        if cw & 0x40:  # relative
            base = self.target if self.target is not None else d.demand.position
            target = base + target
        # The target itself is limited (software limits, and never beyond L1/L2), so that the
        # generator does not run on outside the range while the set point is clamped.
        prm = d.params
        lo, hi = prm.sw_min, prm.sw_max
        if prm.tracks is not None:
            lo, hi = max(lo, prm.tracks.l1), min(hi, prm.tracks.l2)
        self.limited = not lo <= target <= hi
        target = min(max(target, lo), hi)
        if self.target is None or cw & 0x20:  # idle, or change set immediately
            self.target, self.next = target, None
        else:
            self.next = target
        self.setpoint_ack = True
