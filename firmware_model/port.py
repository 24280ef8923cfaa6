"""The drive's port to its joint: the four signals a real servo amplifier has.

A real drive reads an encoder and a tachometer, drives motor current and switches a brake
output. The simulated drive sees its joint through exactly that, so the same firmware runs
against a MuJoCo plant (sim_bridge), a rigid-body joint in a unit test, or anything else that
implements these four methods. Units are the joint's SI units (rad, rad/s, N m; or m, m/s, N).
"""

from __future__ import annotations

from typing import Protocol


class JointPort(Protocol):
    def position(self) -> float:
        """Joint position as the encoder reports it."""
        ...

    def velocity(self) -> float:
        """Joint velocity."""
        ...

    def set_torque(self, torque: float) -> None:
        """Motor torque (or force) command for the coming servo period."""
        ...

    def set_brake(self, engaged: bool) -> None:
        """Brake output: True = brake applied (holding), False = released."""
        ...
