"""Option codes and halt on the drive, in virtual time against a rigid joint: 0x605C disable
operation 0 and 1, 0x6007 abort connection 2 and 3 told apart by their transition path, and
halt (controlword bit 8) in cyclic synchronous position (docs/protocol.md sections 2, 4, 6)."""

from __future__ import annotations

import pytest

from firmware_model.brake import BrakeState
from firmware_model.cia402 import State, state_from_statusword
from tests.conftest import make_rig

CPU = 1e6  # counts per rad (EDS default)
SLOW_DOWN = 2.0  # 0x6084 default, rad/s^2
QUICK_STOP = 8.0  # 0x6085 default, rad/s^2
ENGAGE_TICKS = 30  # 0x2600:02 default, ms


def moving_rig(**option_codes):
    """A drive in profile position cruising at 1 rad/s (0x6081) towards 2 rad."""
    rig = make_rig()
    for index, value in option_codes.items():
        rig.master.sdo[int(index, 16)].raw = value
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = int(2.0 * CPU)
    rig.cw(0x1F)
    rig.cw(0x0F)
    rig.run(0.6)  # 0.5 s of acceleration at 2 rad/s^2, then cruising
    assert rig.joint.qd == pytest.approx(1.0, abs=0.01)
    return rig


# ---- 0x605C disable operation option code (transition 5) -----------------------------------
def test_disable_operation_code_0_disables_the_drive_function_at_once():
    rig = moving_rig(**{"0x605C": 0})
    q0 = rig.joint.q
    rig.cw(0x07)  # disable operation
    # at once: no torque (the motor free-wheels), the brake commanded closed, still Operation
    # enabled (the statusword shows the old state until the brake has closed)
    assert rig.drive.torque == 0.0
    assert rig.master.sdo[0x60FE][1].raw & 1 == 1
    assert rig.master.sdo[0x2600][3].raw == BrakeState.ENGAGING
    assert rig.drive.sm.state == State.OPERATION_ENABLED
    torques = []
    for _ in range(ENGAGE_TICKS + 2):
        torques.append(rig.drive.torque)
        rig.run(ticks=1)
    assert set(torques) == {0.0}  # never any torque: no ramp
    assert rig.drive.sm.state == State.SWITCHED_ON and rig.drive.sm.transitions[-1] == 5
    assert state_from_statusword(rig.master.sdo[0x6041].raw) == State.SWITCHED_ON
    # the brake, not the servo, stopped it: within a few mm of where the command came, far
    # short of the 0.25 rad a slow-down ramp from 1 rad/s would have taken
    assert rig.joint.q - q0 < 0.01
    rig.run(0.5)
    assert rig.drive.brake.is_closed and rig.joint.qd == 0.0


def test_disable_operation_code_1_slows_down_on_the_slow_down_ramp_then_disables():
    rig = moving_rig(**{"0x605C": 1})
    q0, v0 = rig.joint.q, rig.joint.qd
    rig.cw(0x07)
    rig.run(0.25)
    # decelerating at 0x6084 with the brake open and torque on, still Operation enabled
    assert rig.drive.sm.state == State.OPERATION_ENABLED
    assert rig.drive.brake.state == BrakeState.RELEASED and rig.drive.torque != 0.0
    assert rig.joint.qd == pytest.approx(v0 - SLOW_DOWN * 0.25, abs=0.03)
    for _ in range(2000):
        rig.run(ticks=1)
        if rig.drive.sm.state == State.SWITCHED_ON:
            break
    assert rig.drive.sm.state == State.SWITCHED_ON and rig.drive.sm.transitions[-1] == 5
    # v^2 / 2a from 1 rad/s at 2 rad/s^2: 0.25 rad (the ramp starts from the demand, a servo
    # lag ahead of the joint: a few mrad)
    assert rig.joint.q - q0 == pytest.approx(v0 * v0 / (2 * SLOW_DOWN), abs=0.01)
    rig.run(ticks=2)
    assert rig.drive.brake.is_closed and rig.drive.torque == 0.0


