"""Shared fixtures: one simulated drive on a rigid joint, linked to a canopen master in
virtual time (no threads, no sleeping)."""

from __future__ import annotations

from dataclasses import dataclass

import canopen
import pytest

from firmware_model import FULL_PROFILE, DriveProfile, ServoNode
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink

NODE_ID = 3


@dataclass
class Rig:
    node: ServoNode
    joint: RigidJoint
    link: VirtualLink
    master: canopen.RemoteNode

    @property
    def drive(self):
        return self.node.drive

    def run(self, seconds: float = 0.0, **kw) -> None:
        self.link.run(seconds, **kw)

    def cw(self, value: int) -> None:
        """Controlword by SDO, then one servo tick so the drive acts on it."""
        self.master.sdo[0x6040].raw = value
        self.run(ticks=1)

    def enable(self, mode: int | None = None) -> None:
        if mode is not None:
            self.master.sdo[0x6060].raw = mode
        for word in (0x06, 0x07, 0x0F):
            self.cw(word)
        self.run(0.1)  # brake release delay

    def abort_code(self, index: int, sub: int, value) -> int:
        with pytest.raises(canopen.SdoAbortedError) as err:
            var = self.master.sdo[index] if sub is None else self.master.sdo[index][sub]
            var.raw = value
        return err.value.code


def make_rig(gravity: float = 0.0, node_id: int = NODE_ID, *,
             profile: DriveProfile = FULL_PROFILE, **joint_kw) -> Rig:
    """A drive of ``profile`` on a rigid joint, and a master that loads the profile's EDS."""
    joint = RigidJoint(gravity_torque=gravity, **joint_kw)
    node = ServoNode(node_id, joint, profile=profile)
    link = VirtualLink([node], joint.step)
    master = link.add_master(node_id, profile.eds)
    link.power_on()
    link.run(ticks=1)
    return Rig(node, joint, link, master)


@pytest.fixture
def rig() -> Rig:
    return make_rig()
