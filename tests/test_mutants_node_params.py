"""Every parameter object reaches the drive in its SI unit (firmware_model/node.py
``_sync_params``), and every live object reads the drive's state in the bus's units (``_bind``):
written through SDO with distinct values, read back from the drive's own fields (a mutation run
found most of these conversions checked by no test)."""

from __future__ import annotations

import math
import struct

import pytest

from firmware_model.drive import SEG_START
from firmware_model.segments import InertiaControl, InertiaSegment, LocationSegment
from tests.conftest import make_rig


def test_each_parameter_object_reaches_the_drive_in_si_units():
    rig = make_rig()
    sdo = rig.master.sdo
    sdo[0x2010][1].raw = 2000.0  # counts per unit (only while not enabled)
    sdo[0x6076].raw = 5000  # rated torque, mN m
    sdo[0x6072].raw = 1500  # max torque, per mille of rated
    sdo[0x6065].raw = 400
    sdo[0x6066].raw = 7
    sdo[0x6067].raw = 20
    sdo[0x6068].raw = 9
    sdo[0x6081].raw = 1000
    sdo[0x6083].raw = 3000
    sdo[0x6084].raw = 5000
    sdo[0x6085].raw = 7000
    sdo[0x607D][1].raw = -2000
    sdo[0x607D][2].raw = 4000
    sdo[0x2610].raw = 10
    sdo[0x2611].raw = 123
    sdo[0x605D].raw = 2
    sdo[0x60C2][1].raw = 5
    sdo[0x60C2][2].raw = -3
    for i, g in enumerate((111.0, 22.0, 333.0, 4.5), 1):
        sdo[0x2400][i].raw = g
    sdo[0x2600][1].raw = 11
    sdo[0x2600][2].raw = 22
    sdo[0x605A].raw = 5
    sdo[0x605B].raw = 0
    sdo[0x605C].raw = 0
    sdo[0x605E].raw = 1
    sdo[0x607A].raw = 3000  # a target in counts, converted with the new scale
    sdo[0x60B2].raw = 200  # torque offset, per mille of rated
    rig.run(ticks=1)
    d = rig.drive
    p = d.params
    assert (p.counts_per_unit, p.rated_torque, p.tau_max) == (2000.0, 5.0, 7.5)
    assert (p.following_error_window, p.following_error_timeout_us) == (0.2, 7000)
    assert (p.position_window, p.position_window_time_us) == (0.01, 9000)
    assert (p.profile_velocity, p.profile_acceleration) == (0.5, 1.5)
    assert (p.profile_deceleration, p.quick_stop_deceleration) == (2.5, 3.5)
    assert (p.sw_min, p.sw_max) == (-1.0, 2.0)
    assert (p.standstill_velocity, p.stop_timeout_us, p.halt_option) == (0.005, 123_000, 2)
    assert p.interpolation_period_us == 5000
    assert p.segment_capacity == sdo[0x2000].raw == 64  # (read-only: the firmware's)
    g = d.servo.gains
    assert (g.kp, g.kd, g.ki, g.integral_limit) == (111.0, 22.0, 333.0, 4.5)
    assert (d.brake.release_delay_us, d.brake.engage_delay_us) == (11_000, 22_000)
    o = d.sm.options
    assert (o.quick_stop, o.shutdown, o.disable_operation, o.fault_reaction) == (5, 0, 0, 1)
    assert d.target_position == 1.5
    assert d.torque_offset == pytest.approx(1.0)
    tr = p.tracks
    assert tr is not None and (tr.l1, tr.w1, tr.w2, tr.l2) == tuple(
        sdo[0x2500][i].raw for i in (1, 2, 3, 4))


def test_limits_off_and_an_unbounded_following_error_window():
    rig = make_rig()
    rig.master.sdo[0x607D][1].raw = 0
    rig.master.sdo[0x607D][2].raw = 0
    rig.master.sdo[0x6065].raw = 0xFFFFFFFF
    rig.run(ticks=1)
    p = rig.drive.params
    assert (p.sw_min, p.sw_max) == (-math.inf, math.inf)
    assert p.following_error_window == math.inf


