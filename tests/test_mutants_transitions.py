"""What the drive resets on its transitions, and its status bits to the tick
(firmware_model/drive.py, node.py): a profile move cut short by shutdown or a quick stop is not
resumed by Enable operation (4, 16); set-point acknowledge (bit 12) clears on leaving Operation
enabled by each of 5, 8, 9, 11 and 13; a segment start armed but not yet begun is dropped when
the drive leaves; bit 10 outside Operation enabled, in mode -1, while halted, at the edge of the
position window and of its time; the servo-off branch's following error; a segment move that
settles (or cannot) at its end, to the tick; SYNC loss on the first tick past two periods. A
mutation run found each unchecked."""

from __future__ import annotations

import pytest

from firmware_model.cia402 import State
from firmware_model.drive import SEG_START, JointStatus
from firmware_model.segments import LocationSegment
from tests.conftest import make_rig, ticks_until
from tests.test_mutants_drive_edges import segment_move

TARGET_REACHED, INTERNAL_LIMIT, SETPOINT_ACK, FOLLOWING_ERROR = 0x0400, 0x0800, 0x1000, 0x2000


class PinnedJoint:
    """A joint port that reports what the test says (position, velocity) whatever the motor
    does: for the exact edges of the drive's windows."""

    def __init__(self, position: float = 0.0, velocity: float = 0.0) -> None:
        self.pos, self.vel = position, velocity

    def position(self) -> float:
        return self.pos

    def velocity(self) -> float:
        return self.vel

    def set_torque(self, torque: float) -> None:
        pass

    def set_brake(self, engaged: bool) -> None:
        pass

    def step(self, dt: float) -> None:
        pass


def state_of(rig) -> State:
    return rig.drive.sm.state


# ---- a profile move cut short is not resumed ----------------------------------------------------
def profile_move_under_way():
    rig = make_rig()
    rig.master.sdo[0x6081].raw = rig.counts(0.5)  # profile velocity: 2 s for the move
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(1.0)
    rig.cw(0x1F)
    rig.run(0.2)
    assert 0.01 < rig.drive.position < 0.5
    return rig


def assert_stays(rig) -> None:
    here = rig.drive.position
    rig.run(0.5)
    assert state_of(rig) == State.OPERATION_ENABLED
    assert abs(rig.drive.position - here) < 1e-3  # no new set point: it holds
    assert rig.drive.statusword & TARGET_REACHED


def test_a_profile_move_cut_short_by_shutdown_is_not_resumed_by_enable_operation():
    rig = profile_move_under_way()
    rig.cw(0x06)  # shutdown: transition 8 once stopped and braked
    ticks_until(rig, lambda: state_of(rig) == State.READY_TO_SWITCH_ON)
    rig.cw(0x0F)  # 3 and 4 chained
    rig.run(0.1)  # brake release
    assert_stays(rig)


def test_a_profile_move_cut_short_by_quick_stop_is_not_resumed_by_transition_16():
    rig = profile_move_under_way()
    rig.master.sdo[0x605A].raw = 6  # quick stop ramp, then stay in Quick stop active
    rig.cw(0x02)
    ticks_until(rig, lambda: rig.drive.sm.quick_stop_done)
    rig.cw(0x0F)
    assert rig.drive.sm.last_transition == 16
    assert_stays(rig)


# ---- set-point acknowledge on leaving Operation enabled -------------------------------------
def acknowledged():
    rig = make_rig()
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(0.2)
    rig.cw(0x1F)
    assert rig.drive.statusword & SETPOINT_ACK
    return rig


@pytest.mark.parametrize("word, state", [
    (0x17, State.SWITCHED_ON),  # disable operation (5), bit 4 still set
    (0x16, State.READY_TO_SWITCH_ON),  # shutdown (8)
    (0x10, State.SWITCH_ON_DISABLED),  # disable voltage (9)
    (0x12, State.QUICK_STOP_ACTIVE),  # quick stop (11)
])
def test_set_point_acknowledge_clears_on_leaving_operation_enabled(word, state):
    rig = acknowledged()
    rig.cw(word)  # bit 4 stays set: no handshake clears the acknowledge, the transition must
    ticks_until(rig, lambda: state_of(rig) == state)
    assert not rig.drive.statusword & SETPOINT_ACK


def test_enable_operation_with_bit_4_already_set_acknowledges_nothing(rig):
    rig.master.sdo[0x6060].raw = 1
    rig.master.sdo[0x607A].raw = rig.counts(0.2)
    for word in (0x06, 0x17, 0x1F):  # bit 4 set before Operation enabled: no edge in it
        rig.cw(word)
    assert state_of(rig) == State.OPERATION_ENABLED
    rig.run(0.2)
    assert not rig.drive.statusword & SETPOINT_ACK
    assert abs(rig.drive.position) < 1e-3  # and nothing moves


