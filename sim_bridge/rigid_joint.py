"""A single rigid-body joint: the smallest plant a drive can be tested against.

J * qdd = tau - b * qd - m g l sin(q)  (or a constant load), with a holding brake that locks the
joint while the load stays within its holding torque. Semi-implicit Euler at the servo period.
Until the MuJoCo plant (sim_bridge issue 3) this is what the demo and the firmware tests drive.
"""

from __future__ import annotations

import math


class RigidJoint:
    """Implements :class:`firmware_model.port.JointPort` and steps itself."""

    def __init__(self, inertia: float = 0.5, damping: float = 0.5, gravity_torque: float = 0.0,
                 pendulum: bool = True, brake_holding_torque: float = 50.0,
                 position: float = 0.0, counts_per_unit: float | None = None) -> None:
        self.inertia = inertia
        self.damping = damping
        self.gravity_torque = gravity_torque  # m g l, or a constant load when not pendulum
        self.pendulum = pendulum
        self.brake_holding_torque = brake_holding_torque
        self.q = position
        self.qd = 0.0
        self.tau = 0.0
        self.brake_engaged = True
        self.quantum = 1.0 / counts_per_unit if counts_per_unit else 0.0

    # JointPort
    def position(self) -> float:
        if self.quantum:
            return math.floor(self.q / self.quantum + 0.5) * self.quantum
        return self.q

    def velocity(self) -> float:
        return self.qd

    def set_torque(self, torque: float) -> None:
        self.tau = torque

    def set_brake(self, engaged: bool) -> None:
        self.brake_engaged = engaged

    # plant
    def load(self) -> float:
        return self.gravity_torque * (math.sin(self.q) if self.pendulum else 1.0)

    def step(self, dt: float) -> None:
        net = self.tau - self.load() - self.damping * self.qd
        if self.brake_engaged:
            # Locked while the brake can hold: velocity to zero within its holding torque.
            stop = -self.inertia * self.qd / dt
            needed = stop - net
            if abs(needed) <= self.brake_holding_torque:
                self.qd = 0.0
                return
            net += math.copysign(self.brake_holding_torque, needed)
        self.qd += net / self.inertia * dt
        self.q += self.qd * dt
