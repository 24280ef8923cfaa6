"""The drive application of one axis: CiA 402 state machine, modes, brake, servo and safety.

This is the firmware's control side, below the CANopen services and above the joint port. It
knows nothing of frames or of the object dictionary: the node (``node.py``) binds objects to the
attributes and methods here. All quantities inside are the joint's SI units; the node converts
from the bus's counts (0x2010:01 counts per unit) at the edge.

Per servo tick (:meth:`Drive.step`): read the port, take a pending mode switch, decide the
brake, work out the demand (stop ramp, brake-release hold, halt, or the active mode's demand),
deflect it by the software limits and the swing-time warning tracks, run the servo law, check
the following error, write torque and brake to the port, and advance the state machine. What
differs by mode of operation lives in the mode objects (``firmware_model/modes/``): one object
per mode, kept for the drive's life; the drive holds what all modes share.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

from firmware_model.brake import COMMANDED_CLOSED, Brake, BrakeState
from firmware_model.cia402 import (
    BRAKE_RELEASED_STATES,
    CW_HALT,
    Command,
    OptionCodes,
    PowerStateMachine,
    State,
    StopRamp,
)
from firmware_model.drive_params import DriveParams
from firmware_model.drive_profile import FULL_PROFILE, MODE_NONE, DriveProfile
from firmware_model.modes import MODE_CLASSES, OperationMode
from firmware_model.modes.segment_table import (
    SEG_CLEAR,
    SEG_START,
    SEG_STOP,
    DriveRefusalError,
    JointStatus,
    SegmentTable,
)
from firmware_model.port import JointPort
from firmware_model.profile import Demand, ramp_to_standstill
from firmware_model.servo import ServoLaw

# enum members as module constants: an Enum class attribute costs ~0.1 us per look-up, and the
# servo tick would make several
_ENABLED: Final = State.OPERATION_ENABLED
_NO_RAMP: Final = StopRamp.NONE
_RELEASED: Final = BrakeState.RELEASED
_ENGAGED: Final = BrakeState.ENGAGED
_FAULT_STATES: Final = (State.FAULT_REACTION_ACTIVE, State.FAULT)

EMCY_FOLLOWING_ERROR: Final = 0x8611

# 0x605D halt option code -> ramp (1 slow down, 2 quick stop, 3 current, 4 voltage limit)
HALT_RAMPS: Final = {1: StopRamp.SLOW_DOWN, 2: StopRamp.QUICK_STOP, 3: StopRamp.CURRENT_LIMIT,
              4: StopRamp.VOLTAGE_LIMIT}

class Drive:
    """One axis of a CiA 402 servo drive."""

    def __init__(self, port: JointPort, servo_period_us: int = 1000,
                 params: DriveParams | None = None,
                 profile: DriveProfile = FULL_PROFILE) -> None:
        self.port = port
        self.profile = profile
        self._brake_open_mask = profile.brake_open_mask
        self.dt_us = servo_period_us
        self.dt = servo_period_us * 1e-6
        self.params = params or DriveParams()
        self.sm = PowerStateMachine(OptionCodes())  # (the node sets the drive's from its OD)
        self.brake = Brake()
        self.servo = ServoLaw()
        self.now_us = 0
        self.remote = False  # NMT operational: statusword bit 9
        # inputs from the bus
        self.mode_requested = MODE_NONE
        self.target_position = 0.0  # unit (0x607A / counts_per_unit)
        self.target_torque = 0.0  # N m (0x6071)
        self.torque_offset = 0.0  # N m (0x60B2)
        # state
        self.position = 0.0
        self.velocity = 0.0
        self.torque = 0.0
        self.demand = Demand(0.0)
        self.set_point = 0.0  # the servo's position set point: demand after limits (0x6062)
        self.hold_position: float | None = None
        self.halted = False  # the halt in effect: the controlword's bit 8 or a monitor's
        self._cw_halt = False
        self.monitor_halt = False  # a tripped hardware on-monitor holds the joint halted
        self.parked = False  # brake closed by the drive itself after a segment move ended
        self.internal_limit = False
        self.following_error = 0.0
        self._fe_since_us: int | None = None
        self.following_error_flag = False
        self.fault_codes: list[int] = []  # faults raised since the last reset, newest last
        self.error_code = 0  # 0x603F
        self.simulated_fault = 0  # 0x2700: a persistent fault cause while non-zero
        self._stop_started_us: int | None = None
        self._stop_ramp_kind: StopRamp | None = None
        self.in_window_since_us: int | None = None  # the position window's timer (bit 10)
        self.target_reached = False
        # one object per mode; the segment tables exist in every profile (internal if the
        # profile lacks mode -1: its objects are then off the bus)
        self.segments = SegmentTable(self)
        self.modes: dict[int, OperationMode] = {
            code: self.segments if code == SegmentTable.code else MODE_CLASSES[code](self)
            for code in sorted(profile.modes)}
        self._all_modes = tuple(self.modes.values()) + (
            () if SegmentTable.code in self.modes else (self.segments,))
        self.active: OperationMode = self.modes[MODE_NONE]
        self.mode = MODE_NONE
        self.emcy_hook: Callable[[int], None] | None = None  # set by the node: EMCY of a fault
        self.fault_reset_hook: Callable[[], None] | None = None  # the node: after transition 15
        self._n_transitions = len(self.sm.transitions)
        self._last_cw_bit4 = False
        self._brake_out: bool | None = None  # the brake output last written to the port

    # ---- bus-side inputs ---------------------------------------------------------------------
    def write_controlword(self, cw: int) -> None:
        self._cw_halt = bool(cw & CW_HALT)
        self.halted = self._cw_halt or self.monitor_halt
        prev_bit4 = self._last_cw_bit4
        self._last_cw_bit4 = bool(cw & 0x10)
        self.sm.controlword(cw, fault_persists=self.simulated_fault != 0)
        self._after_transitions()
        self.active.on_controlword(cw, bool(cw & 0x10) and not prev_bit4)

    def request_mode(self, mode: int) -> None:
        if mode not in self.modes:
            raise ValueError(f"mode of operation {mode} is not supported")
        self.mode_requested = mode

    def set_target_position(self, value_units: float) -> None:
        self.target_position = value_units

    def on_sync(self) -> None:
        """SYNC received (after the synchronous RPDOs have been applied)."""
        self.active.on_sync()

    def segment_control(self, value: int) -> None:
        """0x2300 written (see :meth:`SegmentTable.control`)."""
        self.segments.control(value)

    def raise_fault(self, code: int) -> None:
        """A fault signal (transition 13) with its EMCY error code. A further fault while
        already faulted is still recorded and reported (EMCY), without a transition."""
        self.fault_codes.append(code)
        self.error_code = code
        if not self.faulted:
            self.segments.fault()
            self.sm.fault()
            self._after_transitions()
        if self.emcy_hook is not None:
            self.emcy_hook(code)

    def connection_lost(self, option: int, code: int) -> None:
        """An abort-connection event (the master's heartbeat lost: ``code`` 0x8130; bus-off:
        0x8140): act per 0x6007, 1 fault ``code`` (already faulted: recorded and reported), 2
        disable voltage, 3 quick stop, 0 nothing (for 0, 2 and 3 the node sends the EMCY)."""
        if option == 1:
            self.raise_fault(code)
        elif option == 2:
            self.local_command(Command.DISABLE_VOLTAGE)
        elif option == 3:
            self.local_command(Command.QUICK_STOP)

    def hold_by_monitor(self, on: bool) -> None:
        """A hardware on-monitor with the halt action tripped (``on``) or was disabled."""
        self.monitor_halt = on
        self.halted = self._cw_halt or on

    def local_command(self, cmd: Command) -> None:
        """A command from the drive itself (a 0x6007 reaction, the rack shutting down)."""
        self.sm.command(cmd)
        self._after_transitions()

    @property
    def faulted(self) -> bool:
        return self.sm.state in _FAULT_STATES

    @property
    def operation_enabled(self) -> bool:
        return self.sm.state is _ENABLED

    @property
    def following_command(self) -> bool:
        """The drive follows the master's set points (bit 12 of the cyclic modes)."""
        sm = self.sm
        return (sm.state is _ENABLED and sm.pending is None and self.brake.state is _RELEASED
                and not self.halted)

    # ---- the servo tick -------------------------------------------------------------------------
    def step(self) -> None:
        dt_us, prm = self.dt_us, self.params
        self.now_us += dt_us
        port = self.port
        p = self.position = port.position()
        v = self.velocity = port.velocity()
        if self.mode_requested != self.mode:
            self._switch_mode()
        mode = self.active
        sm = self.sm
        state = sm.state
        if state is _ENABLED and sm.pending is None:  # (what the properties give here)
            release, ramp = not self.parked, None
        else:
            release, ramp = sm.brake_release_allowed and not self.parked, sm.stop_ramp
        brake = self.brake
        brake.step(release, dt_us)
        tau_ff, servo_on, stopped = self._demand(mode, p, v, state, ramp)
        d = self.demand
        sp, sv = self._limit(d.position, d.velocity)
        self.set_point = sp
        if servo_on:
            fe = sp - p
            self.following_error = fe
            servo = self.servo
            tau = servo.torque(sp, sv, p, v, tau_ff, prm.tau_max, self.dt)
            if servo.saturated:
                self.internal_limit = True
            if fe > prm.following_error_window or -fe > prm.following_error_window:
                self._following_error_out()
            else:
                self.following_error_flag = False
                self._fe_since_us = None
        else:
            self.following_error = 0.0
            self._fe_since_us = None
            self.following_error_flag = False
            # no position control: a segment's FORCE or a torque mode's feed-forward only
            tau = max(-prm.tau_max, min(prm.tau_max, tau_ff))
            self.servo.reset()
        self.torque = tau
        port.set_torque(tau)
        engaged = brake.state in COMMANDED_CLOSED  # (Brake.engaged_command)
        if engaged is not self._brake_out:
            self._brake_out = engaged
            port.set_brake(engaged)
        segments = self.segments
        if segments.follower is not None:
            segments.after_step(p, v)  # (first: bit 10 in mode -1 is its TERMINATED)
        state = sm.state  # (a following-error fault may have moved it)
        if state is _ENABLED:
            self.target_reached = mode.target_reached(p, v)
        else:
            self.target_reached = False
            self.in_window_since_us = None
        if sm.pending is not None or state is not _ENABLED:
            # (in Operation enabled with nothing pending the state machine has nothing to do)
            sm.update(stopped, brake.state is _ENGAGED)
            self._after_transitions()

    def _demand(self, mode: OperationMode, p: float, v: float, state: State,
                ramp: StopRamp | None) -> tuple[float, bool, bool]:
        """This tick's demand: a stop ramp, a hold while the brake moves, the halt ramp, or
        the mode's. Returns (torque feed-forward, position control on, stop ramp ended)."""
        servo_on = state in BRAKE_RELEASED_STATES and ramp is not _NO_RAMP
        if not (servo_on and (ramp is not None or self.halted)):
            self._stop_started_us = None  # no stop in progress: the next one starts afresh
        self.internal_limit = mode.limited
        d = self.demand
        if not servo_on:
            d.position, d.velocity = p, 0.0
            self.servo.reset()
            return 0.0, False, abs(v) <= self.params.standstill_velocity
        if ramp is not None:
            return 0.0, True, self._follow_stop_ramp(ramp)
        if self.parked or self.brake.state is not _RELEASED:
            # Brake releasing (hold where we are; set points are not followed yet), or
            # closing/closed after a segment move ended (hold until it has closed).
            if self.hold_position is None:
                self.hold_position = p
            d.position, d.velocity = self.hold_position, 0.0
            return 0.0, not (self.parked and self.brake.is_closed), False
        if self.halted:
            stopped = self._follow_stop_ramp(HALT_RAMPS[self.params.halt_option])
            self.segments.halted_step(stopped)
            return 0.0, True, stopped
        self.hold_position = None
        tau_ff, servo_on = mode.demand(v)
        return tau_ff, servo_on, False

    # ---- statusword ---------------------------------------------------------------------------
    @property
    def statusword(self) -> int:
        sw = self.sm.statusword_state_bits | self.active.status_bits()
        if self.remote:
            sw |= 0x0200
        if self.target_reached:
            sw |= 0x0400
        if self.internal_limit:
            sw |= 0x0800
        if self.brake.state is _RELEASED:
            sw |= self._brake_open_mask  # manufacturer-specific (full profile: bit 14)
        return sw

    # ---- internals ----------------------------------------------------------------------------
    def _after_transitions(self) -> None:
        sm = self.sm
        n = len(sm.transitions)
        if n != self._n_transitions:
            new = sm.transitions[self._n_transitions:]
            self._n_transitions = n
            for t in new:
                if t in (4, 16):
                    # Enable operation: clear internal set points, start from the joint.
                    self.demand = Demand(self.position)
                    self.hold_position = None
                    self.parked = False
                    self.servo.reset()
                elif t == 15:
                    self.fault_codes.clear()
                    self.error_code = 0
                    if self.fault_reset_hook is not None:
                        self.fault_reset_hook()
                for m in self._all_modes:
                    m.transition(t)
        self.segments.after_transitions()

    def _switch_mode(self) -> None:
        self.segments.switched()  # (first: a running move ends from the demand it had)
        self.mode = self.mode_requested
        self.active = self.modes[self.mode]
        self.demand = Demand(self.position)
        self.in_window_since_us = None  # each mode times its position window afresh
        self.parked = False
        for m in self._all_modes:
            if m is not self.segments:
                m.switched()

    def _follow_stop_ramp(self, ramp: StopRamp) -> bool:
        """One tick of a stop; True once the ramp has ended and the joint stands still (or the
        stop timeout 0x2611 has run out, so that a stop can never hang a transition)."""
        prm, d = self.params, self.demand
        if self._stop_started_us is None or self._stop_ramp_kind is not ramp:
            # A new stop starts from the demand as it is (not from the measured position,
            # which would drop the torque that holds a loaded axis and make it sag).
            self._stop_started_us = self.now_us
            self._stop_ramp_kind = ramp
            if ramp in (StopRamp.CURRENT_LIMIT, StopRamp.VOLTAGE_LIMIT):
                d.position = self.position  # to be held from here: the servo brakes as hard
                #                             as its torque limit allows, then holds
        if ramp in (StopRamp.SLOW_DOWN, StopRamp.QUICK_STOP):
            decel = (prm.profile_deceleration if ramp is StopRamp.SLOW_DOWN
                     else prm.quick_stop_deceleration)
            done = ramp_to_standstill(d, decel, self.dt)
        else:  # hold, current / voltage limit: hold where the stop began
            d.velocity = 0.0
            done = True
        standstill = abs(self.velocity) <= prm.standstill_velocity
        timed_out = self.now_us - self._stop_started_us >= prm.stop_timeout_us
        return bool(done and (standstill or timed_out))

    def _limit(self, s: float, v: float) -> tuple[float, float]:
        """The servo's set point from the demand: software limits, then the swing-time tracks.

        The generator's own demand is left alone (it keeps its motion state); the velocity
        demand is scaled by the slope of the deflection so the damping term does not push the
        joint on into the track.
        """
        prm = self.params
        if s < prm.sw_min:
            s, v, self.internal_limit = prm.sw_min, 0.0, True
        elif s > prm.sw_max:
            s, v, self.internal_limit = prm.sw_max, 0.0, True
        tr = prm.tracks
        if tr is not None and (s > tr.w2 or s < tr.w1):
            self.internal_limit = True
            w, d = (tr.w2, tr.l2 - tr.w2) if s > tr.w2 else (tr.w1, tr.l1 - tr.w1)
            slope = d * d / (d + (s - w)) ** 2
            return tr.clamp(s), v * slope
        return s, v

    def _following_error_out(self) -> None:
        """The following error is outside 0x6065: bit 13 now, the fault once it has stayed
        out for 0x6066 (CiA 402)."""
        self.following_error_flag = True
        if self._fe_since_us is None:
            self._fe_since_us = self.now_us
        elif self.now_us - self._fe_since_us >= self.params.following_error_timeout_us:
            self._fe_since_us = None
            self.raise_fault(EMCY_FOLLOWING_ERROR)


__all__ = ["EMCY_FOLLOWING_ERROR", "SEG_CLEAR", "SEG_START", "SEG_STOP", "Drive",
           "DriveParams", "DriveRefusalError", "JointStatus"]
