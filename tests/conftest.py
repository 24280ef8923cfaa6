"""Shared fixtures: one simulated drive on a rigid joint, linked to a canopen master in
virtual time (no threads, no sleeping)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import canopen
import pytest

from firmware_model import DEFAULT_EDS, FULL_PROFILE, DriveProfile, ServoNode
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

    def write(self, objects: dict[int, int]) -> None:
        """Each object (sub-index 0) by SDO, in order."""
        for index, value in objects.items():
            self.master.sdo[index].raw = value

    def enable(self, mode: int | None = None) -> None:
        if mode is not None:
            self.master.sdo[0x6060].raw = mode
        for word in (0x06, 0x07, 0x0F):
            self.cw(word)
        self.run(0.1)  # brake release delay

    def counts(self, value: float) -> int:
        """``value`` (joint unit) in the drive's position counts (0x2010:01)."""
        return round(value * self.drive.params.counts_per_unit)

    def abort_code(self, index: int, sub: int, value) -> int:
        with pytest.raises(canopen.SdoAbortedError) as err:
            var = self.master.sdo[index] if sub is None else self.master.sdo[index][sub]
            var.raw = value
        return err.value.code


def make_rig(gravity: float = 0.0, node_id: int = NODE_ID, *,
             profile: DriveProfile = FULL_PROFILE, port=None, stored=None, **joint_kw) -> Rig:
    """A drive of ``profile`` on a rigid joint (or on ``port``, a joint port with a
    ``step(dt)``), commissioned with ``stored`` (ServoNode's non-volatile set), and a master
    that loads the profile's EDS."""
    joint = port if port is not None else RigidJoint(gravity_torque=gravity, **joint_kw)
    node = ServoNode(node_id, joint, profile=profile, stored=stored)
    link = VirtualLink([node], joint.step)
    master = link.add_master(node_id, profile.eds)
    link.power_on()
    link.run(ticks=1)
    return Rig(node, joint, link, master)


@pytest.fixture
def rig() -> Rig:
    return make_rig()


@pytest.fixture
def pp() -> Rig:
    """A drive enabled in profile position (mode 1)."""
    rig = make_rig()
    rig.enable(mode=1)
    return rig


class SlippingJoint:
    """A joint port that never comes to standstill (the load drives it on at 0.5 unit/s,
    whatever the motor does): for stops that can only end by their time-out."""

    def __init__(self) -> None:
        self.t = 0.0

    def position(self) -> float:
        return 0.5 * self.t

    def velocity(self) -> float:
        return 0.5

    def set_torque(self, torque: float) -> None:
        pass

    def set_brake(self, engaged: bool) -> None:
        pass

    def step(self, dt: float) -> None:
        self.t += dt


def eds_with_defaults(path, defaults: dict[str, str]):
    """The node's default EDS written to ``path`` with the DefaultValue of each named section
    (``"6065"``, ``"607Dsub1"``) replaced; returns ``path``."""
    text = DEFAULT_EDS.read_text()
    for name, value in defaults.items():
        section = text.index(f"[{name}]")
        end = text.index("\n[", section)
        body = "\n".join(f"DefaultValue={value}" if line.startswith("DefaultValue=") else line
                         for line in text[section:end].split("\n"))
        text = text[:section] + body + text[end:]
    path.write_text(text)
    return path


def ticks_until(rig: Rig, condition, limit: int = 5000) -> int:
    """Servo ticks run until ``condition()`` holds (at most ``limit``): how many."""
    for n in range(1, limit + 1):
        rig.run(ticks=1)
        if condition():
            return n
    raise AssertionError(f"condition not met in {limit} ticks")


def sent(rig: Rig, can_id: int, since: int = 0) -> list[bytes]:
    """The data of every frame with ``can_id`` on the rig's link from frame ``since`` on."""
    return [d for _, c, d in rig.link.frames[since:] if c == can_id]


def emcys(rig: Rig, since: int = 0) -> list[tuple[int, int]]:
    """(error code, error register) of each EMCY the rig's drive sent from frame ``since``."""
    return [struct.unpack_from("<HB", d) for d in sent(rig, 0x80 + rig.node.id, since)]
