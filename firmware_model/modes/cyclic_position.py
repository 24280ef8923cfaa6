"""Cyclic synchronous position (mode 8): a target position per SYNC, interpolated per tick.

At each SYNC the drive latches 0x607A and interpolates to it over the interpolation period
0x60C2 with a cubic (Hermite) that starts with the demand's present velocity and ends with the
slope of this step, so position and velocity demand are continuous across SYNCs (a linear
interpolation would step the velocity demand every period and kick the servo's damping term).
Reached, the target is held; a late SYNC holds the target. 0x60B2 is the torque feed-forward.
Bit 12: the drive follows the command (Operation enabled, brake open, not halted); bit 13: the
following error. Bit 10 is undefined in CSP by CiA 402; a profile may define it (the full
profile: the joint within the position window of a set point it has finished interpolating to).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_model.modes import (
    BIT_FOLLOWING_ERROR,
    BIT_SETPOINT_ACK,
    OperationMode,
    position_window,
)

if TYPE_CHECKING:
    from firmware_model.drive import Drive


class CyclicSynchronousPosition(OperationMode):
    code = 8

    def __init__(self, drive: Drive) -> None:
        super().__init__(drive)
        self.valid = False  # a target has been latched since the mode began
        self.from_ = 0.0
        self.to = 0.0
        self.coefficients = (0.0, 0.0, 0.0, 0.0)  # the cubic in s = t / T: c3, c2, c1, c0
        self.period = 0.01  # T, s, as latched at SYNC
        self.elapsed_us = 0
        self._bit10 = drive.profile.csp_target_reached

    def on_sync(self) -> None:
        d = self.drive
        if self.valid:  # continue from the demand as it is: C1 across SYNCs
            p0, v0 = d.demand.position, d.demand.velocity
        else:
            p0, v0 = d.position, 0.0
        self.from_ = p0
        self.to = p1 = d.target_position
        self.elapsed_us = 0
        self.valid = True
        # the coefficients, once per SYNC (the ticks only evaluate)
        self.period = T = max(d.params.interpolation_period_us, d.dt_us) * 1e-6
        m0 = v0 * T
        m1 = p1 - p0
        self.coefficients = (2 * p0 + m0 - 2 * p1 + m1, -3 * p0 - 2 * m0 + 3 * p1 - m1, m0, p0)

    def demand(self, v: float) -> tuple[float, bool]:
        d = self.drive
        if self.valid:
            dem = d.demand
            dt_us = d.dt_us
            self.elapsed_us = e = self.elapsed_us + dt_us
            T_us = d.params.interpolation_period_us
            if T_us < dt_us:
                T_us = dt_us
            if e > T_us:  # the next SYNC is late: hold the target (at e == T it is just
                #           reached, with this step's velocity, as the next one begins)
                dem.position, dem.velocity = self.to, 0.0
                self.elapsed_us = T_us + dt_us
            else:
                s = e / T_us
                c3, c2, c1, c0 = self.coefficients
                # exactly the target at the end (the polynomial would round next to it, and a
                # joint at rest would look as if it were still moving)
                dem.position = self.to if e == T_us else ((c3 * s + c2) * s + c1) * s + c0
                dem.velocity = ((3 * c3 * s + 2 * c2) * s + c1) / self.period
        return d.torque_offset, True

    def status_bits(self) -> int:
        d = self.drive
        return (BIT_SETPOINT_ACK if d.following_command else 0) | \
            (BIT_FOLLOWING_ERROR if d.following_error_flag else 0)

    def target_reached(self, p: float, v: float) -> bool:
        d = self.drive
        if not self._bit10:
            d.in_window_since_us = None  # CiA 402 defines bit 10 for the profile modes only
            return False
        if d.halted:
            return abs(v) <= d.params.standstill_velocity
        # the set point the drive may reach (a target in a warning track is deflected; bit 11
        # says so): reached when the joint is there and the interpolation is done
        interpolating = self.elapsed_us < d.params.interpolation_period_us
        moving = self.valid and interpolating and self.to != self.from_
        return position_window(d, d.set_point, moving, p)

    def transition(self, number: int) -> None:
        if number in (4, 16):
            self.valid = False

    def switched(self) -> None:
        self.valid = False
