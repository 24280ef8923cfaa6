"""The node's power loss and its CAN controller's error states, driven directly (firmware_model/
node.py ``power_off`` and ``can_state_changed``): the brake closes and the torque goes at once;
EMCY 0x8120 / 0x8140 / the error reset with their error registers; no EMCY for a state that did
not change; the error reset held back while another error remains; bus-off per 0x6007 (the
mutation run's selection reached neither method: its tests run the whole rack)."""

from __future__ import annotations

import can
import pytest

from firmware_model.cia402 import State
from tests.conftest import NODE_ID, emcys, make_rig

ACTIVE, PASSIVE, BUS_OFF = can.BusState.ACTIVE, can.BusState.PASSIVE, can.BusState.ERROR


def test_power_loss_drops_the_torque_and_closes_the_brake_at_once_then_boots_again():
    rig = make_rig(gravity=5.0, pendulum=False)
    rig.enable(mode=8)
    assert rig.drive.brake.is_open and not rig.joint.brake_engaged
    assert rig.joint.tau != 0.0  # holding against gravity
    rig.node.power_off()
    assert rig.joint.tau == 0.0 and rig.joint.brake_engaged is True
    assert rig.node.powered is False
    k = len(rig.link.frames)
    rig.link.deliver(0x600 + NODE_ID, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    assert [c for _, c, _ in rig.link.frames[k:]] == [0x600 + NODE_ID, 0x000]  # dark: no
    #                                                    answer, no boot-up, only what came
    rig.node.power_on()
    assert [d for _, c, d in rig.link.frames[k:] if c == 0x700 + NODE_ID] == [b"\x00"]
    assert rig.drive.sm.state in (State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED)


def test_passive_then_active_gives_8120_then_the_error_reset(rig):
    rig.node.can_state_changed(PASSIVE)
    assert emcys(rig) == [(0x8120, 0x11)]  # generic + communication
    rig.node.can_state_changed(PASSIVE)  # no change: nothing
    assert emcys(rig) == [(0x8120, 0x11)]
    rig.node.can_state_changed(ACTIVE)
    assert emcys(rig) == [(0x8120, 0x11), (0x0000, 0x00)]
    assert rig.node.can_state is ACTIVE


def test_back_to_active_while_faulted_sends_no_error_reset(rig):
    rig.master.sdo[0x2700].raw = 0x4310  # a fault that persists
    rig.run(ticks=2)
    k = len(rig.link.frames)
    rig.node.can_state_changed(PASSIVE)
    rig.node.can_state_changed(ACTIVE)
    assert [code for code, _ in emcys(rig, k)] == [0x8120]


def test_a_first_active_report_changes_nothing(rig):
    k = len(rig.link.frames)
    rig.node.can_state_changed(ACTIVE)
    assert emcys(rig, k) == []


@pytest.mark.parametrize(("option", "state"), [(0, State.OPERATION_ENABLED),
                                               (1, State.FAULT),
                                               (2, State.SWITCH_ON_DISABLED),
                                               (3, State.SWITCH_ON_DISABLED)])
def test_bus_off_acts_per_0x6007_and_recovery_sends_8140(option, state):
    rig = make_rig()
    rig.master.sdo[0x6007].raw = option
    rig.enable(mode=8)
    k = len(rig.link.frames)
    rig.node.can_state_changed(BUS_OFF)
    rig.run(0.5)
    assert rig.drive.sm.state == state
    assert rig.drive.brake.is_closed is (state != State.OPERATION_ENABLED)
    if option == 1:
        assert rig.drive.error_code == 0x8140 and rig.drive.fault_codes == [0x8140]
    rig.node.can_state_changed(ACTIVE)  # recovered (ISO 11898: counters 0, error active)
    if option == 1:  # the fault's own EMCY (lost on a real bus-off) and the recovery's; no
        #              error reset: the fault remains
        assert emcys(rig, k) == [(0x8140, 0x11), (0x8140, 0x11)]
    else:  # recovered, and no other error: the error reset follows
        assert emcys(rig, k) == [(0x8140, 0x11), (0x0000, 0x00)]


def test_a_second_bus_off_while_faulted_raises_no_second_fault():
    rig = make_rig()
    rig.master.sdo[0x6007].raw = 1
    rig.enable(mode=8)
    rig.node.can_state_changed(BUS_OFF)
    rig.run(0.1)
    rig.node.can_state_changed(ACTIVE)
    rig.node.can_state_changed(BUS_OFF)
    rig.run(0.1)
    assert rig.drive.fault_codes == [0x8140]
