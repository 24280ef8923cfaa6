"""Drive behaviour against a rigid joint, in virtual time: brake, stops, modes, limits, faults,
segment-table moves."""

from __future__ import annotations

import math
import struct

import canopen
import pytest

from firmware_model.brake import BrakeState
from firmware_model.cia402 import State
from firmware_model.drive import JointStatus
from firmware_model.node import ServoNode
from firmware_model.segments import (
    InertiaControl,
    InertiaSegment,
    LocationSegment,
    encode_inertia_table,
    encode_location_table,
)
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink
from tests.conftest import NODE_ID, make_rig

CPU = 1e6  # counts per rad (EDS default)


quintic = LocationSegment.rest_to_rest


def test_brake_release_delay_holds_set_points_back():
    rig = make_rig(gravity=5.0)
    rig.master.sdo[0x6060].raw = 8
    rig.master.sdo[0x607A].raw = int(0.05 * CPU)
    for w in (0x06, 0x07, 0x0F):
        rig.cw(w)
    assert rig.drive.brake.state == BrakeState.RELEASING
    for _ in range(3):
        rig.link.sync()
        rig.run(0.01)
    # 30 ms into the 40 ms release delay: holding where it was, not following
    assert abs(rig.joint.q) < 1e-3 and rig.master.sdo[0x6041].raw & 0x1000 == 0
    assert rig.master.sdo[0x60FE][1].raw & 1 == 0  # brake output released (bit 0 = set brake)
    for _ in range(100):
        rig.link.sync()
        rig.run(0.01)
    assert rig.drive.brake.state == BrakeState.RELEASED
    assert rig.joint.q == pytest.approx(0.05, abs=2e-3)
    assert rig.master.sdo[0x6041].raw & 0x1000  # drive follows the command value


def test_disable_operation_holds_torque_until_the_brake_has_closed():
    rig = make_rig(gravity=8.0, position=0.8)
    rig.enable(mode=8)
    rig.master.sdo[0x607A].raw = int(0.8 * CPU)
    rig.link.sync()
    rig.run(0.3)
    rig.cw(0x07)  # disable operation (0x605C = 1: slow down, then disable)
    seen_engaging_with_torque = False
    for _ in range(200):
        rig.run(ticks=1)
        if rig.drive.brake.state == BrakeState.ENGAGING:
            assert rig.drive.sm.state == State.OPERATION_ENABLED
            seen_engaging_with_torque |= abs(rig.drive.torque) > 1.0
        if rig.drive.sm.state == State.SWITCHED_ON:
            break
    rig.run(ticks=1)  # the transition completed at the end of that tick; power off now
    assert seen_engaging_with_torque
    assert rig.drive.sm.state == State.SWITCHED_ON and rig.drive.torque == 0.0
    assert rig.drive.brake.is_closed and rig.master.sdo[0x2600][3].raw == 0
    q = rig.joint.q
    rig.run(1.0)
    assert rig.joint.q == pytest.approx(q, abs=1e-6)  # the brake holds the load


def test_unpowered_joint_with_open_brake_falls():
    joint = RigidJoint(gravity_torque=8.0, position=0.8, brake_holding_torque=50.0)
    joint.set_brake(False)
    for _ in range(500):
        joint.step(0.001)
    assert joint.q < 0.5  # swings down under gravity
    joint = RigidJoint(gravity_torque=8.0, position=0.8)
    for _ in range(500):
        joint.step(0.001)
    assert joint.q == 0.8


def _pp_move(rig, target: float) -> None:
    rig.master.sdo[0x607A].raw = int(target * CPU)
    rig.cw(0x1F)
    rig.cw(0x0F)


def test_profile_position_move_reaches_target():
    rig = make_rig(gravity=3.0)
    rig.enable(mode=1)
    _pp_move(rig, 1.0)
    sw = rig.master.sdo[0x6041].raw
    assert sw & 0x0400 == 0
    rig.run(2.5)
    assert rig.joint.q == pytest.approx(1.0, abs=2e-3)
    assert rig.master.sdo[0x6041].raw & 0x0400  # target reached
    assert rig.master.sdo[0x6064].raw == pytest.approx(1.0 * CPU, abs=2000)


@pytest.mark.parametrize(("code", "final"), [(2, State.SWITCH_ON_DISABLED),
                                             (6, State.QUICK_STOP_ACTIVE),
                                             (1, State.SWITCH_ON_DISABLED)])
