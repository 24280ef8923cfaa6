"""The node's objects at their edges (firmware_model/node.py, object_store.py): a torque offset
in per mille of the rated torque, a gain of 0 is a gain, the high limit of the warning tracks is
checked with the others, leaving Operation enabled clears the set-point acknowledge, a reset
communication feeds the restored communication objects to the node again, and a block upload
switched to a segmented upload goes on as one (a mutation run found each unchecked)."""

from __future__ import annotations

import pytest

from firmware_model import ServoNode
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink
from tests.conftest import NODE_ID, make_rig, sent
from tests.sdo_frames import exchange
from tests.test_mutants_pdo import TPDO1, operational, remap


def test_a_torque_offset_is_per_mille_of_the_rated_torque(rig):
    rated = rig.master.sdo[0x6076].raw / 1000.0  # mN m -> N m
    rig.master.sdo[0x60B2].raw = 250
    assert rig.drive.torque_offset == pytest.approx(0.25 * rated, rel=1e-12)


def test_a_gain_of_zero_is_taken(rig):
    rig.master.sdo[0x2400][3].raw = 0.0  # no integral action
    rig.run(ticks=1)
    assert rig.master.sdo[0x2400][3].raw == 0.0
    assert rig.drive.servo.gains.ki == 0.0


def test_the_high_limit_of_the_warning_tracks_is_checked_with_the_others(rig):
    w2 = rig.master.sdo[0x2500][3].raw
    assert rig.abort_code(0x2500, 4, w2 - 0.1) == 0x06090030  # L2 below W2
    assert rig.master.sdo[0x2500][4].raw > w2


def test_leaving_operation_enabled_clears_the_set_point_acknowledge(rig):
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(0.3)
    rig.cw(0x1F)
    assert rig.master.sdo[0x6041].raw & 0x1000
    rig.cw(0x02)  # quick stop, bit 4 still set
    assert rig.master.sdo[0x6041].raw & 0x1000 == 0


def test_a_reset_communication_feeds_the_restored_objects_to_the_node(rig):
    assert rig.master.sdo[0x1017].raw == 0  # the EDS default: no heartbeat
    rig.master.sdo[0x1017].raw = 10
    rig.run(0.05)
    assert len(sent(rig, 0x700 + NODE_ID)) >= 4
    rig.link.deliver(0x000, bytes([0x82, NODE_ID]))  # reset communication
    rig.run(ticks=1)
    k = len(rig.link.frames)
    rig.run(0.1)
    assert rig.master.sdo[0x1017].raw == 0
    assert sent(rig, 0x700 + NODE_ID, k) == []  # the producer stopped with its object


def test_a_block_upload_switched_to_a_segmented_upload_goes_on_as_one(rig):
    name = rig.master.sdo.upload(0x1008, 0)
    assert 4 < len(name) <= 0x7F
    # block upload initiate, 127 segments per block, protocol switch threshold 127 bytes
    (answer,) = exchange(rig, bytes([0xA4, 0x08, 0x10, 0x00, 0x7F, 0x7F, 0, 0]))
    assert answer[0] == 0x41 and int.from_bytes(answer[4:], "little") == len(name)
    got, toggle = b"", 0
    while True:
        (seg,) = exchange(rig, bytes([0x60 | toggle << 4]) + bytes(7))
        assert seg[0] & 0xE0 == 0x00 and (seg[0] >> 4) & 1 == toggle, seg.hex()
        got += seg[1:8 - ((seg[0] >> 1) & 0x7)]
        toggle ^= 1
        if seg[0] & 0x01:
            break
    assert got == name


def test_the_communication_profile_area_is_0x1000_to_0x1fff():
    from firmware_model.object_store import is_communication_object

    assert [is_communication_object(i) for i in (0x0FFF, 0x1000, 0x1FFF, 0x2000)] == [
        False, True, True, False]


class CountingJoint(RigidJoint):
    """A rigid joint that counts the brake commands the drive writes to it."""

    def __init__(self) -> None:
        super().__init__()
        self.brake_writes: list[bool] = []

    def set_brake(self, engaged: bool) -> None:
        self.brake_writes.append(engaged)
        super().set_brake(engaged)


def test_the_drive_writes_its_brake_output_only_when_it_changes():
    rig = make_rig(port=CountingJoint())
    rig.enable()
    rig.run(0.2)
    rig.cw(0x06)  # shutdown: the brake closes again
    rig.run(0.2)
    assert rig.joint.brake_writes == [True, False, True]


def test_a_stored_heartbeat_period_beats_from_the_boot_up_on():
    joint = RigidJoint()
    node = ServoNode(NODE_ID, joint, stored={(0x1017, 0): 20})
    link = VirtualLink([node], joint.step)
    link.add_master(NODE_ID, node.profile.eds)
    link.power_on()
    link.run(0.1)
    times = [t for t, c, _ in link.frames if c == 0x700 + NODE_ID]
    boot = times[0]  # the boot-up message, then one heartbeat every 20 ms
    assert [t - boot for t in times[1:4]] == [20_000, 40_000, 60_000]  # us


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_a_parameter_that_is_not_a_number_is_refused_as_a_wrong_value(rig, value):
    kp = rig.master.sdo[0x2400][1].raw
    assert rig.abort_code(0x2400, 1, value) == 0x06090030
    assert rig.master.sdo[0x2400][1].raw == kp


def test_a_tpdo_carries_a_plain_dictionary_object_at_its_value(rig):
    rig.master.sdo[0x6060].raw = 8
    remap(rig, 0x1800, 0x1A00, [0x60600008])
    operational(rig)
    k = len(rig.link.frames)
    rig.link.sync()
    assert sent(rig, TPDO1, k) == [bytes([8])]


def test_with_no_mode_the_target_is_never_reached(rig):
    rig.enable(mode=0)
    rig.run(0.3)
    assert rig.drive.sm.state.name == "OPERATION_ENABLED"
    assert rig.master.sdo[0x6041].raw & 0x0400 == 0
