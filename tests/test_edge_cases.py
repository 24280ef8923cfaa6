"""Edge cases a master or a loaded axis runs into: repeated commands, brake closing, sag at
stops, profile corner cases, reserved ids, loose sub-indices, SDO size mismatch."""

from __future__ import annotations

import struct

import pytest

from firmware_model.cia402 import OptionCodes, PowerStateMachine, State
from firmware_model.drive import JointStatus
from firmware_model.profile import Demand, profile_step
from firmware_model.segments import LocationSegment, encode_location_table
from tests.conftest import NODE_ID, make_rig

CPU = 1e6


def test_enable_operation_does_not_undo_a_pending_disable_voltage():
    sm = PowerStateMachine()
    sm.update(True, True)
    for cw in (0x06, 0x07, 0x0F):
        sm.controlword(cw)
    sm.controlword(0x00)
    sm.controlword(0x0F)
    sm.update(stopped=True, brake_closed=True)
    assert sm.state == State.SWITCH_ON_DISABLED and sm.transitions[-1] == 9


@pytest.mark.parametrize("words", [[0x00] * 20, [0x07, 0x06, 0x00, 0x06, 0x07]])
def test_repeated_or_changed_commands_never_reopen_a_closing_brake(words):
    rig = make_rig(gravity=5.0, position=0.5)
    rig.enable(mode=8)
    rig.master.sdo[0x607A].raw = int(0.5 * CPU)
    rig.link.sync()
    rig.run(0.2)
    history = []
    states = []
    for w in words:
        rig.cw(w)
        for _ in range(5 if len(words) > 10 else 12):
            rig.run(ticks=1)
            history.append(rig.joint.brake_engaged)
            states.append(rig.drive.sm.state)
    first = history.index(True)
    assert all(history[first:]), "the brake output was released again while closing"
    # Repeating the command must not restart the 30 ms engage delay: the drive has left
    # Operation enabled while the master is still sending.
    done = [i for i, st in enumerate(states) if st != State.OPERATION_ENABLED]
    assert done and done[0] <= first + 35
    rig.run(1.0)
    assert rig.drive.sm.state in (State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON,
                                  State.SWITCHED_ON)


def test_a_loaded_axis_does_not_sag_at_repeated_halts():
    rig = make_rig(gravity=20.0, pendulum=False)
    rig.enable(mode=1)
    rig.run(1.0)
    start = rig.joint.q
    for _ in range(5):
        rig.cw(0x10F)
        rig.run(0.2)
        rig.cw(0x0F)
        rig.run(0.2)
    assert rig.joint.q == pytest.approx(start, abs=2e-3)


def _stop_time(halt_option: int) -> float:
    rig = make_rig()
    rig.master.sdo[0x605D].raw = halt_option
    rig.master.sdo[0x6084].raw = int(0.5 * CPU)
    rig.master.sdo[0x6085].raw = int(50 * CPU)
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = int(2.5 * CPU)
    rig.cw(0x1F)
    rig.cw(0x0F)
    rig.run(1.5)
    rig.cw(0x10F)
    for k in range(4000):
        rig.run(ticks=1)
        if abs(rig.joint.qd) < 1e-3:
            return k * 1e-3
    return 4.0


def test_halt_option_2_uses_the_quick_stop_deceleration():
    assert _stop_time(2) < 0.2 < 1.0 < _stop_time(1)


def test_profile_with_much_higher_acceleration_than_deceleration_arrives():
    d = Demand(0.0)
    for _ in range(20_000):
        if profile_step(d, 1.0, v_max=2.0, accel=100.0, decel=1.0, dt=0.001):
            break
    assert d.position == 1.0 and d.velocity == 0.0


def test_profile_target_beyond_the_software_limit_returns_at_once():
    rig = make_rig()
    rig.master.sdo[0x607D][2].raw = int(1.0 * CPU)
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = int(2.5 * CPU)
    rig.cw(0x1F)
    rig.cw(0x0F)
    rig.run(3.0)
    assert rig.joint.q == pytest.approx(1.0, abs=2e-3)
    assert rig.master.sdo[0x6041].raw & 0x0800
    rig.master.sdo[0x607A].raw = 0
    rig.cw(0x1F)
    rig.cw(0x0F)
    rig.run(0.3)
    assert rig.joint.q < 0.97  # on its way back, not waiting for a demand far outside


