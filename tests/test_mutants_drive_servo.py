"""What the drive commands per inertia-segment control word, the following-error monitor and
the profile-position handshake, at the drive (firmware_model/drive.py ``_mode_demand``,
``_check_following_error``, ``write_controlword``). With the servo's gains at zero the torque
is exactly the feed-forward, so each control word's law shows on its own: FREE none, FORCE
G(t) open loop, NODRIVE the servo alone, DRIVE J(t) a + G(t) (a mutation run found these and
the monitor's timing unchecked)."""

from __future__ import annotations

import pytest

from firmware_model.cia402 import State
from firmware_model.drive import SEG_START, SEG_STOP
from firmware_model.segments import InertiaControl, InertiaSegment, LocationSegment
from firmware_model.servo import ServoGains
from tests.conftest import SlippingJoint, make_rig

MOVE = LocationSegment.rest_to_rest(0.0, 0.02, 100)


def segment_move(control: InertiaControl):
    rig = make_rig()
    rig.enable(mode=-1)
    d = rig.drive
    d.servo.gains = ServoGains(kp=0.0, kd=0.0, ki=0.0)
    d.segments.load_location_table((MOVE,))
    d.segments.load_inertia_table((InertiaSegment(0.2, 0.3, 4.0, 1.5, 100, control),))
    d.segment_control(SEG_START)
    rig.link.sync()
    return rig, d


@pytest.mark.parametrize("control", list(InertiaControl))
def test_each_inertia_control_word_commands_its_own_torque(control):
    rig, d = segment_move(control)
    for _ in range(60):
        rig.run(ticks=1)
        f = d.segments.follower
        s = f.sample()
        want = {InertiaControl.FREE: 0.0,
                InertiaControl.FORCE: s.gravity,
                InertiaControl.NODRIVE: 0.0,
                InertiaControl.DRIVE: s.inertia * s.acceleration + s.gravity}[control]
        assert d.torque == pytest.approx(want, abs=1e-9), (control, f.loc_elapsed_us)
    assert rig.master.sdo[0x2314].raw == int(control)
    assert d.brake.is_open  # FREE too: free means no torque, not the brake


def test_the_servo_runs_in_drive_and_nodrive_and_not_in_free_or_force():
    for control, servo_on in ((InertiaControl.DRIVE, True), (InertiaControl.NODRIVE, True),
                              (InertiaControl.FREE, False), (InertiaControl.FORCE, False)):
        rig, d = segment_move(control)
        d.servo.gains = ServoGains(kp=0.0, kd=100.0, ki=0.0)  # damping only: shows the servo
        rig.joint.qd = 0.5  # moving: a running servo damps it
        rig.run(ticks=1)
        s = d.segments.follower.sample()
        ff = {InertiaControl.DRIVE: s.inertia * s.acceleration + s.gravity,
              InertiaControl.FORCE: s.gravity}.get(control, 0.0)
        assert (abs(d.torque - ff) > 1.0) is servo_on, control


def slipping_segment_rig():
    """A segment move on a joint that never comes to standstill."""
    rig = make_rig(port=SlippingJoint())
    rig.master.sdo[0x6065].raw = 2**31 - 1
    rig.master.sdo[0x2611].raw = 300  # ms
    rig.enable(mode=-1)
    d = rig.drive
    d.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 1.0, 2000),))
    d.segment_control(SEG_START)
    rig.link.sync()
    rig.run(0.05)
    return rig.link, d


def test_a_segment_stop_that_never_reaches_standstill_parks_at_the_stop_timeout():
    link, d = slipping_segment_rig()
    d.segment_control(SEG_STOP)
    link.run(0.25)
    assert d.segments.stopping and not d.parked
    link.run(0.1)
    assert not d.segments.stopping and d.segments.follower is None and d.parked


def test_following_error_flag_at_once_fault_after_0x6066():
    rig = make_rig()
    rig.master.sdo[0x6065].raw = 100  # counts
    rig.master.sdo[0x6066].raw = 20  # ms
    rig.enable(mode=8)
    d = rig.drive
    window = d.params.following_error_window
    d.servo.gains = ServoGains(kp=0.0, kd=0.0, ki=0.0)  # nothing pulls the joint along
    rig.master.sdo[0x607A].raw = round(10 * window * d.params.counts_per_unit)
    rig.link.sync()
    n = 0
    while abs(d.following_error) <= window:
        rig.run(ticks=1)
        n += 1
    assert d.statusword & 0x2000 and d.sm.state == State.OPERATION_ENABLED
    rig.run(0.015)
    assert d.sm.state == State.OPERATION_ENABLED  # not yet 20 ms
    rig.run(0.01)
    assert d.faulted and d.fault_codes == [0x8611]


def test_the_flag_clears_when_the_error_comes_back_inside_the_window():
    rig = make_rig()
    rig.master.sdo[0x6066].raw = 1000
    rig.enable(mode=8)
    d = rig.drive
    d.servo.gains = ServoGains(kp=0.0, kd=0.0, ki=0.0)
    big = round(2 * d.params.following_error_window * d.params.counts_per_unit)
    rig.master.sdo[0x607A].raw = big
    rig.link.sync()
    rig.run(0.012)
    assert d.statusword & 0x2000
    rig.master.sdo[0x607A].raw = 0
    rig.link.sync()
    rig.run(0.012)
    assert d.statusword & 0x2000 == 0


def test_set_point_acknowledge_follows_bit_4_and_only_a_rising_edge_takes_a_set_point():
    rig = make_rig()
    rig.enable(mode=1)
    d = rig.drive
    cpu = d.params.counts_per_unit
    rig.master.sdo[0x607A].raw = round(0.2 * cpu)
    rig.cw(0x1F)
    assert d.statusword & 0x1000
    rig.master.sdo[0x607A].raw = round(0.6 * cpu)
    rig.cw(0x1F)  # bit 4 still set: no edge, no new set point, still acknowledged
    assert d.statusword & 0x1000
    rig.cw(0x0F)
    assert d.statusword & 0x1000 == 0
    rig.run(3.0)
    assert d.demand.position == pytest.approx(0.2, abs=1e-6)


def test_an_unsupported_mode_is_refused_by_the_drive_naming_it():
    rig = make_rig()
    with pytest.raises(ValueError, match=r"^mode of operation 5 is not supported$"):
        rig.drive.request_mode(5)
