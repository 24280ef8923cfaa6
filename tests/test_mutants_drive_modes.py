"""Mode switches and stop ramps at the drive (firmware_model/drive.py ``_switch_mode`` and
``_follow_stop_ramp``): a switch starts the new mode from where the joint is, at rest, with no
set point of the old mode left over; an armed segment move ends STOPPED; a parked joint is
released; halt with the current-limit ramp stops at once; a stop that cannot reach standstill
ends by 0x2611's time-out (a mutation run found each unchecked)."""

from __future__ import annotations

import pytest

from firmware_model.cia402 import State
from firmware_model.drive import SEG_START, JointStatus
from firmware_model.segments import LocationSegment
from tests.conftest import SlippingJoint, make_rig


def test_a_switch_mid_move_starts_the_new_mode_at_rest_where_the_joint_is():
    rig = make_rig()
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(1.0)
    rig.cw(0x1F)  # new set point
    rig.run(0.3)
    d = rig.drive
    assert d.velocity > 0.1 and d.statusword & 0x1000  # moving, set point acknowledged
    rig.master.sdo[0x6060].raw = 8
    rig.run(ticks=1)
    at_switch = d.position
    assert d.mode == 8
    assert d.demand.velocity == 0.0
    assert d.demand.position == pytest.approx(at_switch, abs=2e-3)
    rig.run(0.5)  # CSP with no SYNC yet: holds there
    assert d.position == pytest.approx(at_switch, abs=5e-3)
    rig.master.sdo[0x6060].raw = 1  # back to PP: the old target is gone, nothing acknowledged
    rig.run(0.5)
    assert d.statusword & 0x1000 == 0
    assert d.position == pytest.approx(at_switch, abs=5e-3)


def test_a_switch_back_to_csp_does_not_interpolate_toward_a_stale_target():
    rig = make_rig()
    rig.enable(mode=8)
    rig.master.sdo[0x1006].raw = 0
    for _ in range(3):
        rig.link.sync()
        rig.run(0.01)
    d = rig.drive
    rig.master.sdo[0x6060].raw = 1
    rig.run(ticks=1)
    rig.master.sdo[0x607A].raw = rig.counts(0.5)  # written in PP, without a new set point
    rig.master.sdo[0x6060].raw = 8
    rig.run(0.2)  # no SYNC: CSP has nothing latched, so it holds
    assert d.position == pytest.approx(0.0, abs=1e-3)
    rig.link.sync()
    rig.run(0.01)
    assert d.demand.position == pytest.approx(0.5, abs=1e-6)  # the next SYNC latches it


def armed(duration_ms: int):
    """A segment move armed (START written), in Operation enabled."""
    rig = make_rig()
    rig.enable(mode=-1)
    rig.drive.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.05, duration_ms),))
    rig.drive.segment_control(SEG_START)
    return rig, rig.drive


def test_a_switch_while_a_segment_move_is_armed_ends_it_stopped():
    rig, d = armed(100)
    rig.master.sdo[0x6060].raw = 8  # armed, not running: the node lets the mode change
    rig.run(ticks=1)
    assert not d.segments.armed and d.segments.follower is None
    assert d.segments.joint_status == JointStatus.STOPPED


def test_a_switch_after_a_move_parked_the_joint_releases_the_brake():
    rig, d = armed(50)
    rig.link.sync()
    rig.run(1.0)
    assert d.parked and d.brake.is_closed
    rig.master.sdo[0x6060].raw = 8
    rig.run(0.3)
    assert not d.parked and d.brake.is_open


def test_halt_with_the_current_limit_ramp_stops_the_demand_at_once():
    rig = make_rig()
    rig.master.sdo[0x605D].raw = 3
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(1.0)
    rig.cw(0x1F)
    rig.run(0.3)
    d = rig.drive
    rig.master.sdo[0x6040].raw = 0x11F  # halt
    at_halt = d.position
    rig.run(ticks=1)
    assert d.demand.velocity == 0.0
    assert d.demand.position == pytest.approx(at_halt, abs=1e-3)  # held from where it was
    rig.run(0.5)
    assert d.statusword & 0x0400  # halted: target reached = standing still
    assert d.position == pytest.approx(d.demand.position, abs=2e-3)
    assert d.velocity == pytest.approx(0.0, abs=d.params.standstill_velocity)


def test_a_stop_that_never_reaches_standstill_ends_by_the_stop_timeout():
    rig = make_rig(port=SlippingJoint())
    rig.master.sdo[0x6065].raw = 2**31 - 1  # no following-error fault: only the stop is timed
    rig.master.sdo[0x2611].raw = 300  # 0.3 s stop time-out (ms)
    rig.enable()
    d = rig.drive
    assert d.sm.state == State.OPERATION_ENABLED
    rig.master.sdo[0x6040].raw = 0x02  # quick stop: ramp, then wait for standstill or time-out
    rig.run(0.25)
    assert d.sm.state == State.QUICK_STOP_ACTIVE
    rig.run(0.1)
    assert d.sm.state == State.SWITCH_ON_DISABLED
