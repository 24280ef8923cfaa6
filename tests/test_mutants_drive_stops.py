"""How the drive stops and holds, at the drive (firmware_model/drive.py ``_follow_stop_ramp``
and ``_mode_demand``): the brake phase holds still and ends with the brake's delay, a hard
quick stop ends as soon as the joint stands still, and each mode's own feed-forward is exactly
zero where it has none (with the servo's gains at zero the torque is the feed-forward alone)
(a mutation run found each unchecked)."""

from __future__ import annotations

import pytest

from firmware_model.cia402 import State
from firmware_model.drive import SEG_START, SEG_STOP
from firmware_model.segments import LocationSegment
from firmware_model.servo import ServoGains
from tests.conftest import make_rig


def test_the_brake_phase_of_a_shutdown_holds_still_and_lasts_the_brakes_delay():
    rig = make_rig(gravity=3.0, pendulum=False)
    rig.master.sdo[0x605B].raw = 1  # shutdown with the slow-down ramp, then the brake phase
    rig.enable(mode=8)
    rig.run(0.5)  # settled on the load after the brake opened
    d = rig.drive
    at = d.position
    rig.master.sdo[0x6040].raw = 0x06
    n = 0
    while d.sm.state != State.READY_TO_SWITCH_ON and n < 3000:
        rig.run(ticks=1)
        n += 1
        assert d.demand.velocity == 0.0  # at rest: nothing to ramp, the brake phase holds
    engage_ms = rig.master.sdo[0x2600][2].raw
    assert n <= engage_ms + 5  # the brake's delay, not the 2 s stop time-out
    assert d.position == pytest.approx(at, abs=2e-4) and d.brake.is_closed


def test_a_hard_quick_stop_ends_when_the_joint_stands_still():
    rig = make_rig()
    rig.master.sdo[0x605A].raw = 3  # current limit
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(2.0)
    rig.cw(0x1F)
    rig.run(1.0)
    d = rig.drive
    assert abs(d.velocity) > 0.5
    rig.master.sdo[0x6040].raw = 0x02  # quick stop
    rig.run(0.4)
    assert d.sm.state == State.SWITCH_ON_DISABLED  # long before the 2 s time-out


@pytest.fixture
def zero_gains():
    def make(mode: int):
        rig = make_rig()
        rig.enable(mode=mode)
        rig.drive.servo.gains = ServoGains(kp=0.0, kd=0.0, ki=0.0)
        return rig, rig.drive
    return make


def test_profile_position_has_no_feed_forward(zero_gains):
    rig, d = zero_gains(1)
    rig.master.sdo[0x607A].raw = rig.counts(1.0)
    rig.cw(0x1F)
    for _ in range(20):
        rig.run(ticks=1)
        assert d.torque == 0.0


def test_no_mode_holds_with_the_servo_and_no_feed_forward(zero_gains):
    rig, d = zero_gains(0)
    rig.run(ticks=5)
    assert d.torque == 0.0
    d.servo.gains = ServoGains(kp=0.0, kd=20.0, ki=0.0)
    rig.joint.qd = 0.5
    rig.run(ticks=1)
    assert d.torque == pytest.approx(-20.0 * d.velocity, rel=1e-6)  # the servo damps it
    assert d.torque < -5.0


def test_a_segment_stop_ramp_has_no_feed_forward():
    rig = make_rig()
    rig.enable(mode=-1)
    d = rig.drive
    d.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.5, 1000),))
    d.segment_control(SEG_START)
    rig.link.sync()
    rig.run(0.3)  # moving
    d.segment_control(SEG_STOP)
    d.servo.gains = ServoGains(kp=0.0, kd=0.0, ki=0.0)
    for _ in range(20):
        rig.run(ticks=1)
        assert d.segments.stopping and d.torque == 0.0


def test_csp_holds_a_load_when_every_tick_takes_the_general_path():
    """A master that rewrites the controlword every tick keeps the drive off its steady-state
    shortcut: the general path must servo just the same."""
    rig = make_rig(gravity=3.0, pendulum=False)
    rig.enable(mode=8)
    d = rig.drive
    for _ in range(3):
        rig.link.sync()
        rig.run(0.01)
    at = d.position
    for _ in range(300):
        d.write_controlword(0x0F)
        rig.run(ticks=1)
    assert d.position == pytest.approx(at, abs=2e-3)
    assert d.torque == pytest.approx(-3.0, rel=0.2) or d.torque == pytest.approx(3.0, rel=0.2)