def test_quick_stop_while_moving(code, final):
    rig = make_rig()
    rig.master.sdo[0x605A].raw = code
    rig.enable(mode=1)
    _pp_move(rig, 2.0)
    rig.run(0.6)
    v0 = rig.joint.qd
    assert v0 == pytest.approx(1.0, abs=0.01)  # cruising at 0x6081 = 1 rad/s
    demand = rig.master.sdo[0x6062].raw / CPU  # where the stop ramp starts (the set point)
    rig.cw(0x02)
    assert rig.drive.sm.state == State.QUICK_STOP_ACTIVE
    assert rig.master.sdo[0x6041].raw & 0x0020 == 0  # bit 5 low: quick stop active
    rig.run(1.5)
    assert abs(rig.joint.qd) < 1e-3
    assert rig.drive.sm.state == final
    # The ramp starts from the demand (1 rad/s at the set point) and decelerates at 0x6085
    # (codes 2, 6: 8 rad/s^2) or 0x6084 (code 1: 2 rad/s^2), so the demand comes to rest
    # v^2/2a further on, to within one tick of travel (1 mrad at 1 rad/s); the servo holds it
    # there, or the brake closes on it while the servo holds (the joint still settling by
    # about 1 mrad). 3 mrad covers both; a ramp of the wrong kind misses by 0.19 rad.
    stop_distance = 1.0 / (2 * (8.0 if code in (2, 6) else 2.0))
    assert rig.joint.q == pytest.approx(demand + stop_distance, abs=0.003)
    if final == State.QUICK_STOP_ACTIVE:
        assert rig.drive.brake.is_open  # codes 5..8: stay and hold
        rig.cw(0x0F)
        assert rig.drive.sm.state == State.OPERATION_ENABLED  # transition 16
    else:
        assert rig.drive.brake.is_closed


def test_halt_stops_and_stays_enabled_then_resumes():
    rig = make_rig()
    rig.enable(mode=1)
    _pp_move(rig, 1.5)
    rig.run(0.5)
    rig.cw(0x10F)
    rig.run(1.0)
    assert abs(rig.joint.qd) < 1e-3 and rig.joint.q < 1.4
    assert rig.drive.sm.state == State.OPERATION_ENABLED
    assert rig.master.sdo[0x6041].raw & 0x0400  # halt: target reached = stood still
    rig.cw(0x0F)
    rig.run(2.0)
    assert rig.joint.q == pytest.approx(1.5, abs=2e-3)


def test_mode_display_follows_only_once_the_switch_is_done(rig):
    rig.master.sdo[0x6060].raw = 8
    assert rig.master.sdo[0x6061].raw == 0
    rig.run(ticks=1)
    assert rig.master.sdo[0x6061].raw == 8


def test_following_error_raises_emcy_and_fault():
    rig = make_rig(gravity=40.0, position=1.2)  # more load than the torque limit can carry
    rig.master.sdo[0x6072].raw = 1000  # 10 N m
    rig.master.sdo[0x6065].raw = 50_000  # 0.05 rad
    rig.master.sdo[0x6066].raw = 20
    m = len(rig.link.frames)
    rig.enable(mode=8)
    for _ in range(50):
        rig.master.sdo[0x607A].raw = int(1.2 * CPU)
        rig.link.sync()
        rig.run(0.01)
        if rig.drive.sm.state == State.FAULT_REACTION_ACTIVE:
            break
    rig.run(3.0)  # the fault reaction cannot stop an overloaded joint: its stop timeout ends it
    emcy = [d for _, c, d in rig.link.frames[m:] if c == 0x80 + NODE_ID]
    assert emcy and struct.unpack_from("<H", emcy[0])[0] == 0x8611
    assert rig.drive.sm.state == State.FAULT
    assert rig.drive.brake.is_closed


def test_software_position_limit_clamps_and_flags():
    rig = make_rig()
    rig.master.sdo[0x607D][2].raw = int(0.3 * CPU)
    rig.enable(mode=1)
    _pp_move(rig, 0.6)
    rig.run(1.5)
    assert rig.joint.q == pytest.approx(0.3, abs=2e-3)
    assert rig.master.sdo[0x6041].raw & 0x0800  # internal limit active


