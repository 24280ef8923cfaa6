"""The node's monitors at their edges (firmware_model/node.py): SYNC loss reported once, as a
fault when the power stage is on and as a warning otherwise; the master's heartbeat lost per
0x6007 with EMCY 0x8130 and its error register; the register cleared when the heartbeat comes
back unless a fault remains; the INTEGER16/32 clamps of the live objects (a mutation run found
each unchecked)."""

from __future__ import annotations

import math

import can
import pytest

from firmware_model.cia402 import State
from firmware_model.node_objects import _int16, _int32
from tests.conftest import emcys, make_rig

MASTER_HB = 0x700 + 0x7F  # the master's heartbeat, as the rig's 0x1016 is set below


def test_the_integer_clamps_of_live_objects():
    assert (_int16(math.nan), _int32(math.nan)) == (0, 0)
    assert (_int16(1e9), _int16(-1e9)) == (0x7FFF, -0x8000)
    assert (_int16(32767.4), _int16(-32768.4)) == (32767, -32768)
    assert (_int32(1e12), _int32(-1e12)) == (0x7FFFFFFF, -0x80000000)
    assert (_int16(2.5), _int16(-1.6), _int32(7.5)) == (2, -2, 8)  # round half to even


def synced(rig, enabled: bool) -> None:
    rig.master.sdo[0x1006].raw = 10_000  # 10 ms: monitoring on once a SYNC is seen
    if enabled:
        rig.enable(mode=8)
    for _ in range(3):
        rig.link.sync()
        rig.run(0.01)


def test_sync_lost_with_the_power_stage_on_is_one_fault():
    rig = make_rig()
    synced(rig, enabled=True)
    k = len(rig.link.frames)
    rig.run(0.2)  # no SYNC for 20 periods
    assert emcys(rig, k)[:1] == [(0xFF10, 0x81)]  # generic + manufacturer-specific
    assert [c for c, _ in emcys(rig, k)].count(0xFF10) == 1  # reported once
    assert rig.drive.sm.state == State.FAULT and rig.drive.fault_codes == [0xFF10]


def test_sync_lost_with_the_power_stage_off_is_one_warning():
    rig = make_rig()
    synced(rig, enabled=False)
    k = len(rig.link.frames)
    rig.run(0.2)
    got = emcys(rig, k)
    assert len(got) == 1 and got[0][0] == 0xFF10
    assert rig.drive.sm.state == State.SWITCH_ON_DISABLED and not rig.drive.fault_codes
    rig.link.sync()  # SYNC again, then lost again: reported again
    rig.run(0.2)
    assert [c for c, _ in emcys(rig, k)].count(0xFF10) == 2


def watched(option: int):
    rig = make_rig()
    rig.master.sdo[0x6007].raw = option
    rig.master.sdo[0x1016][1].raw = (0x7F << 16) | 100  # the master, 100 ms
    rig.enable(mode=8)
    rig.link.deliver(MASTER_HB, b"\x05")  # heard once: monitoring starts
    rig.run(0.05)
    return rig


def test_heartbeat_lost_with_option_1_is_fault_8130_with_the_communication_bit():
    rig = watched(1)
    k = len(rig.link.frames)
    rig.run(0.2)
    assert emcys(rig, k) == [(0x8130, 0x11)]
    assert rig.drive.sm.state == State.FAULT and rig.drive.error_code == 0x8130
    rig.link.deliver(MASTER_HB, b"\x05")  # back, but the fault remains: no error reset
    rig.run(0.01)
    assert emcys(rig, k) == [(0x8130, 0x11)]


@pytest.mark.parametrize(("option", "state"), [(0, State.OPERATION_ENABLED),
                                               (2, State.SWITCH_ON_DISABLED),
                                               (3, State.SWITCH_ON_DISABLED)])
def test_heartbeat_lost_with_other_options_is_emcy_8130_then_the_reaction(option, state):
    rig = watched(option)
    k = len(rig.link.frames)
    rig.run(0.5)
    assert emcys(rig, k) == [(0x8130, 0x11)]
    assert rig.drive.sm.state == state and not rig.drive.fault_codes
    rig.link.deliver(MASTER_HB, b"\x05")  # back, no fault: the error reset
    rig.run(0.01)
    assert emcys(rig, k) == [(0x8130, 0x11), (0x0000, 0x00)]


def test_heartbeat_lost_while_already_faulted_is_one_emcy_and_no_second_fault():
    rig = watched(1)
    rig.master.sdo[0x2700].raw = 0x4310
    rig.run(ticks=2)
    k = len(rig.link.frames)
    rig.run(0.2)
    assert emcys(rig, k) == [(0x8130, 0x11 | 0x08)]  # one EMCY (+ temperature, still set)
    assert rig.drive.fault_codes == [0x4310, 0x8130]  # recorded, no second transition
    assert rig.drive.sm.state == State.FAULT


def test_after_each_kind_of_error_reset_the_next_emcy_still_goes_out():
    """The error reset (0x0000) stamps the EMCY producer's inhibit clock like any EMCY: the
    next error after it must go out (heartbeat back, CAN error active again, fault reset)."""
    rig = watched(0)
    k = len(rig.link.frames)
    rig.run(0.2)  # lost
    rig.link.deliver(MASTER_HB, b"\x05")  # back: error reset
    rig.run(0.01)
    rig.run(0.2)  # lost again
    assert [c for c, _ in emcys(rig, k)] == [0x8130, 0x0000, 0x8130]
    rig = make_rig()
    k = len(rig.link.frames)
    for state in (can.BusState.PASSIVE, can.BusState.ACTIVE, can.BusState.PASSIVE):
        rig.node.can_state_changed(state)
    assert [c for c, _ in emcys(rig, k)] == [0x8120, 0x0000, 0x8120]
    rig = make_rig()
    rig.master.sdo[0x2700].raw = 0x4310
    rig.run(ticks=2)
    rig.master.sdo[0x2700].raw = 0
    k = len(rig.link.frames)
    rig.cw(0x00)
    rig.cw(0x80)  # fault reset: error reset
    rig.master.sdo[0x2700].raw = 0x4310
    rig.run(ticks=2)
    assert [c for c, _ in emcys(rig, k)] == [0x0000, 0x4310]