def test_live_objects_read_the_drive_in_bus_units():
    rig = make_rig()
    sdo = rig.master.sdo
    cpu = rig.drive.params.counts_per_unit
    rig.enable(mode=-1)
    d = rig.drive
    loc = (LocationSegment.rest_to_rest(0.0, 0.02, 30, then_tag=5),
           LocationSegment.rest_to_rest(0.02, 0.05, 60, then_tag=6))
    ine = (InertiaSegment(0.0, 0.1, 0.0, 0.0, 20, InertiaControl.DRIVE),
           InertiaSegment(0.0, 0.1, 0.0, 0.0, 100, InertiaControl.NODRIVE))
    d.segments.load_location_table(loc)
    d.segments.load_inertia_table(ine)
    d.segment_control(SEG_START)
    rig.link.sync()
    rig.run(0.04)  # in location segment 1 and inertia segment 1
    assert sdo[0x6041].raw == d.statusword
    assert sdo[0x6061].raw == -1
    assert sdo[0x6062].raw == round(d.set_point * cpu)
    assert sdo[0x6064].raw == round(d.position * cpu) and sdo[0x6064].raw != 0
    assert sdo[0x606C].raw == round(d.velocity * cpu) and sdo[0x606C].raw != 0
    assert sdo[0x6077].raw == round(d.torque / d.params.rated_torque * 1000)
    assert sdo[0x60F4].raw == round(d.following_error * cpu)
    assert (sdo[0x2311].raw, sdo[0x2315].raw, sdo[0x2312].raw) == (1, 1, 5)
    assert sdo[0x2314].raw == int(InertiaControl.NODRIVE)
    assert sdo[0x2310].raw == int(d.segments.joint_status) == 0x03  # started, running
    assert sdo[0x2600][3].raw == int(d.brake.state)
    assert sdo[0x60FE][1].raw == 0  # brake output off: released
    assert (sdo[0x2101].raw, sdo[0x2201].raw) == (2, 2)
    assert sdo.upload(0x2100, 0) == b"".join(
        struct.pack("<6fIHH", *s.coefficients, s.duration_ms, s.then_tag, 0) for s in loc)
    assert len(sdo.upload(0x2200, 0)) == 48
    rig.run(1.0)  # terminated, parked
    assert sdo[0x2311].raw == 0 and sdo[0x2315].raw == 0  # no move: indices 0
    rest = d.segments.resting_point
    assert sdo[0x2313].raw == pytest.approx(rest) and rest > 0.04
    assert sdo[0x60FE][1].raw == 1  # brake applied


def test_the_error_objects_read_the_emcy_history_newest_first():
    rig = make_rig()
    sdo = rig.master.sdo
    for code in (0x4310, 0x2310, 0x3210):
        rig.node.emcy.emit(code, rig.node.now_us)
    assert sdo[0x1003][0].raw == 3
    assert [sdo[0x1003][i].raw & 0xFFFF for i in (1, 2, 3)] == [0x3210, 0x2310, 0x4310]
    assert sdo[0x1003][4].raw == 0  # beyond the history: 0
    assert sdo[0x1001].raw == rig.node.emcy.register == 0x0F  # generic, current, volt, temp
    rig.master.sdo[0x2700].raw = 0x5441
    rig.run(ticks=2)
    assert sdo[0x603F].raw == 0x5441


def test_communication_objects_act_at_once():
    rig = make_rig()
    sdo = rig.master.sdo
    sdo[0x1017].raw = 50  # heartbeat every 50 ms from now
    k = len(rig.link.frames)
    rig.run(0.2)
    beats = [t for t, c, _ in rig.link.frames[k:] if c == 0x703]
    assert len(beats) == 4 and beats[1] - beats[0] == 50_000
    sdo[0x1015].raw = 20  # EMCY inhibit 2 ms
    assert rig.node.emcy.inhibit_us == 2000
    sdo[0x1014].raw = 0x80000083  # EMCY off
    assert rig.node.emcy.enabled is False and rig.node.emcy.cob_id == 0x83
    sdo[0x1014].raw = 0x0000009F
    assert rig.node.emcy.enabled is True and rig.node.emcy.cob_id == 0x9F
    assert rig.abort_code(0x1014, None, 0x20000083) == 0x06090030  # 29-bit
    assert rig.abort_code(0x1014, None, 0x601) == 0x06090030  # restricted (SDO)
    sdo[0x1005].raw = 0x081
    assert rig.node.sync_cob_id == 0x081
    sdo[0x1005].raw = 0x080  # the default is allowed though in the EMCY range
    assert rig.abort_code(0x1005, None, 0x20000080) == 0x06090030
    assert rig.abort_code(0x1005, None, 0x701) == 0x06090030  # a heartbeat id
    sdo[0x1006].raw = 4000
    assert rig.node.sync_period_us == 4000 and rig.node._last_sync_us is None
    assert rig.abort_code(0x1003, 0, 1) == 0x06090030
    assert rig.abort_code(0x6060, None, 5) == 0x06090030