def test_swing_time_warning_track_keeps_the_joint_off_its_limit():
    rig = make_rig()
    rig.master.sdo[0x2500][3].raw = 0.4
    rig.master.sdo[0x2500][4].raw = 0.5
    rig.enable(mode=8)
    for k in range(100):
        rig.master.sdo[0x607A].raw = int(min(k * 0.02, 3.0) * CPU)
        rig.link.sync()
        rig.run(0.01)
    assert 0.45 < rig.joint.q < 0.5
    assert rig.master.sdo[0x6041].raw & 0x0800


def test_csp_tracks_a_streamed_trajectory_with_torque_offset():
    rig = make_rig(gravity=6.0, position=0.5)
    rig.enable(mode=8)
    worst = 0.0
    for k in range(200):
        t = k * 0.01
        target = 0.5 + 0.3 * math.sin(2 * math.pi * 0.5 * t)
        rig.master.sdo[0x607A].raw = int(target * CPU)
        rig.master.sdo[0x60B2].raw = int(6.0 * math.sin(target) / 10.0 * 1000)  # per mille
        rig.link.sync()
        rig.run(0.01)
        if k > 20:
            worst = max(worst, abs(rig.joint.q - target))
    assert worst < 0.02


# ---- segment tables ------------------------------------------------------------------------
def _download(master, location, inertia=()):
    master.sdo[0x2100].raw = encode_location_table(location)
    if inertia:
        master.sdo[0x2200].raw = encode_inertia_table(inertia)


def test_segment_table_move_ends_at_target_terminated_with_brake_closed():
    rig = make_rig(gravity=5.0)
    table = [quintic(0.0, 0.4, 400, then_tag=1), quintic(0.4, 0.9, 500, then_tag=2),
             quintic(0.9, 0.7, 300, then_tag=3)]
    inertia = [InertiaSegment(0.0, 0.5, 5 * (math.sin(0.9) - 0), 0.0, 900, InertiaControl.DRIVE),
               InertiaSegment(0.0, 0.5, 5 * math.sin(0.7) - 5 * math.sin(0.9), 5 * math.sin(0.9),
                              300, InertiaControl.DRIVE)]
    _download(rig.master, table, inertia)
    assert rig.master.sdo[0x2101].raw == 3 and rig.master.sdo[0x2201].raw == 2
    assert rig.master.sdo[0x2100].raw == encode_location_table(table)  # segmented upload
    rig.enable(mode=-1)
    rig.master.sdo[0x2300].raw = 1  # start: armed until the next SYNC
    rig.run(0.05)
    assert rig.master.sdo[0x2310].raw == 0
    rig.link.sync()
    assert rig.master.sdo[0x2310].raw == JointStatus.STARTED | JointStatus.RUNNING
    tags = set()
    for _ in range(200):
        rig.run(0.01)
        tags.add(rig.master.sdo[0x2312].raw)
        if rig.master.sdo[0x2310].raw & JointStatus.TERMINATED:
            break
    status = rig.master.sdo[0x2310].raw
    assert status == JointStatus.STARTED | JointStatus.TERMINATED
    assert tags >= {1, 2, 3}
    rig.run(0.1)
    assert rig.master.sdo[0x60FE][1].raw & 1 == 1  # brake applied
    assert rig.master.sdo[0x2600][3].raw == BrakeState.ENGAGED
    assert rig.joint.q == pytest.approx(0.7, abs=2e-3)
    assert rig.master.sdo[0x2313].raw == pytest.approx(0.7, abs=2e-3)  # resting point
    assert rig.master.sdo[0x6041].raw & 0x0400  # target reached
    assert rig.drive.torque == 0.0  # the brake carries the load


def test_tables_are_refused_whole_and_the_old_table_stays():
    rig = make_rig()
    good = [quintic(0.0, 0.4, 400)]
    _download(rig.master, good)
    old = rig.master.sdo[0x2100].raw
    bad_tables = {
        0x06070010: encode_location_table(good) + b"\0" * 5,
        0x06070012: encode_location_table([quintic(0, 1, 10)] * 65),
        0x06090030: struct.pack("<6fIHH", 0, 0, 0, math.nan, 0, 0, 100, 0, 0),
        0x06090032: struct.pack("<6fIHH", 0, 0, 0, 0, 0, 0, 0, 0, 0),
    }
    for code, data in bad_tables.items():
        with pytest.raises(canopen.SdoAbortedError) as err:
            rig.master.sdo[0x2100].raw = data
        assert err.value.code == code
        assert rig.master.sdo[0x2100].raw == old
    rig.enable(mode=-1)
    rig.master.sdo[0x2300].raw = 1
    rig.link.sync()
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo[0x2100].raw = encode_location_table([quintic(0, -1, 100)])
    assert err.value.code == 0x08000022  # written while running
    assert rig.master.sdo[0x2100].raw == old


