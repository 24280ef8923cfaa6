"""The CiA 402 power state machine's less-trodden paths, pinned: the automatic transition 12 per
0x605A, transition 16 for codes 5-8, pending transitions replaced or kept, a fault from a
powered state, local commands, and what the machine reports meanwhile. Written against the
survivors of a mutation run over firmware_model/cia402.py (bench/mutation.py)."""

from __future__ import annotations

import pytest

from firmware_model.cia402 import (
    Command,
    OptionCodes,
    PendingTransition,
    PowerStateMachine,
    State,
    StopRamp,
)


def enabled(**options: int) -> PowerStateMachine:
    sm = PowerStateMachine(OptionCodes(**options))
    assert sm.last_transition == 0 and sm.transitions == [0] and sm.quick_stop_done is False
    sm.update(stopped=True, brake_closed=True)  # transition 1
    for cw in (0x06, 0x07, 0x0F):
        sm.controlword(cw)
    assert sm.state is State.OPERATION_ENABLED and sm.last_transition == 4
    assert sm.transitions == [0, 1, 2, 3, 4]
    return sm


def test_quick_stop_done_is_false_on_entry_and_true_at_standstill():
    sm = enabled(quick_stop=6)
    sm.controlword(0x02)
    assert sm.state is State.QUICK_STOP_ACTIVE and sm.last_transition == 11
    assert sm.quick_stop_done is False
    sm.update(stopped=False, brake_closed=False)
    assert sm.quick_stop_done is False and sm.stop_ramp is StopRamp.QUICK_STOP
    sm.update(stopped=True, brake_closed=False)
    assert sm.quick_stop_done is True and sm.pending is None  # 6: stays in Quick stop active
    sm.controlword(0x0F)  # transition 16
    assert sm.state is State.OPERATION_ENABLED and sm.last_transition == 16
    sm.controlword(0x02)  # and in again: not done yet
    assert sm.quick_stop_done is False


@pytest.mark.parametrize(("code", "ramp"), [(0, StopRamp.NONE), (1, StopRamp.HOLD),
                                            (2, StopRamp.HOLD), (4, StopRamp.HOLD)])
def test_codes_0_to_4_leave_quick_stop_active_by_transition_12(code, ramp):
    sm = enabled(quick_stop=code)
    sm.controlword(0x02)
    sm.update(stopped=True, brake_closed=False)
    assert sm.pending == PendingTransition(12, State.SWITCH_ON_DISABLED, ramp, True)
    assert sm.stop_ramp is (StopRamp.NONE if code == 0 else StopRamp.HOLD)
    assert sm.drive_function_enabled is (code != 0)  # code 0: the motor coasts
    sm.update(stopped=True, brake_closed=True)
    assert sm.state is State.SWITCH_ON_DISABLED and sm.last_transition == 12


def test_code_0_does_not_wait_for_standstill():
    sm = enabled(quick_stop=0)
    sm.controlword(0x02)
    sm.update(stopped=False, brake_closed=False)
    assert sm.pending is not None and sm.pending.ramp is StopRamp.NONE and sm.pending.braking
    sm2 = enabled(quick_stop=2)
    sm2.controlword(0x02)
    sm2.update(stopped=False, brake_closed=False)
    assert sm2.pending is None  # 2: ramps first


@pytest.mark.parametrize("code", [5, 6, 7, 8])
def test_codes_5_to_8_allow_transition_16(code):
    sm = enabled(quick_stop=code)
    sm.controlword(0x02)
    sm.update(stopped=True, brake_closed=False)
    sm.controlword(0x0F)
    assert sm.state is State.OPERATION_ENABLED and sm.transitions[-2:] == [11, 16]


def test_code_4_does_not_allow_transition_16():
    sm = enabled(quick_stop=4)
    sm.controlword(0x02)
    sm.controlword(0x0F)
    assert sm.state is State.QUICK_STOP_ACTIVE


def test_disable_voltage_in_quick_stop_active_holds_while_the_brake_closes():
    sm = enabled(quick_stop=6)
    sm.controlword(0x02)
    sm.controlword(0x00)
    assert sm.pending == PendingTransition(12, State.SWITCH_ON_DISABLED, StopRamp.HOLD, True)


def test_a_closing_brake_is_not_interrupted_but_a_ramping_one_is():
    sm = enabled(disable_operation=1)
    sm.controlword(0x07)  # disable operation: transition 5 with the slow-down ramp
    assert sm.pending == PendingTransition(5, State.SWITCHED_ON, StopRamp.SLOW_DOWN, False)
    sm.controlword(0x0F)  # still ramping: enable operation cancels it
    assert sm.pending is None and sm.state is State.OPERATION_ENABLED
    sm.controlword(0x07)
    sm.update(stopped=True, brake_closed=False)  # standstill: the brake is closing
    assert sm.pending.braking
    sm.controlword(0x02)  # a quick stop now does not reopen anything
    assert sm.state is State.OPERATION_ENABLED and sm.pending.number == 5


def test_shutdown_and_disable_operation_replace_each_other_while_ramping():
    sm = enabled(shutdown=1, disable_operation=1)
    sm.controlword(0x06)  # shutdown: transition 8, slow-down ramp
    assert sm.pending.number == 8 and not sm.pending.braking
    sm.controlword(0x07)  # disable operation instead: transition 5
    assert sm.pending.number == 5
    sm.controlword(0x06)  # and back to shutdown
    assert sm.pending.number == 8
    sm.update(stopped=True, brake_closed=True)
    sm.update(stopped=True, brake_closed=True)
    assert sm.state is State.READY_TO_SWITCH_ON and sm.last_transition == 8


def test_a_fault_from_a_powered_state_keeps_voltage_enabled_until_the_reaction_ends():
    sm = enabled()
    sm.fault()
    assert sm.state is State.FAULT_REACTION_ACTIVE and sm.power_on is True
    assert sm.statusword_state_bits & 0x0010
    cold = PowerStateMachine()
    cold.update(stopped=True, brake_closed=True)  # Switch on disabled: no power
    cold.fault()
    assert cold.power_on is False and not cold.statusword_state_bits & 0x0010


def test_a_local_fault_reset_command_works_unless_the_cause_persists():
    sm = enabled()
    sm.fault()
    sm.update(stopped=True, brake_closed=True)
    assert sm.state is State.FAULT
    sm.command(Command.FAULT_RESET)  # (a local command: the controlword edge is untouched)
    assert sm.state is State.SWITCH_ON_DISABLED and sm.last_transition == 15
