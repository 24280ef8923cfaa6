"""Two edges a review of issue 11's restructuring found: an armed segment move with a mode
switch pending does not start at the SYNC before the switch (it would leave a follower that no
mode runs); an RPDO default mapping that remapping would refuse (an entry of the wrong length, a
missing object) is refused entry by entry with EMCY 0x6320 while the other entries apply, as
before writers were compiled."""

from __future__ import annotations

import struct

from firmware_model import ServoNode
from firmware_model.segments import LocationSegment, encode_location_table
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink
from tests.conftest import eds_with_defaults, make_rig


def test_an_armed_move_does_not_start_when_a_mode_switch_is_pending():
    rig = make_rig()
    m = rig.master
    m.sdo[0x2100].raw = encode_location_table([LocationSegment.rest_to_rest(0.0, 1.0, 1000)])
    rig.enable(mode=-1)
    m.sdo[0x2300].raw = 1  # armed: starts at the next SYNC
    m.sdo[0x6060].raw = 1  # accepted (nothing runs yet); the switch happens at the next tick
    rig.link.sync()  # before that tick
    assert rig.drive.segments.follower is None
    rig.run(ticks=1)
    assert m.sdo[0x6061].raw == 1
    assert m.sdo[0x2310].raw == 0x10  # STOPPED, never STARTED
    rig.run(0.3)
    assert rig.drive.segments.follower is None and abs(rig.joint.q) < 1e-3
    m.sdo[0x6060].raw = 8  # nothing left to refuse it
    rig.run(ticks=1)
    assert m.sdo[0x6061].raw == 8


def test_an_unfit_default_rpdo_entry_is_refused_per_frame_and_the_rest_applies(tmp_path):
    for entry, frame in (("0x60400008", bytes([0x06, 0x01])),  # 0x6040 mapped as 8 bits
                         ("0x20FF0010", bytes([0x06, 0x00, 0x01]))):  # no 0x20FF
        eds = eds_with_defaults(tmp_path / "d.eds", {"1600sub1": entry})
        joint = RigidJoint()
        node = ServoNode(3, joint, eds=eds)
        link = VirtualLink([node], joint.step)
        link.power_on()
        link.run(ticks=1)
        link.deliver(0x000, bytes([0x01, 3]))  # operational
        n = len(link.frames)
        link.deliver(0x203, frame)  # RPDO1: the bad entry, then 0x6060 = 1
        emcy = [struct.unpack_from("<H", d)[0] for _, c, d in link.frames[n:] if c == 0x83]
        assert emcy == [0x6320], entry
        assert node.store.value(0x6060) == 1 and node.store.value(0x6040) == 0, entry