def test_set_point_acknowledge_clears_on_a_fault():
    rig = acknowledged()
    rig.drive.raise_fault(0x5000)  # transition 13
    assert state_of(rig) == State.FAULT_REACTION_ACTIVE
    assert not rig.drive.statusword & SETPOINT_ACK


# ---- a segment start armed, not begun, when the drive leaves -------------------------------
def armed():
    rig = make_rig()
    rig.enable(mode=-1)
    d = rig.drive
    d.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.2, 500),))
    d.segment_control(SEG_START)  # begins at the next SYNC, which does not come
    assert d.segments.armed
    return rig, d


def test_an_armed_segment_start_is_dropped_by_disable_operation():
    rig, d = armed()
    rig.cw(0x07)
    ticks_until(rig, lambda: state_of(rig) == State.SWITCHED_ON)
    d.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.1, 500),))  # not "running"
    rig.link.sync()
    rig.run(0.05)
    assert d.segments.follower is None and d.segments.joint_status == JointStatus.STOPPED


def test_an_armed_segment_start_is_dropped_by_a_quick_stop_that_stays():
    rig, d = armed()
    rig.master.sdo[0x605A].raw = 6  # stay in Quick stop active
    rig.cw(0x02)
    rig.run(0.1)
    assert state_of(rig) == State.QUICK_STOP_ACTIVE and rig.drive.sm.pending is None
    d.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.1, 500),))
    rig.cw(0x0F)  # back to Operation enabled (16): still nothing armed
    rig.link.sync()
    rig.run(0.05)
    assert d.segments.follower is None
    d.segment_control(SEG_START)  # not refused as "already running"


# ---- bit 10 ---------------------------------------------------------------------------------
def test_target_reached_is_0_outside_operation_enabled(rig):
    rig.master.sdo[0x6060].raw = 1  # profile position, at rest where it is
    seen = []
    for word in (0x00, 0x06, 0x07):
        rig.cw(word)
        rig.run(0.05)
        seen.append((state_of(rig), rig.drive.statusword & TARGET_REACHED))
    rig.cw(0x0F)
    rig.run(0.2)
    assert rig.drive.statusword & TARGET_REACHED  # (it is reached, in Operation enabled)
    rig.drive.raise_fault(0x5000)
    rig.run(0.2)
    seen.append((state_of(rig), rig.drive.statusword & TARGET_REACHED))
    assert seen == [(State.SWITCH_ON_DISABLED, 0), (State.READY_TO_SWITCH_ON, 0),
                    (State.SWITCHED_ON, 0), (State.FAULT, 0)]


def test_target_reached_in_mode_minus_1_is_terminated_only(rig):
    rig.enable(mode=-1)
    rig.run(0.2)
    assert not rig.drive.statusword & TARGET_REACHED  # no move yet: nothing terminated
    d = rig.drive
    d.segments.load_location_table((LocationSegment.rest_to_rest(0.0, 0.0, 20),))
    d.segment_control(SEG_START)
    rig.link.sync()
    rig.run(ticks=2)
    assert d.segments.follower is not None and not d.statusword & TARGET_REACHED
    ticks_until(rig, lambda: d.segments.joint_status & JointStatus.TERMINATED)
    assert d.statusword & TARGET_REACHED


def pinned(mode: int, objects: dict[int, int] | None = None):
    port = PinnedJoint()
    rig = make_rig(port=port)
    rig.master.sdo[0x6065].raw = 2**31 - 1  # no following error can fault
    rig.write(objects or {})
    rig.enable(mode=mode)
    assert rig.drive.brake.is_open
    return rig, port


def test_halted_target_reached_at_exactly_the_standstill_velocity():
    rig, port = pinned(1)
    port.vel = rig.drive.params.standstill_velocity
    rig.cw(0x10F)  # halt
    rig.run(ticks=3)
    assert rig.drive.statusword & TARGET_REACHED
    port.vel *= 1.5
    rig.run(ticks=1)
    assert not rig.drive.statusword & TARGET_REACHED


def test_profile_position_reached_at_exactly_the_position_window():
    rig, port = pinned(1, {0x6068: 0})
    port.pos = rig.drive.params.position_window  # the demand rests at 0
    rig.run(ticks=2)
    assert rig.drive.statusword & TARGET_REACHED
    port.pos *= 1.5
    rig.run(ticks=1)
    assert not rig.drive.statusword & TARGET_REACHED


@pytest.mark.parametrize("window_ms", [0, 5])
def test_target_reached_comes_exactly_the_window_time_after_the_first_tick_in_it(window_ms):
    rig, port = pinned(1, {0x6068: window_ms})
    port.pos = 3 * rig.drive.params.position_window
    rig.run(ticks=2)
    assert not rig.drive.statusword & TARGET_REACHED
    port.pos = 0.0
    # the first tick in the window starts the clock; reached once 0x6068 has run from it
    assert ticks_until(rig, lambda: rig.drive.statusword & TARGET_REACHED) == window_ms + 1


