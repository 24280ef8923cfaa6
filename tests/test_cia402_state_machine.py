"""CiA 402 power state machine: the transition table case by case, then fuzzed."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_model.cia402 import (
    BRAKE_RELEASED_STATES,
    TRANSITIONS,
    Command,
    OptionCodes,
    PowerStateMachine,
    State,
    StopRamp,
    decode_command,
    state_from_statusword,
)

S = State
PATH = {  # controlwords that bring a fresh machine to each state
    S.SWITCH_ON_DISABLED: [],
    S.READY_TO_SWITCH_ON: [0x06],
    S.SWITCHED_ON: [0x06, 0x07],
    S.OPERATION_ENABLED: [0x06, 0x07, 0x0F],
    S.QUICK_STOP_ACTIVE: [0x06, 0x07, 0x0F, 0x02],
}


def settle(sm: PowerStateMachine, n: int = 4) -> None:
    for _ in range(n):
        sm.update(stopped=True, brake_closed=True)


def machine_in(state: State, options: OptionCodes | None = None) -> PowerStateMachine:
    sm = PowerStateMachine(options)
    sm.update(stopped=True, brake_closed=True)  # automatic transition 1
    if state in (S.FAULT, S.FAULT_REACTION_ACTIVE):
        sm.fault()
        if state == S.FAULT:
            settle(sm, 1)
        return sm
    for cw in PATH[state]:
        sm.controlword(cw)
        if state != S.QUICK_STOP_ACTIVE:
            settle(sm, 1)
    assert sm.state == state
    return sm


# (start state, controlword, quick stop option, state at once, state once settled, transitions)
TABLE = [
    (S.SWITCH_ON_DISABLED, 0x06, 2, S.READY_TO_SWITCH_ON, S.READY_TO_SWITCH_ON, [2]),
    (S.SWITCH_ON_DISABLED, 0x07, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, []),
    (S.SWITCH_ON_DISABLED, 0x0F, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, []),
    (S.SWITCH_ON_DISABLED, 0x80, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, []),
    (S.READY_TO_SWITCH_ON, 0x07, 2, S.SWITCHED_ON, S.SWITCHED_ON, [3]),
    (S.READY_TO_SWITCH_ON, 0x0F, 2, S.OPERATION_ENABLED, S.OPERATION_ENABLED, [3, 4]),
    (S.READY_TO_SWITCH_ON, 0x00, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, [7]),
    (S.READY_TO_SWITCH_ON, 0x02, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, [7]),
    (S.READY_TO_SWITCH_ON, 0x06, 2, S.READY_TO_SWITCH_ON, S.READY_TO_SWITCH_ON, []),
    (S.SWITCHED_ON, 0x0F, 2, S.OPERATION_ENABLED, S.OPERATION_ENABLED, [4]),
    (S.SWITCHED_ON, 0x06, 2, S.READY_TO_SWITCH_ON, S.READY_TO_SWITCH_ON, [6]),
    (S.SWITCHED_ON, 0x00, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, [10]),
    (S.SWITCHED_ON, 0x02, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, [10]),
    (S.SWITCHED_ON, 0x07, 2, S.SWITCHED_ON, S.SWITCHED_ON, []),
    # leaving Operation enabled waits for standstill and the brake
    (S.OPERATION_ENABLED, 0x07, 2, S.OPERATION_ENABLED, S.SWITCHED_ON, [5]),
    (S.OPERATION_ENABLED, 0x06, 2, S.OPERATION_ENABLED, S.READY_TO_SWITCH_ON, [8]),
    (S.OPERATION_ENABLED, 0x00, 2, S.OPERATION_ENABLED, S.SWITCH_ON_DISABLED, [9]),
    (S.OPERATION_ENABLED, 0x02, 2, S.QUICK_STOP_ACTIVE, S.SWITCH_ON_DISABLED, [11, 12]),
    (S.OPERATION_ENABLED, 0x02, 6, S.QUICK_STOP_ACTIVE, S.QUICK_STOP_ACTIVE, [11]),
    (S.OPERATION_ENABLED, 0x0F, 2, S.OPERATION_ENABLED, S.OPERATION_ENABLED, []),
    (S.OPERATION_ENABLED, 0x8F, 2, S.OPERATION_ENABLED, S.OPERATION_ENABLED, []),
    (S.QUICK_STOP_ACTIVE, 0x0F, 6, S.OPERATION_ENABLED, S.OPERATION_ENABLED, [16]),
    (S.QUICK_STOP_ACTIVE, 0x0F, 2, S.QUICK_STOP_ACTIVE, S.SWITCH_ON_DISABLED, [12]),
    (S.QUICK_STOP_ACTIVE, 0x00, 6, S.QUICK_STOP_ACTIVE, S.SWITCH_ON_DISABLED, [12]),
    (S.QUICK_STOP_ACTIVE, 0x06, 6, S.QUICK_STOP_ACTIVE, S.QUICK_STOP_ACTIVE, []),
    (S.FAULT, 0x80, 2, S.SWITCH_ON_DISABLED, S.SWITCH_ON_DISABLED, [15]),
    (S.FAULT, 0x00, 2, S.FAULT, S.FAULT, []),
    (S.FAULT, 0x0F, 2, S.FAULT, S.FAULT, []),
    (S.FAULT, 0x06, 2, S.FAULT, S.FAULT, []),
    (S.FAULT_REACTION_ACTIVE, 0x80, 2, S.FAULT_REACTION_ACTIVE, S.FAULT, [14]),
    (S.FAULT_REACTION_ACTIVE, 0x0F, 2, S.FAULT_REACTION_ACTIVE, S.FAULT, [14]),
]


@pytest.mark.parametrize(("start", "cw", "qs", "at_once", "settled", "numbers"), TABLE,
                         ids=[f"{r[0].name}-0x{r[1]:02X}-qs{r[2]}" for r in TABLE])
def test_transition_table(start, cw, qs, at_once, settled, numbers):
    sm = machine_in(start, OptionCodes(quick_stop=qs))
    before = len(sm.transitions)
    sm.controlword(cw)
    assert sm.state == at_once
    settle(sm)
    assert sm.state == settled
    assert sm.transitions[before:] == numbers
    for n in numbers:
        frm, to = TRANSITIONS[n]
        assert n == 13 or to in (settled, at_once, S.QUICK_STOP_ACTIVE, S.SWITCHED_ON)
        assert frm != to


def test_boot_leaves_not_ready_to_switch_on_by_itself():
    sm = PowerStateMachine()
    assert sm.state == S.NOT_READY_TO_SWITCH_ON and sm.transitions == [0]
    sm.update(stopped=False, brake_closed=True)  # no controlword needed
    assert sm.state == S.SWITCH_ON_DISABLED and sm.transitions == [0, 1]


def test_fault_reset_acts_on_the_rising_edge_only():
    sm = machine_in(S.FAULT)
    sm.controlword(0x80)
    assert sm.state == S.SWITCH_ON_DISABLED
    sm.fault()
    settle(sm)
    assert sm.state == S.FAULT
    sm.controlword(0x80)  # bit 7 still set: no new edge
    assert sm.state == S.FAULT
    sm.controlword(0x00)
    sm.controlword(0x80)
    assert sm.state == S.SWITCH_ON_DISABLED


def test_fault_reset_refused_while_the_fault_persists():
    sm = machine_in(S.FAULT)
    sm.controlword(0x80, fault_persists=True)
    assert sm.state == S.FAULT


def test_leaving_operation_enabled_ramps_then_brakes():
    sm = machine_in(S.OPERATION_ENABLED, OptionCodes(disable_operation=1))
    sm.controlword(0x07)
    assert sm.stop_ramp is StopRamp.SLOW_DOWN and sm.brake_release_allowed
    sm.update(stopped=False, brake_closed=False)
    assert sm.state == S.OPERATION_ENABLED  # still decelerating
    sm.update(stopped=True, brake_closed=False)
    assert not sm.brake_release_allowed and sm.stop_ramp is StopRamp.HOLD  # holding, braking
    assert sm.state == S.OPERATION_ENABLED
    sm.update(stopped=True, brake_closed=True)
    assert sm.state == S.SWITCHED_ON and sm.power_on and not sm.drive_function_enabled


def test_quick_stop_codes():
    for code, ramp in [(1, StopRamp.SLOW_DOWN), (2, StopRamp.QUICK_STOP),
                       (3, StopRamp.CURRENT_LIMIT), (4, StopRamp.VOLTAGE_LIMIT),
                       (5, StopRamp.SLOW_DOWN), (6, StopRamp.QUICK_STOP),
                       (7, StopRamp.CURRENT_LIMIT), (8, StopRamp.VOLTAGE_LIMIT)]:
        sm = machine_in(S.OPERATION_ENABLED, OptionCodes(quick_stop=code))
        sm.controlword(0x02)
        assert sm.state == S.QUICK_STOP_ACTIVE and sm.stop_ramp is ramp
        settle(sm)
        assert sm.state == (S.SWITCH_ON_DISABLED if code <= 4 else S.QUICK_STOP_ACTIVE)
    sm = machine_in(S.OPERATION_ENABLED, OptionCodes(quick_stop=0))
    sm.controlword(0x02)
    assert not sm.drive_function_enabled  # code 0: drive function off at once
    settle(sm)
    assert sm.state == S.SWITCH_ON_DISABLED


def test_fault_reaction_uses_its_option_code():
    sm = machine_in(S.OPERATION_ENABLED, OptionCodes(fault_reaction=1))
    sm.fault()
    assert sm.state == S.FAULT_REACTION_ACTIVE and sm.stop_ramp is StopRamp.SLOW_DOWN
    sm.update(stopped=False, brake_closed=False)
    assert sm.state == S.FAULT_REACTION_ACTIVE
    settle(sm)
    assert sm.state == S.FAULT and sm.transitions[-2:] == [13, 14]


@pytest.mark.parametrize(("cw", "cmd"), [
    (0x0006, Command.SHUTDOWN), (0x0007, Command.SWITCH_ON), (0x000F, Command.ENABLE_OPERATION),
    (0x0000, Command.DISABLE_VOLTAGE), (0x0002, Command.QUICK_STOP),
    (0x000B, Command.QUICK_STOP), (0x000D, Command.DISABLE_VOLTAGE),
    (0x010F, Command.ENABLE_OPERATION), (0x007F, Command.ENABLE_OPERATION),
    (0x0080, Command.FAULT_RESET), (0x008F, Command.FAULT_RESET),
])
def test_decode_by_mask_most_specific_first(cw, cmd):
    assert decode_command(cw, 0) is cmd


def test_statusword_of_every_state_decodes_back():
    for state in S:
        if state == S.START:
            continue
        sm = PowerStateMachine()
        sm.state = state
        assert state_from_statusword(sm.statusword_state_bits) == state


# ---- the controlword table as data (the property test's oracle; not decode_command) ---------
# CiA 402 / IEC 61800-7-201 device control commands by controlword bits 7, 3, 2, 1, 0
# ("x": either). Disable operation is the Switch on pattern (in Operation enabled), Switch on +
# enable operation the Enable operation one (in Ready to switch on). Fault reset is the 0 -> 1
# edge of bit 7, whatever the other bits; every other command needs bit 7 = 0.
CW_BITS = (7, 3, 2, 1, 0)
CW_COMMANDS = {
    "shutdown": "0x110",
    "switch on": "00111",
    "enable operation": "01111",
    "disable voltage": "0xx0x",
    "quick stop": "0x01x",
}


def oracle_command(cw: int, previous: int) -> str | None:
    if cw & 0x80:
        return "fault reset" if not previous & 0x80 else None
    hits = [name for name, pattern in CW_COMMANDS.items()
            if all(c == "x" or int(c) == cw >> bit & 1 for c, bit in zip(pattern, CW_BITS,
                                                                          strict=True))]
    assert len(hits) == 1, (hex(cw), hits)  # with bit 7 clear the table is a partition
    return hits[0]


# Transitions a command takes at once (CiA 402 transition table; 3+4 chained as documented).
IMMEDIATE = {
    (S.SWITCH_ON_DISABLED, "shutdown"): [2],
    (S.READY_TO_SWITCH_ON, "switch on"): [3],
    (S.READY_TO_SWITCH_ON, "enable operation"): [3, 4],
    (S.READY_TO_SWITCH_ON, "disable voltage"): [7],
    (S.READY_TO_SWITCH_ON, "quick stop"): [7],
    (S.SWITCHED_ON, "enable operation"): [4],
    (S.SWITCHED_ON, "shutdown"): [6],
    (S.SWITCHED_ON, "disable voltage"): [10],
    (S.SWITCHED_ON, "quick stop"): [10],
    (S.OPERATION_ENABLED, "quick stop"): [11],
    (S.QUICK_STOP_ACTIVE, "enable operation"): [16],  # 0x605A 5..8 only
    (S.FAULT, "fault reset"): [15],
}
# Transitions out of Operation enabled that wait for standstill and a closed brake.
PENDING_FROM_OE = {"switch on": 5, "shutdown": 8, "disable voltage": 9}
NAMED = {"shutdown": Command.SHUTDOWN, "switch on": Command.SWITCH_ON,
         "enable operation": Command.ENABLE_OPERATION,
         "disable voltage": Command.DISABLE_VOLTAGE, "quick stop": Command.QUICK_STOP,
         "fault reset": Command.FAULT_RESET, None: Command.NONE}


def test_decode_command_is_the_cia402_table_for_every_controlword():
    for previous in (0x00, 0x80):
        for cw in range(0x10000):
            assert decode_command(cw, previous) is NAMED[oracle_command(cw, previous)], \
                (hex(cw), hex(previous))


# ---- property tests ------------------------------------------------------------------------
TYPICAL = [0x00, 0x02, 0x06, 0x07, 0x0F, 0x80, 0x8F, 0x10F, 0x1F, 0x0B]
events = st.lists(st.one_of(
    st.tuples(st.just("cw"), st.sampled_from(TYPICAL)),
    st.tuples(st.just("cw"), st.sampled_from(TYPICAL)),
    st.tuples(st.just("cw"), st.integers(0, 0xFFFF)),
    st.tuples(st.just("fault"), st.none()),
    st.tuples(st.just("update"), st.tuples(st.booleans(), st.booleans())),
), max_size=60)


STARTS = [S.NOT_READY_TO_SWITCH_ON, *PATH, S.FAULT, S.FAULT_REACTION_ACTIVE]


def expected_on_command(state: State, cmd: str | None, pending: tuple[int, bool] | None,
                        qs: int) -> list[int]:
    """The transitions a controlword takes at once, from the tables above (``pending``: the
    pending transition's number and whether its brake phase has begun, or None)."""
    if state == S.OPERATION_ENABLED and pending is not None and (pending[1] or pending[0] == 9):
        return []  # the brake is closing, or disable voltage is under way: only a fault acts
    if state == S.QUICK_STOP_ACTIVE and cmd == "enable operation" \
            and not (qs >= 5 and pending is None):
        return []
    return IMMEDIATE.get((state, cmd), [])


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(STARTS), events, st.integers(0, 8), st.integers(0, 1), st.integers(0, 1),
       st.integers(0, 4))
