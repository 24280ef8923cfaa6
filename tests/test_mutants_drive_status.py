"""The drive's set-point limits, statusword and target-reached rules, directly (firmware_model/
drive.py ``_limit``, ``statusword``, ``_update_target_reached``, ``_after_transitions``): the
software limits clamp and zero the velocity; a warning track deflects the set point by the
seed's rule and scales the velocity by the deflection's slope; each statusword bit in each mode;
target reached after the position window time; what enable and fault reset clear."""

from __future__ import annotations

import math

import pytest

from firmware_model import PLAIN_PROFILE
from firmware_model.cia402 import State
from firmware_model.drive import DriveParams
from hal_hil.swing_time import WarningTracks
from tests.conftest import make_rig


@pytest.fixture
def drive():
    return make_rig().drive


def test_software_limits_clamp_the_set_point_and_stop_its_velocity(drive):
    drive.params = DriveParams(sw_min=-1.0, sw_max=2.0, tracks=None)
    drive.internal_limit = False
    assert drive._limit(2.5, 0.7) == (2.0, 0.0) and drive.internal_limit
    drive.internal_limit = False
    assert drive._limit(-1.5, -0.7) == (-1.0, 0.0) and drive.internal_limit
    drive.internal_limit = False
    assert drive._limit(2.0, 0.7) == (2.0, 0.7) and not drive.internal_limit  # at it: inside
    assert drive._limit(-1.0, 0.7) == (-1.0, 0.7) and not drive.internal_limit


def test_a_warning_track_deflects_the_set_point_and_scales_its_velocity(drive):
    tr = WarningTracks(-3.0, -2.8, 2.8, 3.0)
    drive.params = DriveParams(tracks=tr)
    drive.internal_limit = False
    s, v = drive._limit(2.9, 1.0)
    d = 0.2
    assert s == pytest.approx(2.8 + d / (1 + d / 0.1)) and s == tr.clamp(2.9)
    assert v == pytest.approx(d * d / (d + 0.1) ** 2)  # the slope of the deflection there
    assert drive.internal_limit
    drive.internal_limit = False
    s, v = drive._limit(-2.95, -1.0)
    assert s == pytest.approx(-2.8 - d / (1 + d / 0.15)) and s == tr.clamp(-2.95)
    assert v == pytest.approx(-(d * d) / (d + 0.15) ** 2) and drive.internal_limit
    drive.internal_limit = False
    assert drive._limit(2.8, 1.0) == (2.8, 1.0) and not drive.internal_limit  # on W2: inside
    assert drive._limit(-2.8, 1.0) == (-2.8, 1.0) and not drive.internal_limit


def test_statusword_bits_per_mode():
    rig = make_rig()
    d = rig.drive
    rig.enable(mode=1)
    sw = d.statusword
    assert sw & 0x6F == 0x27 and sw & 0x4000  # Operation enabled; brake open (full profile)
    assert not sw & 0x0200  # NMT pre-operational: not remote
    rig.link.deliver(0x000, bytes([0x01, 3]))
    assert d.statusword & 0x0200
    d.modes[1].setpoint_ack, d.following_error_flag = True, True
    assert d.statusword & 0x3000 == 0x3000  # PP: set-point acknowledge, following error
    rig.master.sdo[0x6060].raw = 8
    rig.run(ticks=1)
    d.following_error_flag = True
    sw = d.statusword
    assert sw & 0x1000 and sw & 0x2000  # CSP: following the command; following error
    rig.cw(0x010F)  # halt: no longer following the command
    assert d.statusword & 0x1000 == 0
    rig.cw(0x000F)
    rig.master.sdo[0x6060].raw = -1
    rig.run(ticks=1)
    d.following_error_flag = False
    assert d.statusword & 0x3000 == 0  # segment mode, nothing running
    rig.master.sdo[0x6060].raw = 0
    rig.run(ticks=1)
    d.following_error_flag = True
    assert d.statusword & 0x3000 == 0  # no mode: bits 12 and 13 undefined, left 0


def test_the_plain_profile_has_no_brake_bit_and_no_csp_target_reached():
    rig = make_rig(profile=PLAIN_PROFILE)
    rig.enable(mode=8)
    for _ in range(30):
        rig.link.sync()
        rig.run(0.01)
    d = rig.drive
    assert d.brake.is_open and d.statusword & 0x4000 == 0
    assert d.statusword & 0x0400 == 0  # CiA 402 leaves bit 10 to the profile modes


def test_pp_target_reached_after_the_window_time_and_not_while_moving():
    rig = make_rig()
    rig.master.sdo[0x6068].raw = 20  # position window time, ms
    rig.enable(mode=1)
    d = rig.drive
    cpu = d.params.counts_per_unit
    rig.master.sdo[0x607A].raw = round(0.1 * cpu)
    rig.cw(0x1F)
    rig.cw(0x0F)
    seen_moving = False
    while d.modes[1].target is not None:
        rig.run(ticks=1)
        seen_moving |= abs(d.demand.velocity) > 0
        assert d.statusword & 0x0400 == 0  # moving: not reached
    assert seen_moving
    n = 0
    while not d.statusword & 0x0400:
        rig.run(ticks=1)
        n += 1
    assert 20 <= n <= 60  # at rest in the window for 20 ms
    assert abs(d.position - 0.1) <= d.params.position_window


def test_csp_target_reached_once_the_interpolation_is_done_and_the_joint_is_there():
    rig = make_rig()
    rig.master.sdo[0x6068].raw = 0
    rig.enable(mode=8)
    d = rig.drive
    cpu = d.params.counts_per_unit
    rig.master.sdo[0x607A].raw = round(0.01 * cpu)
    rig.link.sync()
    rig.run(ticks=5)  # interpolating: not reached
    assert d.statusword & 0x0400 == 0
    rig.run(0.3)
    assert d.statusword & 0x0400


def test_enable_starts_from_where_the_joint_is_and_fault_reset_clears_the_fault_record():
    rig = make_rig()
    rig.enable(mode=1)
    d = rig.drive
    rig.master.sdo[0x607A].raw = round(0.5 * d.params.counts_per_unit)
    rig.cw(0x1F)
    rig.run(0.2)
    rig.cw(0x07)  # disable operation (5): PP set points stay until the next enable
    rig.run(0.5)
    rig.joint.q += 0.05  # the joint was moved by hand meanwhile
    rig.cw(0x0F)  # enable operation (4): demand from the actual position, no old set point
    assert d.demand.position == pytest.approx(d.position, abs=1e-9)
    assert d.modes[1].target is None and d.modes[1].setpoint_ack is False
    rig.master.sdo[0x2700].raw = 0x4310
    rig.run(0.5)  # the fault reaction (quick stop ramp, brake) runs to Fault
    assert d.sm.state == State.FAULT
    assert d.fault_codes == [0x4310] and d.error_code == 0x4310
    rig.master.sdo[0x2700].raw = 0
    rig.cw(0x00)
    rig.cw(0x80)  # fault reset (15)
    assert d.sm.state == State.SWITCH_ON_DISABLED
    assert d.fault_codes == [] and d.error_code == 0 and rig.master.sdo[0x603F].raw == 0
    assert not math.isnan(d.position)
