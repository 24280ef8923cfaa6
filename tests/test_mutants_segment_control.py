"""Segment-table mode driven at the drive (firmware_model/drive.py): 0x2300's refusals, each with
its message and without side effects; stop, clear and start and what each leaves; a whole move
from start to termination with its THEN tags, park and resting point; a stop mid-move; a fault
mid-move (a mutation run found segment_control's checks and the move's bookkeeping reached by
no test that could tell right from wrong)."""

from __future__ import annotations

import pytest

from firmware_model.cia402 import State
from firmware_model.drive import SEG_CLEAR, SEG_START, SEG_STOP, DriveRefusalError, JointStatus
from firmware_model.segments import InertiaSegment, LocationSegment
from tests.conftest import make_rig

MOVE = (LocationSegment.rest_to_rest(0.0, 0.05, 60, then_tag=3),
        LocationSegment.rest_to_rest(0.05, 0.1, 40, then_tag=8))


@pytest.fixture
def seg():
    rig = make_rig()
    rig.enable(mode=-1)
    assert rig.drive.sm.state == State.OPERATION_ENABLED and rig.drive.brake.is_open
    rig.drive.segments.load_location_table(MOVE)
    rig.drive.segments.load_inertia_table((InertiaSegment(0.0, 0.1, 0.0, 0.0, 100),))
    return rig


def refused(fn, kind, message: str) -> None:
    with pytest.raises(kind) as e:
        fn()
    assert str(e.value) == message


def test_undefined_and_contradictory_words_are_refused_and_change_nothing(seg):
    d = seg.drive
    refused(lambda: d.segment_control(0x0008), ValueError,
            "segment control 0x0008 has undefined bits")
    refused(lambda: d.segment_control(0x8001), ValueError,
            "segment control 0x8001 has undefined bits")
    for word in (SEG_START | SEG_STOP, SEG_START | SEG_CLEAR):
        refused(lambda w=word: d.segment_control(w), ValueError,
                "segment control: start cannot be combined with stop or clear")
    assert d.segments.location_table == MOVE
    assert not d.segments.armed and d.segments.follower is None


def test_stop_and_clear_while_idle_are_fine(seg):
    d = seg.drive
    d.segment_control(SEG_STOP)  # nothing running: nothing to stop
    d.segment_control(0)
    assert d.segments.joint_status == JointStatus(0) and d.segments.location_table == MOVE
    d.segment_control(SEG_STOP | SEG_CLEAR)
    assert d.segments.location_table == () and d.segments.inertia_table == ()
    d.segments.load_location_table(MOVE)
    d.segment_control(SEG_CLEAR)
    assert d.segments.location_table == () and d.segments.inertia_table == ()


def test_start_needs_operation_enabled_the_mode_and_a_table():
    rig = make_rig()
    d = rig.drive
    rig.master.sdo[0x6060].raw = -1
    for word in (0x06, 0x07):  # Switched on: no transition pending, not enabled
        rig.cw(word)
    d.segments.load_location_table(MOVE)
    refused(lambda: d.segment_control(SEG_START), DriveRefusalError,
            "segment start needs Operation enabled")
    rig.cw(0x0F)
    rig.run(0.1)
    rig.master.sdo[0x6060].raw = 8
    rig.run(ticks=1)
    refused(lambda: d.segment_control(SEG_START), DriveRefusalError,
            "segment start needs the segment-table mode (-1)")
    rig.master.sdo[0x6060].raw = -1
    rig.run(ticks=1)
    d.segment_control(SEG_CLEAR)
    refused(lambda: d.segment_control(SEG_START), DriveRefusalError, "no location table loaded")
    assert not d.segments.armed


def test_while_armed_or_running_tables_stay_and_a_second_start_is_refused(seg):
    d = seg.drive
    d.segment_control(SEG_START)
    assert d.segments.armed and d.segments.follower is None  # armed: starts on the next SYNC
    for _ in range(2):  # armed, then running
        refused(lambda: d.segment_control(SEG_START), DriveRefusalError,
                "a segment move is already running")
        refused(lambda: d.segment_control(SEG_CLEAR), DriveRefusalError,
                "cannot clear tables while a segment move is running")
        refused(lambda: d.segments.load_location_table(MOVE[:1]), DriveRefusalError,
                "cannot replace a table while a segment move is running")
        refused(lambda: d.segments.load_inertia_table(()), DriveRefusalError,
                "cannot replace a table while a segment move is running")
        d.segment_control(0)  # no bits: nothing happens
        assert d.segments.location_table == MOVE
        seg.link.sync()
        seg.run(ticks=1)
    assert d.segments.follower is not None and not d.segments.armed
    assert d.segments.joint_status == JointStatus.STARTED | JointStatus.RUNNING