def test_machine_only_takes_transitions_of_the_table(start, evs, qs, sd, do, fr):
    options = OptionCodes(qs, sd, do, fr)
    sm = PowerStateMachine(options) if start == S.NOT_READY_TO_SWITCH_ON \
        else machine_in(start, options)
    state = sm.state
    seen = len(sm.transitions)
    last_cw = sm._last_cw
    disable_voltage_in_qsa = False
    for kind, arg in evs:
        before = state
        pending = None if sm.pending is None else (sm.pending.number, sm.pending.braking)
        if kind == "cw":
            cmd = oracle_command(arg, last_cw)
            last_cw = arg
            if cmd == "disable voltage" and sm.state == S.QUICK_STOP_ACTIVE:
                disable_voltage_in_qsa = True
            sm.controlword(arg)
        elif kind == "fault":
            cmd = None
            sm.fault()
        else:
            cmd = None
            sm.update(*arg)
        new = sm.transitions[seen:]
        seen = len(sm.transitions)
        if kind == "cw":
            assert new == expected_on_command(before, cmd, pending, qs), \
                f"{cmd} (0x{arg:04X}) in {before.name} took {new}"
            blocked = pending is not None and (pending[1] or pending[0] == 9)
            if before == S.OPERATION_ENABLED:
                if blocked:  # the transition under way is untouched
                    assert (sm.pending.number, sm.pending.braking) == pending
                elif cmd in PENDING_FROM_OE:
                    assert sm.pending.number == PENDING_FROM_OE[cmd]
                elif cmd == "enable operation":
                    assert sm.pending is None  # cancels a pending 5 or 8
            if before == S.QUICK_STOP_ACTIVE and cmd == "disable voltage" \
                    and (pending is None or not pending[1]):
                assert sm.pending.number == 12
        for n in new:
            frm, to = TRANSITIONS[n]
            assert n == 13 or frm == state, f"transition {n} taken from {state.name}"
            state = to
            if n == 15:
                assert before == S.FAULT and cmd == "fault reset"
            if n == 16:
                assert qs >= 5
            if n == 12 and kind == "update":
                assert qs <= 4 or disable_voltage_in_qsa  # automatic only for codes 0..4
            if n in (5, 8, 9, 12, 14):
                assert kind == "update"  # they wait for standstill and a closed brake
                assert arg[1], "left a brake-released state before the brake closed"
            if n == 1:
                assert kind == "update"
        assert sm.state == state
        assert state_from_statusword(sm.statusword_state_bits) == sm.state
        if sm.brake_release_allowed:
            assert sm.state in BRAKE_RELEASED_STATES
        if sm.state == S.FAULT:
            assert sm.pending is None and not sm.power_on
        assert sm.state != S.NOT_READY_TO_SWITCH_ON or sm.transitions == [0]
        if sm.state == S.QUICK_STOP_ACTIVE and qs >= 5 and sm.pending is None:
            assert sm.brake_release_allowed  # codes 5..8 stay in QSA holding, brake open