def test_csp_target_reached_on_the_tick_the_interpolation_ends(rig):
    rig.master.sdo[0x6068].raw = 0
    rig.enable(mode=8)
    period_ms = rig.master.sdo[0x60C2][1].raw
    rig.link.sync()
    rig.run(0.05)
    window = rig.master.sdo[0x6067].raw
    rig.master.sdo[0x607A].raw = rig.master.sdo[0x6064].raw + window // 4
    rig.link.sync()
    assert ticks_until(rig, lambda: rig.drive.statusword & TARGET_REACHED) == period_ms


# ---- bit 11 on saturation, and the servo off ------------------------------------------------
def test_a_saturated_servo_sets_internal_limit_in_profile_position():
    rig = make_rig(gravity=30.0, pendulum=False)  # a load beyond the torque limit below
    rig.master.sdo[0x6072].raw = 10  # 1 % of the rated torque
    rig.master.sdo[0x6065].raw = 2**31 - 1
    rig.enable(mode=1)
    d = rig.drive
    assert abs(d.torque) == pytest.approx(d.params.tau_max)
    assert d.statusword & INTERNAL_LIMIT


def test_the_servo_off_reports_no_following_error_and_starts_its_timer_afresh():
    rig, port = pinned(8, {0x6066: 1000})
    rig.master.sdo[0x6065].raw = 0  # any error is a following error
    port.pos = 0.01
    rig.run(ticks=2)
    d = rig.drive
    assert d.statusword & FOLLOWING_ERROR and rig.master.sdo[0x60F4].raw != 0
    rig.cw(0x00)  # disable voltage (9): the servo goes off
    ticks_until(rig, lambda: state_of(rig) == State.SWITCH_ON_DISABLED)
    rig.run(ticks=2)
    assert not d.statusword & FOLLOWING_ERROR
    assert rig.master.sdo[0x60F4].raw == 0
    # enabled again with no brake delay, the error is there on the very first tick
    rig.master.sdo[0x2600][1].raw = 0
    for word in (0x06, 0x07):
        rig.cw(word)
    rig.master.sdo[0x6040].raw = 0x0F
    port.pos = 0.02  # moved since the enable took its position
    rig.run(ticks=1)
    assert d.following_error_flag and state_of(rig) == State.OPERATION_ENABLED
    rig.run(ticks=5)
    assert not d.faulted  # 0x6066 runs from the first tick in error


# ---- a segment move's end, to the tick -----------------------------------------------------
def segment_to(port, end: float, objects: dict[int, int]):
    rig, d = segment_move(port, (LocationSegment.rest_to_rest(0.0, end, 20),), objects)
    ticks_until(rig, lambda: not d.segments.joint_status & JointStatus.RUNNING)  # the table's end
    return rig, d


def test_a_settled_segment_move_terminates_exactly_the_window_time_after_its_end():
    rig, d = segment_to(PinnedJoint(), 0.0, {0x6068: 5})
    assert ticks_until(rig, lambda: d.segments.joint_status & JointStatus.TERMINATED) == 5
    assert d.segments.joint_status == JointStatus.STARTED | JointStatus.TERMINATED


def test_a_segment_move_settles_at_exactly_the_window_and_the_standstill_velocity():
    rig, d = segment_to(PinnedJoint(), 0.0, {0x6068: 0})
    assert d.segments.joint_status & JointStatus.TERMINATED  # (on the tick the table ended)
    port = PinnedJoint()
    rig, d = segment_to(port, 0.0, {0x6068: 3})
    port.pos = d.params.position_window  # exactly at the edge of the window
    port.vel = d.params.standstill_velocity  # and exactly at standstill
    assert ticks_until(rig, lambda: d.segments.joint_status & JointStatus.TERMINATED) <= 4


def test_a_segment_move_that_cannot_reach_its_end_is_an_error_exactly_at_0x2611():
    # standing still at 0, the end at 0.5: at standstill but not there
    rig, d = segment_to(PinnedJoint(), 0.5, {0x2611: 30})
    assert ticks_until(rig, lambda: d.segments.joint_status & JointStatus.ERROR) == 30
    assert d.segments.joint_status == JointStatus.STARTED | JointStatus.ERROR
    rig.run(0.05)
    assert d.parked and d.segments.follower is None


# ---- SYNC loss -----------------------------------------------------------------------------
def test_sync_is_lost_on_the_first_tick_past_two_periods(rig):
    rig.master.sdo[0x1006].raw = 10_000
    rig.enable(mode=8)
    rig.link.sync()
    assert ticks_until(rig, lambda: rig.drive.faulted) == 21