def test_a_whole_move_runs_to_termination_with_its_then_tags_and_parks(seg):
    d = seg.drive
    d.segments.then_tag = 99  # what a previous move left
    d.segment_control(SEG_START)
    seg.link.sync()
    assert d.segments.then_tag == 0 and d.demand.position == pytest.approx(d.position)
    tags = []
    for _ in range(100):
        seg.run(ticks=1)
        if d.segments.then_tag and (not tags or tags[-1] != d.segments.then_tag):
            tags.append(d.segments.then_tag)
    assert tags == [3, 8]
    assert d.segments.joint_status & JointStatus.RUNNING == 0
    seg.run(1.0)  # settle, then park
    assert d.segments.joint_status == JointStatus.STARTED | JointStatus.TERMINATED
    assert d.segments.follower is None and d.parked and d.brake.is_closed
    assert d.segments.resting_point == pytest.approx(0.1, abs=2e-3)
    assert d.segments.resting_point == pytest.approx(d.position, abs=1e-4)  # where it parked
    assert d.statusword & 0x0400  # target reached = terminated
    d.segment_control(SEG_START)  # a new move releases the brake and starts afresh
    assert not d.parked and d.segments.joint_status == JointStatus(0)


def test_a_stop_mid_move_ramps_down_and_parks_stopped(seg):
    d = seg.drive
    d.segment_control(SEG_START)
    seg.link.sync()
    seg.run(0.03)
    at_stop, v_stop = d.demand.position, d.velocity  # (the ramp starts from the demand)
    d.segment_control(SEG_STOP)
    assert not d.segments.armed and d.segments.stopping
    assert d.segments.joint_status == JointStatus.STARTED | JointStatus.STOPPED
    seg.run(1.0)
    assert d.segments.follower is None and not d.segments.stopping
    assert d.parked and d.brake.is_closed
    decel = d.params.quick_stop_deceleration  # it ramps from where it was, at 0x6085
    assert d.segments.resting_point == pytest.approx(at_stop + v_stop ** 2 / (2 * decel), abs=2e-3)
    assert d.sm.state == State.OPERATION_ENABLED


def test_a_fault_mid_move_ends_it_in_error(seg):
    d = seg.drive
    d.segment_control(SEG_START)
    seg.link.sync()
    seg.run(0.02)
    d.raise_fault(0x5441)
    assert d.segments.joint_status == JointStatus.STARTED | JointStatus.ERROR
    assert d.segments.follower is None and not d.segments.stopping
    assert d.fault_codes == [0x5441] and d.error_code == 0x5441
    d.raise_fault(0x4310)  # a further fault while faulted: recorded, no transition
    assert d.fault_codes == [0x5441, 0x4310] and d.error_code == 0x4310
    seg.run(0.5)
    assert d.sm.state == State.FAULT and d.brake.is_closed


def test_an_armed_move_that_never_started_ends_with_a_fault_too(seg):
    d = seg.drive
    d.segment_control(SEG_START)
    d.raise_fault(0x5441)
    assert not d.segments.armed
    assert d.segments.joint_status == JointStatus.ERROR


def test_a_refused_0x2300_write_is_the_sdo_abort_and_its_reason_is_logged(seg, caplog):
    caplog.set_level("INFO", logger="firmware_model.node")
    seg.drive.segment_control(SEG_START)
    assert seg.abort_code(0x2300, None, SEG_START) == 0x08000022
    assert seg.abort_code(0x2300, None, 0x0008) == 0x06090030
    assert [r.getMessage() for r in caplog.records] == [
        "node 3: 0x2300 refused (abort 0x08000022): a segment move is already running",
        "node 3: 0x2300 refused (abort 0x06090030): segment control 0x0008 has undefined bits"]


def test_an_armed_move_waits_out_a_halt_before_it_starts(seg):
    d = seg.drive
    d.segment_control(SEG_START)
    seg.cw(0x010F)  # halt (bit 8)
    seg.link.sync()
    seg.run(ticks=2)
    assert d.segments.armed and d.segments.follower is None  # halted: not started
    seg.cw(0x000F)
    seg.link.sync()
    seg.run(ticks=1)
    assert d.segments.follower is not None and not d.segments.armed