# ---- 0x6007 abort connection option code ----------------------------------------------------
def heartbeat_lost(option: int):
    """Operation enabled and moving, the watched master's heartbeat lost; then the statusword
    state and the transitions taken, tick by tick, for 1 s."""
    rig = moving_rig(**{"0x6007": option})
    rig.master.sdo[0x1016][1].raw = (0x7F << 16) | 50
    rig.link.deliver(0x77F, b"\x05")  # one heartbeat: monitoring starts, then none
    before = len(rig.drive.sm.transitions)
    q0 = rig.joint.q
    states = []
    for _ in range(1000):
        rig.run(ticks=1)
        state = state_from_statusword(rig.master.sdo[0x6041].raw)
        if not states or states[-1] != state:
            states.append(state)
    return rig, states, rig.drive.sm.transitions[before:], rig.joint.q - q0


def test_abort_connection_2_is_disable_voltage_straight_to_switch_on_disabled():
    rig, states, transitions, _ = heartbeat_lost(2)
    assert transitions == [9]  # Operation enabled -> Switch on disabled, no quick stop
    assert states == [State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED]
    assert rig.drive.brake.is_closed and rig.drive.error_code == 0


def test_abort_connection_3_is_quick_stop_through_quick_stop_active():
    rig, states, transitions, travel = heartbeat_lost(3)
    assert transitions == [11, 12]  # quick stop, then 12 once stopped (0x605A = 2)
    assert states == [State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                      State.SWITCH_ON_DISABLED]
    assert rig.drive.brake.is_closed and rig.drive.error_code == 0
    # the quick-stop ramp (0x6085) from 1 rad/s: about 1/16 rad after the loss was detected
    assert travel == pytest.approx(0.05 + 1.0 / (2 * QUICK_STOP), abs=0.01)


def test_abort_connection_0_and_1():
    rig, states, transitions, _ = heartbeat_lost(0)
    assert transitions == [] and states == [State.OPERATION_ENABLED]  # EMCY only
    rig, states, transitions, _ = heartbeat_lost(1)
    assert transitions == [13, 14] and states[-1] == State.FAULT
    assert rig.drive.error_code == 0x8130


# ---- halt in cyclic synchronous position -----------------------------------------------------
def test_halt_in_csp_decelerates_on_the_halt_ramp_holds_then_follows_again():
    rig = make_rig()
    rig.enable(mode=8)
    v = 0.5  # rad/s, streamed as one target per 10 ms SYNC
    target = 0.0
    for _ in range(100):
        target += v * 0.01
        rig.master.sdo[0x607A].raw = int(target * CPU)
        rig.link.sync()
        rig.run(0.01)
    assert rig.joint.qd == pytest.approx(v, abs=0.02)
    assert rig.master.sdo[0x6041].raw & 0x1000  # following the command value
    q_halt = rig.joint.q
    rig.cw(0x10F)  # halt, 0x605D = 1: slow-down ramp (0x6084), stay in Operation enabled
    positions = []
    for _ in range(80):  # the master goes on streaming a moving target
        target += v * 0.01
        rig.master.sdo[0x607A].raw = int(target * CPU)
        rig.link.sync()
        rig.run(0.01)
        positions.append(rig.joint.q)
    # stopped within v^2/2a = 0.0625 rad (plus the servo lag at the halt) ...
    assert positions[-1] - q_halt == pytest.approx(v * v / (2 * SLOW_DOWN), abs=0.01)
    # ... after about v/a = 0.25 s, and held there while the target ran on by 0.4 rad
    assert max(positions[30:]) - min(positions[30:]) < 1e-3
    assert target - positions[-1] > 0.3
    sw = rig.master.sdo[0x6041].raw
    assert state_from_statusword(sw) == State.OPERATION_ENABLED and rig.drive.brake.is_open
    assert not sw & 0x1000  # not following the command while halted
    assert sw & 0x0400  # halt: target reached = standing still
    # halt cleared: it follows the stream again (a master re-bases its stream on the actual
    # position first; the stream it kept sending is 0.4 rad away, a following error)
    target = rig.master.sdo[0x6064].raw / CPU
    rig.master.sdo[0x607A].raw = int(target * CPU)
    rig.link.sync()
    rig.cw(0x0F)
    for _ in range(50):
        target += v * 0.01
        rig.master.sdo[0x607A].raw = int(target * CPU)
        rig.link.sync()
        rig.run(0.01)
    assert rig.master.sdo[0x6041].raw & 0x1000
    assert rig.joint.qd > 0.3