def test_halt_during_a_segment_move_parks_the_brake():
    rig = make_rig()
    rig.master.sdo[0x2100].raw = encode_location_table(
        [LocationSegment.rest_to_rest(0.0, 1.0, 1000)])
    rig.enable(mode=-1)
    rig.master.sdo[0x2300].raw = 1
    rig.link.sync()
    rig.run(0.4)
    rig.cw(0x10F)
    rig.run(1.0)
    assert rig.master.sdo[0x2310].raw & JointStatus.STOPPED
    assert rig.drive.brake.is_closed and rig.drive.torque == 0.0
    assert rig.master.sdo[0x2313].raw == pytest.approx(rig.joint.q, abs=1e-3)


def test_fault_from_switch_on_disabled_shows_no_voltage():
    sm = PowerStateMachine(OptionCodes())
    sm.update(True, True)
    sm.fault()
    assert sm.state == State.FAULT_REACTION_ACTIVE and not sm.statusword_state_bits & 0x10


def test_a_second_fault_while_faulted_is_still_reported(rig):
    rig.master.sdo[0x2700].raw = 0x4310
    rig.run(ticks=2)
    m = len(rig.link.frames)
    rig.master.sdo[0x2700].raw = 0x5530
    codes = [struct.unpack_from("<H", d)[0] for _, c, d in rig.link.frames[m:]
             if c == 0x80 + NODE_ID]
    assert codes == [0x5530] and rig.master.sdo[0x603F].raw == 0x5530


def test_returning_heartbeat_clears_the_communication_error():
    rig = make_rig()
    rig.master.sdo[0x6007].raw = 0
    rig.master.sdo[0x1016][1].raw = (0x7F << 16) | 50
    rig.link.deliver(0x77F, b"\x05")
    rig.run(0.2)
    assert rig.master.sdo[0x1001].raw & 0x10
    m = len(rig.link.frames)
    rig.link.deliver(0x77F, b"\x05")
    assert rig.master.sdo[0x1001].raw == 0
    assert [d for _, c, d in rig.link.frames[m:] if c == 0x80 + NODE_ID] == [bytes(8)]


def test_rated_torque_zero_and_reserved_cob_ids_are_refused(rig):
    a = rig.abort_code
    assert a(0x6076, None, 0) == 0x06090032
    rig.master.sdo[0x1803][1].raw = 0x80000000 | (0x480 + NODE_ID)
    for cob in (0x000, 0x703, 0x583, 0x605, 0x7E5):
        assert a(0x1803, 1, 0x80000000 | cob) == 0x06090030
    assert a(0x1014, None, 0x000) == 0x06090030
    assert a(0x1005, None, 0x701) == 0x06090030
    rig.master.sdo[0x1402][1].raw = 0x80000000 | (0x300 + NODE_ID)
    assert a(0x1402, 1, 0x300 + NODE_ID) == 0x06090030  # RPDO2 already uses that id


def test_sub_indices_are_strict(rig):
    a = rig.abort_code
    rig.link.deliver(0x600 + NODE_ID, bytes([0x2B, 0x40, 0x60, 0x05, 0x06, 0, 0, 0]))
    reply = [d for _, c, d in rig.link.frames if c == 0x580 + NODE_ID][-1]
    assert reply[0] == 0x80 and struct.unpack_from("<I", reply, 4)[0] == 0x06090011
    rig.run(ticks=1)
    assert rig.drive.sm.state == State.SWITCH_ON_DISABLED  # the write did not act
    rig.link.deliver(0x600 + NODE_ID, bytes([0x23, 0x16, 0x10, 0x03, 0, 0, 0, 0]))
    reply = [d for _, c, d in rig.link.frames if c == 0x580 + NODE_ID][-1]
    assert struct.unpack_from("<I", reply, 4)[0] == 0x06090011
    assert a(0x2300, None, 0x0008) == 0x06090030  # undefined segment-control bit
    assert a(0x2300, None, 0x0003) == 0x06090030  # start together with stop


def test_segmented_download_shorter_than_announced_is_refused(rig):
    sdo = 0x600 + NODE_ID
    table = encode_location_table([LocationSegment.rest_to_rest(0.0, 0.1, 100)])  # 32 bytes
    rig.link.deliver(sdo, bytes([0x21, 0x00, 0x21, 0]) + struct.pack("<I", 64))  # announce 64
    chunks = [table[i:i + 7] for i in range(0, 32, 7)]
    for k, chunk in enumerate(chunks):
        last = k == len(chunks) - 1
        cmd = (0x10 if k % 2 else 0x00) | ((7 - len(chunk)) << 1) | int(last)
        rig.link.deliver(sdo, bytes([cmd]) + chunk.ljust(7, b"\0"))
    reply = [d for _, c, d in rig.link.frames if c == 0x580 + NODE_ID][-1]
    assert reply[0] == 0x80 and struct.unpack_from("<I", reply, 4)[0] == 0x06070010
    assert rig.master.sdo[0x2101].raw == 0
