"""Frames at the node's door (firmware_model/node.py, object_store.py, drive.py): NMT commands
for another node or of the wrong length, a SYNC with its counter byte, a frame on no mapped
COB-ID, an RPDO outside Operational, a block upload switched to an expedited one, and profile
position's new-set-point bit outside Operation enabled (a mutation run found each unchecked)."""

from __future__ import annotations

import struct

from tests.conftest import NODE_ID, emcys, sent
from tests.sdo_frames import SDO_TX, exchange
from tests.test_mutants_pdo import RPDO1, TPDO1, operational, remap

PRE_OPERATIONAL, OPERATIONAL = 0x7F, 0x05


def nmt_state(rig) -> int:
    return int(rig.node.nmt.state)


def test_nmt_commands_for_another_node_or_of_another_length_are_ignored(rig):
    assert nmt_state(rig) == PRE_OPERATIONAL
    rig.link.deliver(0x000, bytes([0x01, NODE_ID + 1]))  # start node 4
    rig.link.deliver(0x000, bytes([0x01, NODE_ID, 0x00]))  # three bytes
    rig.link.deliver(0x000, bytes([0x01]))  # one byte
    rig.run(ticks=2)
    assert nmt_state(rig) == PRE_OPERATIONAL
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.run(ticks=1)
    assert nmt_state(rig) == OPERATIONAL


def test_a_sync_with_its_counter_byte_is_a_sync(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=1)
    operational(rig)
    k = len(rig.link.frames)
    rig.link.deliver(0x080, bytes([7]))  # SYNC counter 7 (CiA 301: 0 or 1 byte)
    rig.run(ticks=1)
    assert len(sent(rig, TPDO1, k)) == 1 and emcys(rig, k) == []


def test_a_frame_on_no_mapped_cob_id_is_ignored_and_an_rpdo_waits_for_operational(rig):
    remap(rig, 0x1400, 0x1600, [0x60810020], trans_type=255)
    before = rig.master.sdo[0x6081].raw
    k = len(rig.link.frames)
    rig.link.deliver(RPDO1, struct.pack("<I", before + 1000))  # pre-operational: no PDOs
    rig.run(ticks=1)
    assert rig.master.sdo[0x6081].raw == before
    operational(rig)
    rig.link.deliver(0x123, bytes([1, 2, 3]))  # no RPDO there
    rig.run(ticks=1)
    assert emcys(rig, k) == [] and nmt_state(rig) == OPERATIONAL
    rig.link.deliver(RPDO1, struct.pack("<I", before + 1000))
    rig.run(ticks=1)
    assert rig.master.sdo[0x6081].raw == before + 1000


def test_a_block_upload_switched_to_an_expedited_upload_leaves_nothing_open(rig):
    # block upload initiate of 0x1000 (4 bytes, within the protocol switch threshold)
    (answer,) = exchange(rig, bytes([0xA4, 0x00, 0x10, 0x00, 0x7F, 0x04, 0, 0]))
    assert answer[0] == 0x43
    k = len(rig.link.frames)
    rig.run(2.0)  # twice the SDO time-out: nothing to time out
    assert sent(rig, SDO_TX, k) == []


def test_a_new_set_point_outside_operation_enabled_is_not_acknowledged(rig):
    rig.master.sdo[0x6060].raw = 1
    rig.master.sdo[0x607A].raw = rig.counts(0.2)
    rig.cw(0x06)
    rig.cw(0x16)  # Ready to switch on, new-set-point bit set
    assert rig.master.sdo[0x6041].raw & 0x1000 == 0
    rig.cw(0x07)
    rig.cw(0x0F)
    rig.run(0.1)
    assert rig.drive.position == 0.0  # no target was taken before Operation enabled


def test_a_drive_hears_another_drives_heartbeat_on_the_same_bus():
    from firmware_model import ServoNode
    from sim_bridge.rigid_joint import RigidJoint
    from sim_bridge.virtual_link import VirtualLink

    a, b = ServoNode(3, RigidJoint()), ServoNode(4, RigidJoint())
    link = VirtualLink([a, b], lambda dt: None)
    master_a, master_b = link.add_master(3, a.profile.eds), link.add_master(4, b.profile.eds)
    link.power_on()
    link.run(ticks=1)
    master_a.sdo[0x1016][1].raw = (4 << 16) | 50  # node 3 watches node 4, 50 ms
    master_b.sdo[0x1017].raw = 20  # node 4 beats every 20 ms
    link.run(0.2)
    k = len(link.frames)
    master_b.sdo[0x1017].raw = 0  # and falls silent
    link.run(0.2)
    codes = [struct.unpack_from("<H", d)[0] for _, c, d in link.frames[k:] if c == 0x83]
    assert codes == [0x8130]  # node 3 heard it, then lost it
