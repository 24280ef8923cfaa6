"""More edges a sampled mutation run found unchecked (firmware_model/drive.py, node.py): the
statusword before the first servo tick, a second stop timed afresh after the servo followed set
points again, a quick stop with no segment move leaving the joint status alone, CSP's target
reached only once the interpolation is over, and node 1's heartbeat heard like any other."""

from __future__ import annotations

import struct

from firmware_model import ServoNode
from firmware_model.drive import SEG_START, JointStatus
from firmware_model.segments import LocationSegment
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink
from tests.conftest import NODE_ID, SlippingJoint, eds_with_defaults, emcys, make_rig, ticks_until


def test_before_its_first_tick_a_drive_is_not_ready_to_switch_on():
    joint = RigidJoint()
    node = ServoNode(NODE_ID, joint)
    link = VirtualLink([node], joint.step)
    link.power_on()  # booted, pre-operational, no servo tick yet
    k = len(link.frames)
    link.deliver(0x600 + NODE_ID, bytes([0x40, 0x41, 0x60, 0, 0, 0, 0, 0]))
    (reply,) = [d for _, c, d in link.frames[k:] if c == 0x580 + NODE_ID]
    assert reply[:4] == bytes([0x4B, 0x41, 0x60, 0x00])
    assert struct.unpack_from("<H", reply, 4)[0] == 0x0000  # nothing else set, bit 10 neither


def test_a_second_halted_segment_move_is_timed_from_its_own_halt():
    rig = make_rig(port=SlippingJoint())  # never stands still: every stop ends by 0x2611
    rig.master.sdo[0x6065].raw = 2**31 - 1
    rig.master.sdo[0x2611].raw = 400  # longer than the ramp down
    rig.master.sdo[0x605D].raw = 1  # halt: slow-down ramp
    rig.enable(mode=-1)
    d = rig.drive
    durations = []
    for _ in range(2):
        d.segments.load_location_table(
            (LocationSegment.rest_to_rest(d.position, d.position + 0.5, 1000),))
        d.segment_control(SEG_START)
        rig.run(0.1)  # (the second time the brake opens again first)
        rig.link.sync()
        ticks_until(rig, lambda: d.segments.joint_status & JointStatus.RUNNING)
        rig.run(0.1)  # the servo follows the table: no stop in progress
        rig.cw(0x10F)  # halt
        durations.append(ticks_until(rig, lambda: d.parked))  # after the stop's first tick
        rig.cw(0x0F)  # halt off
        rig.run(0.2)
    assert durations == [400, 400]


def test_a_quick_stop_with_no_segment_move_leaves_the_joint_status_alone(rig):
    rig.enable(mode=-1)
    assert rig.master.sdo[0x2310].raw == 0
    rig.cw(0x02)
    assert rig.master.sdo[0x2310].raw == 0  # nothing was stopped


def test_csp_reports_target_reached_only_once_the_interpolation_is_over(rig):
    rig.master.sdo[0x6068].raw = 0  # no window time: reached as soon as it counts
    rig.enable(mode=8)
    period_ms = rig.master.sdo[0x60C2][1].raw  # interpolation period, 10 ms
    window = rig.master.sdo[0x6067].raw
    rig.link.sync()
    rig.run(0.05)
    assert rig.drive.statusword & 0x0400  # standing at its set point
    rig.master.sdo[0x607A].raw = rig.master.sdo[0x6064].raw + window // 2  # inside the window
    rig.link.sync()
    rig.run(ticks=1)
    assert not rig.drive.statusword & 0x0400  # interpolating toward it
    rig.run((period_ms + 2) / 1000)
    assert rig.drive.statusword & 0x0400


def test_the_heartbeat_of_node_1_is_watched_like_any_other():
    rig = make_rig()
    rig.master.sdo[0x1016][1].raw = (1 << 16) | 100  # watch node 1, 100 ms
    k = len(rig.link.frames)
    for _ in range(6):
        rig.link.deliver(0x701, bytes([0x05]))
        rig.run(0.05)
    assert emcys(rig, k) == []  # heard every 50 ms: alive
    rig.run(0.2)  # then silent: lost (monitoring started with its first heartbeat)
    assert [code for code, _ in emcys(rig, k)] == [0x8130]


def test_an_upside_down_default_limit_pair_is_refused_at_boot_and_logged(tmp_path, caplog):
    from dataclasses import replace

    from firmware_model import FULL_PROFILE

    eds = eds_with_defaults(tmp_path / "limits_upside_down.eds",  # min 100 counts, max -100
                            {"607Dsub1": "100", "607Dsub2": "-100"})
    caplog.set_level("WARNING", logger="firmware_model.object_store")
    node = ServoNode(NODE_ID, RigidJoint(), profile=replace(FULL_PROFILE, eds=eds))
    node.power_on()
    why = "Code 0x06090036, Maximum value is less than minimum value"
    assert [r.getMessage() for r in caplog.records] == [
        f"restoring 0x607D:01 refused: {why}", f"restoring 0x607D:02 refused: {why}"]
