"""Cyclic synchronous torque (mode 10): the master's torque, latched at SYNC, at each tick.

The torque demand is the target torque 0x6071 plus the torque offset 0x60B2 (both per mille of
0x6076 rated torque), limited by 0x6072; there is no position control, so no following error
(0x60F4 reads 0, bit 13 stays 0). The position demand tracks the joint, so a halt, quick stop
or disable starts its position ramp from the joint's real motion (CiA 402 lets a drive stop a
torque mode on its position ramps; this one does, then holds). Software position limits 0x607D
still protect: past a limit, torque that would drive the joint further out is cut to 0 and bit
11 (internal limit active) is set. Bit 12: the drive follows the target torque (Operation
enabled, brake open, not halted); bit 10 only has its halt meaning.
"""

from __future__ import annotations

from firmware_model.modes import BIT_SETPOINT_ACK, OperationMode


class CyclicSynchronousTorque(OperationMode):
    code = 10

    def demand(self, v: float) -> tuple[float, bool]:
        d = self.drive
        dem = d.demand
        dem.position, dem.velocity = d.position, v
        tau = d.target_torque + d.torque_offset
        prm = d.params
        if (d.position > prm.sw_max and tau > 0.0) or (d.position < prm.sw_min and tau < 0.0):
            tau = 0.0  # (bit 11 comes from the position demand being past the limit)
        return tau, False

    def status_bits(self) -> int:
        return BIT_SETPOINT_ACK if self.drive.following_command else 0
