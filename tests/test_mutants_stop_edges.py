"""Stops at their edges (firmware_model/drive.py): a stop ends on the tick 0x2611 runs out and
not one later; |v| <= 0x2610 is standstill including equality; a parked joint holds its resting
point; a quick stop drops a segment move at once; profile position times its position window
afresh after a segment move. The PDO engine: a dummy RPDO entry writes nothing, and an inhibit
time counts from a TPDO's last synchronous transmission (a mutation run found each unchecked).
"""

from __future__ import annotations

import struct

import canopen
import pytest

from firmware_model.cia402 import State
from firmware_model.drive import SEG_START, SEG_STOP, JointStatus
from firmware_model.segments import LocationSegment
from tests.conftest import SlippingJoint, make_rig, sent, ticks_until
from tests.test_mutants_pdo import RPDO1, TPDO1, operational, remap


@pytest.mark.parametrize("timeout_ms", [20, 50])
def test_a_stop_that_never_stands_still_ends_on_the_tick_its_timeout_runs_out(timeout_ms):
    rig = make_rig(port=SlippingJoint())
    rig.master.sdo[0x6065].raw = 2**31 - 1  # no following-error fault
    rig.master.sdo[0x2611].raw = timeout_ms
    rig.enable()
    d = rig.drive
    rig.master.sdo[0x6040].raw = 0x02  # quick stop (0x605A = 2): ramp, then standstill/time-out
    began = ticks_until(rig, lambda: d.sm.state == State.QUICK_STOP_ACTIVE)
    assert began == 1
    # the ramp starts on the tick that entered Quick stop active; 0x2611 ms (1 ms ticks) later
    # the stop is over and the brake phase of transition 12 begins, on that very tick
    ended = ticks_until(rig, lambda: d.sm.pending is not None)
    assert ended == timeout_ms
    rig.run(ticks=1)
    assert d.brake.engaged_command  # the brake output follows on the next tick


def test_a_joint_exactly_at_the_standstill_velocity_window_is_standing_still():
    rig = make_rig()  # a rigid joint with no load: enabled at rest, it stays exactly at rest
    rig.master.sdo[0x2610].raw = 0  # standstill: |v| <= 0 counts/s
    rig.master.sdo[0x2611].raw = 2000  # a stop timed out would take 2 s
    rig.enable()
    d = rig.drive
    assert d.velocity == 0.0
    rig.master.sdo[0x6040].raw = 0x02
    engage_ms = rig.master.sdo[0x2600][2].raw
    rig.run(engage_ms / 1000 + 0.02)  # ramp over at once, then the brake's engage delay
    assert d.sm.state == State.SWITCH_ON_DISABLED


def moving_segment_rig(port=None):
    rig = make_rig(port=port)
    rig.master.sdo[0x6065].raw = 2**31 - 1
    rig.enable(mode=-1)
    rig.drive.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.5, 1000),))
    rig.drive.segment_control(SEG_START)
    rig.link.sync()
    rig.run(0.3)
    assert rig.drive.segments.joint_status & JointStatus.RUNNING
    return rig, rig.drive


def test_a_parked_joint_holds_its_resting_point_while_the_brake_closes():
    rig, d = moving_segment_rig(port=SlippingJoint())  # still moving when the stop times out
    rig.master.sdo[0x2611].raw = 30
    d.segment_control(SEG_STOP)
    ticks_until(rig, lambda: d.parked)
    resting = rig.master.sdo[0x2313].raw
    assert resting == pytest.approx(d.segments.resting_point)
    for _ in range(5):  # the joint slips on; the servo's demand stays where it was parked
        rig.run(ticks=1)
        assert d.demand.position == d.segments.resting_point
    assert d.position > d.segments.resting_point


def test_a_quick_stop_drops_the_segment_move_at_once():
    rig, d = moving_segment_rig()
    assert rig.master.sdo[0x2311].raw == 0  # one segment: index 0 ...
    assert d.segments.follower is not None  # ... of a running move
    rig.cw(0x02)  # quick stop (transition 11)
    assert d.sm.state == State.QUICK_STOP_ACTIVE
    # the state machine's ramp takes over
    assert d.segments.follower is None and not d.segments.stopping
    assert rig.master.sdo[0x2310].raw == JointStatus.STARTED | JointStatus.STOPPED


def test_a_shutdown_mid_segment_move_drops_the_move_at_once():
    rig, d = moving_segment_rig()
    rig.cw(0x06)  # shutdown: transition 8 begins (pending), still Operation enabled
    assert d.sm.state == State.OPERATION_ENABLED and d.sm.pending is not None
    assert d.segments.follower is None and not d.segments.stopping


def test_profile_position_after_a_segment_move_times_its_position_window_afresh():
    rig, d = moving_segment_rig()
    rig.master.sdo[0x6068].raw = 50  # position window time (ms)
    rig.run(2.0)
    assert d.segments.joint_status & JointStatus.TERMINATED  # settled and parked long ago
    rig.master.sdo[0x6060].raw = 1
    rig.run(ticks=1)
    assert not rig.master.sdo[0x6041].raw & 0x0400  # in the window for 1 ms, not 50
    rig.run(0.2)  # brake released again, holding in the window
    assert rig.master.sdo[0x6041].raw & 0x0400


def test_a_dummy_rpdo_entry_writes_nothing_to_its_data_type_object(rig):
    def dummy_read():
        try:
            return rig.master.sdo.upload(0x0005, 0)
        except canopen.SdoAbortedError as exc:
            return exc.code

    before = dummy_read()
    remap(rig, 0x1400, 0x1600, [0x00050008, 0x60400010], trans_type=255)
    operational(rig)
    rig.link.deliver(RPDO1, struct.pack("<BH", 0xAA, 0x0006))
    rig.run(ticks=1)
    assert rig.master.sdo[0x6040].raw == 0x0006
    assert dummy_read() == before


def test_an_inhibit_time_counts_from_the_last_synchronous_transmission(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=0)  # acyclic synchronous
    operational(rig)
    rig.master.sdo[0x6040].raw = 0x06  # a change: TPDO1 goes at the next SYNC
    rig.run(ticks=1)
    k = len(rig.link.frames)
    rig.link.sync()
    assert len(sent(rig, TPDO1, k)) == 1
    synced_us = rig.node.now_us
    # the same PDO (same COB-ID) made event-driven with a 100 ms inhibit time
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=255, inhibit=1000)
    k = len(rig.link.frames)
    rig.master.sdo[0x6040].raw = 0x07  # a change soon after the synchronous transmission
    assert rig.node.now_us - synced_us < 50_000
    rig.run(0.1 - (rig.node.now_us - synced_us) / 1e6 - 0.002)
    assert sent(rig, TPDO1, k) == []  # still inside the inhibit time since that one
    rig.run(0.004)
    assert len(sent(rig, TPDO1, k)) == 1
