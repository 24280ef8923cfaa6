"""The drive at its edges (firmware_model/drive.py, node.py): a following error exactly at
0x6065 is inside the window and faults exactly 0x6066 ms after it began; a segment stop ends on
the tick 0x2611 runs out, or at once when |v| equals 0x2610; a fresh node's live objects read
their start values; a stored 0x607A is the target after a reset node (a mutation run found
each unchecked; the last was a defect: the drive's target restarted at 0)."""

from __future__ import annotations

import pytest

from firmware_model import FULL_PROFILE, ServoNode
from firmware_model.cia402 import State
from firmware_model.drive import EMCY_FOLLOWING_ERROR, SEG_START, SEG_STOP, JointStatus
from firmware_model.segments import LocationSegment
from sim_bridge.rigid_joint import RigidJoint
from tests.conftest import NODE_ID, SlippingJoint, eds_with_defaults, make_rig, sent, ticks_until
from tests.test_mutants_pdo import TPDO1, operational, remap


def test_a_following_error_of_exactly_the_window_is_no_following_error():
    rig = make_rig()  # at rest on a rigid joint with no load: the error is exactly 0
    rig.master.sdo[0x6065].raw = 0  # window 0: any error beyond 0 counts
    rig.master.sdo[0x6066].raw = 0
    rig.enable()
    rig.run(0.3)
    d = rig.drive
    assert d.following_error == 0.0
    assert d.sm.state == State.OPERATION_ENABLED and not d.statusword & 0x2000


@pytest.mark.parametrize("timeout_ms", [5, 12])
def test_a_following_error_faults_exactly_0x6066_after_it_began(timeout_ms):
    rig = make_rig(port=SlippingJoint())  # slips away from the held position at once
    rig.master.sdo[0x6065].raw = 0
    rig.master.sdo[0x6066].raw = timeout_ms
    for word in (0x06, 0x07, 0x0F):
        rig.cw(word)
    d = rig.drive
    began = ticks_until(rig, lambda: d.following_error_flag)
    assert began >= 1
    faulted = ticks_until(rig, lambda: d.faulted)
    assert faulted == timeout_ms
    assert d.error_code == EMCY_FOLLOWING_ERROR


def segment_move(port=None, table=None, objects=None):
    """A segment move started (its follower running), with ``objects`` written before the
    enable."""
    rig = make_rig(port=port)
    rig.master.sdo[0x6065].raw = 2**31 - 1
    rig.write(objects or {})
    rig.enable(mode=-1)
    d = rig.drive
    d.segments.load_location_table(table or (LocationSegment.rest_to_rest(0.0, 0.5, 1000),))
    d.segment_control(SEG_START)
    rig.link.sync()
    ticks_until(rig, lambda: d.segments.follower is not None)
    return rig, d


@pytest.mark.parametrize("timeout_ms", [15, 40])
def test_a_segment_stop_that_never_stands_still_parks_on_the_tick_its_timeout_runs_out(
        timeout_ms):
    rig, d = segment_move(port=SlippingJoint())
    rig.master.sdo[0x2611].raw = timeout_ms
    rig.run(0.1)
    d.segment_control(SEG_STOP)  # the stop begins now (its ramp on the next tick)
    assert ticks_until(rig, lambda: d.parked) == timeout_ms
    assert d.segments.joint_status & JointStatus.STOPPED


def test_a_segment_stop_at_exactly_the_standstill_window_parks_at_once():
    # a move of no length on a rigid joint with no load: it never leaves the spot
    rig, d = segment_move(table=(LocationSegment.rest_to_rest(0.0, 0.0, 1000),))
    rig.master.sdo[0x2610].raw = 0
    rig.master.sdo[0x2611].raw = 2000
    rig.run(0.1)
    assert d.velocity == 0.0
    d.segment_control(SEG_STOP)
    assert ticks_until(rig, lambda: d.parked) <= 2


def test_a_fresh_node_reads_the_start_values_of_its_live_objects(rig):
    assert rig.master.sdo[0x2314].raw == 0  # inertia control word: no segment yet
    assert rig.master.sdo[0x2310].raw == 0
    assert rig.master.sdo[0x2312].raw == 0
    # and a TPDO carries them the same (its packing reads the drive, not the dictionary)
    remap(rig, 0x1800, 0x1A00, [0x23140010, 0x23100008, 0x23120010])
    operational(rig)
    k = len(rig.link.frames)
    rig.link.sync()
    assert sent(rig, TPDO1, k) == [bytes(5)]


def test_a_stored_target_position_is_the_target_after_a_reset_node():
    target = 200_000  # counts: 0.2 of a unit
    rig = make_rig(stored={(0x607A, 0): target})
    master = rig.master
    rig.link.deliver(0x000, bytes([0x81, NODE_ID]))  # reset node: stored values come back
    rig.run(ticks=2)
    assert master.sdo[0x607A].raw == target
    rig.enable(mode=1)
    rig.cw(0x1F)  # new set point, 0x607A not written since the reset
    rig.run(1.5)
    assert rig.drive.position == pytest.approx(0.2, abs=1e-3)


def test_a_default_the_drive_refuses_at_boot_is_logged_with_its_reason(tmp_path, caplog):
    from dataclasses import replace

    eds = eds_with_defaults(tmp_path / "emcy_on_an_sdo_id.eds", {"1014": "$NODEID+0x580"})
    caplog.set_level("WARNING", logger="firmware_model.object_store")
    node = ServoNode(NODE_ID, RigidJoint(), profile=replace(FULL_PROFILE, eds=eds))
    node.power_on()
    assert node.emcy.cob_id == 0x80 + NODE_ID  # the refused default did not take
    assert [r.getMessage() for r in caplog.records] == [
        "restoring 0x1014:00 refused: Code 0x06090030, Value range of parameter exceeded"]