def test_quick_stop_during_a_segment_move_sets_stopped():
    rig = make_rig()
    _download(rig.master, [quintic(0.0, 1.0, 1000)])
    rig.enable(mode=-1)
    rig.master.sdo[0x2300].raw = 1
    rig.link.sync()
    rig.run(0.3)
    rig.cw(0x02)
    rig.run(1.0)
    status = rig.master.sdo[0x2310].raw
    assert status & JointStatus.STOPPED and not status & (JointStatus.RUNNING
                                                          | JointStatus.TERMINATED)


def test_all_joints_of_a_device_start_on_the_same_sync():
    joints = [RigidJoint(), RigidJoint()]
    nodes = [ServoNode(3, joints[0]), ServoNode(4, joints[1])]
    link = VirtualLink(nodes, lambda dt: [j.step(dt) for j in joints])
    masters = [link.add_master(n.id) for n in nodes]
    link.power_on()
    link.run(ticks=1)
    for m in masters:
        m.sdo[0x2100].raw = encode_location_table([quintic(0.0, 0.5, 300)])
        m.sdo[0x6060].raw = -1
        for w in (0x06, 0x07, 0x0F):
            m.sdo[0x6040].raw = w
            link.run(ticks=1)
    link.run(0.1)
    masters[0].sdo[0x2300].raw = 1
    link.run(0.037)  # the second joint is started later, between the same two SYNCs
    masters[1].sdo[0x2300].raw = 1
    assert all(n.drive.segments.follower is None for n in nodes)
    link.sync()
    assert all(n.drive.segments.joint_status & JointStatus.RUNNING for n in nodes)
    link.run(0.2)
    f0, f1 = (n.drive.segments.follower for n in nodes[:2])
    assert f0.loc_elapsed_us == f1.loc_elapsed_us


def test_enable_operation_clears_internal_set_points():
    rig = make_rig()
    rig.enable(mode=1)
    _pp_move(rig, 1.5)
    rig.run(0.4)
    rig.cw(0x07)  # disable operation mid-move
    rig.run(1.0)
    assert rig.drive.sm.state == State.SWITCHED_ON
    q = rig.joint.q
    rig.cw(0x0F)  # transition 4: the old set point must not be resumed
    rig.run(1.0)
    assert rig.joint.q == pytest.approx(q, abs=2e-3)


def test_segment_progress_in_tpdo3():
    rig = make_rig()
    _download(rig.master, [quintic(0.0, 0.3, 200, then_tag=11),
                           quintic(0.3, 0.5, 200, then_tag=12)])
    rig.master.sdo[0x1802][1].raw = 0x380 + NODE_ID  # enable TPDO3 (bit 31 cleared)
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.enable(mode=-1)
    rig.master.sdo[0x2300].raw = 1
    seen = []
    for _ in range(100):
        rig.link.sync()
        rig.run(0.01)
        status, seg, tag, _err = struct.unpack(
            "<BHHH", [d for _, c, d in rig.link.frames if c == 0x380 + NODE_ID][-1])
        seen.append((status, seg, tag))
    assert (JointStatus.STARTED | JointStatus.RUNNING, 1, 11) in seen
    assert seen[-1][0] == JointStatus.STARTED | JointStatus.TERMINATED and seen[-1][2] == 12


@pytest.mark.parametrize("code", [0, 1])
def test_shutdown_option_code(code):
    rig = make_rig()
    rig.master.sdo[0x605B].raw = code
    rig.enable(mode=1)
    _pp_move(rig, 2.0)
    rig.run(0.6)
    v0 = rig.joint.qd
    rig.cw(0x06)  # shutdown from Operation enabled: transition 8
    rig.run(ticks=5)
    if code == 0:  # disable drive function at once: no torque, the brake closes
        assert rig.drive.torque == 0.0
    else:  # slow down on the profile deceleration (2 rad/s^2) first, still enabled
        rig.run(0.2)
        assert rig.drive.sm.state == State.OPERATION_ENABLED and rig.drive.brake.is_open
        assert rig.joint.qd == pytest.approx(v0 - 2.0 * 0.205, abs=0.1)
    rig.run(1.5)
    assert rig.drive.sm.state == State.READY_TO_SWITCH_ON and rig.drive.brake.is_closed
    assert v0 > 0.5
