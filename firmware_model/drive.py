"""The drive application of one axis: CiA 402 state machine, modes, brake, servo and safety.

This is the firmware's control side, below the CANopen services and above the joint port. It
knows nothing of frames or of the object dictionary: the node (``node.py``) binds objects to the
attributes and methods here. All quantities inside are the joint's SI units; the node converts
from the bus's counts (0x2010:01 counts per unit) at the edge.

Per servo tick (:meth:`Drive.step`): read the port, take a pending mode switch, decide the
brake, work out the demand (stop ramp, brake-release hold, halt, or the mode's set point),
deflect it by the software limits and the swing-time warning tracks, run the servo law, check
the following error, write torque and brake to the port, and advance the state machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntFlag

from firmware_model.brake import Brake
from firmware_model.cia402 import (
    BRAKE_RELEASED_STATES,
    CW_HALT,
    Command,
    OptionCodes,
    PowerStateMachine,
    State,
    StopRamp,
)
from firmware_model.drive_profile import (
    FULL_PROFILE,
    MODE_CSP,
    MODE_NONE,
    MODE_PROFILE_POSITION,
    MODE_SEGMENT_TABLE,
    DriveProfile,
)
from firmware_model.port import JointPort
from firmware_model.profile import Demand, profile_step, ramp_to_standstill
from firmware_model.segments import (
    InertiaControl,
    InertiaSegment,
    LocationSegment,
    SegmentFollower,
)
from firmware_model.servo import ServoLaw
from firmware_model.swing_time import WarningTracks

SUPPORTED_MODES = FULL_PROFILE.modes  # the full profile's; a drive takes its profile's

EMCY_FOLLOWING_ERROR = 0x8611

# 0x605D halt option code -> ramp (1 slow down, 2 quick stop, 3 current, 4 voltage limit)
HALT_RAMPS = {1: StopRamp.SLOW_DOWN, 2: StopRamp.QUICK_STOP, 3: StopRamp.CURRENT_LIMIT,
              4: StopRamp.VOLTAGE_LIMIT}

SEG_START = 0x0001
SEG_STOP = 0x0002
SEG_CLEAR = 0x0004


class JointStatus(IntFlag):
    """Per-joint status of the seed's device (0x2310)."""

    STARTED = 0x01
    RUNNING = 0x02
    TERMINATED = 0x04
    ERROR = 0x08
    STOPPED = 0x10


class DriveRefusalError(Exception):
    """A request the drive cannot take in its present state (SDO abort 0x08000022)."""


@dataclass
class DriveParams:
    """Configuration the drive works from, in SI units (the node converts from the OD)."""

    counts_per_unit: float = 1e6
    tau_max: float = 30.0  # N m (0x6072 per mille x 0x6076 rated torque)
    rated_torque: float = 10.0  # N m
    following_error_window: float = 0.2  # unit; math.inf when 0x6065 = 0xFFFFFFFF
    following_error_timeout_us: int = 50_000
    position_window: float = 0.002
    position_window_time_us: int = 10_000
    profile_velocity: float = 1.0
    profile_acceleration: float = 2.0
    profile_deceleration: float = 2.0
    quick_stop_deceleration: float = 8.0
    sw_min: float = -math.inf
    sw_max: float = math.inf
    # None: no warning tracks (a profile without them)
    tracks: WarningTracks | None = field(
        default_factory=lambda: WarningTracks(-3.0, -2.8, 2.8, 3.0))
    standstill_velocity: float = 0.002
    stop_timeout_us: int = 2_000_000
    halt_option: int = 1
    interpolation_period_us: int = 10_000
    segment_capacity: int = 64


class Drive:
    """One axis of a CiA 402 servo drive."""

    def __init__(self, port: JointPort, servo_period_us: int = 1000,
                 params: DriveParams | None = None,
                 profile: DriveProfile = FULL_PROFILE) -> None:
        self.port = port
        self.profile = profile
        self._brake_open_mask = profile.brake_open_mask
        self._csp_target_reached = profile.csp_target_reached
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
        self.torque_offset = 0.0  # N m (0x60B2)
        # state
        self.mode = MODE_NONE
        self.position = 0.0
        self.velocity = 0.0
        self.torque = 0.0
        self.demand = Demand(0.0)
        self.set_point = 0.0  # the servo's position set point: demand after limits (0x6062)
        self.hold_position: float | None = None
        self.halted = False
        self.internal_limit = False
        self.following_error = 0.0
        self._fe_since_us: int | None = None
        self.following_error_flag = False
        self.fault_codes: list[int] = []  # faults raised since the last reset, newest last
        self.error_code = 0  # 0x603F
        self.simulated_fault = 0  # 0x2700: a persistent fault cause while non-zero
        self._stop_started_us: int | None = None
        self._in_window_since_us: int | None = None
        self.target_reached = False
        # profile position
        self._pp_target: float | None = None
        self._pp_next: float | None = None
        self.setpoint_ack = False
        # cyclic synchronous position: linear interpolation between SYNC targets
        self._csp_from = 0.0
        self._csp_to = 0.0
        self._csp_v0 = 0.0  # demand velocity where the present interpolation began
        self._csp_c = (0.0, 0.0, 0.0, 0.0)  # cubic in s: c3, c2, c1, c0
        self._csp_T = 0.01
        self._csp_elapsed_us = 0
        self._csp_valid = False
        # segment-table mode
        self.location_table: tuple[LocationSegment, ...] = ()
        self.inertia_table: tuple[InertiaSegment, ...] = ()
        self.follower: SegmentFollower | None = None
        self.joint_status = JointStatus(0)
        self.segment_armed = False
        self.segment_stopping = False
        self.parked = False  # brake closed by the drive itself after a segment move ended
        self.then_tag = 0
        self.resting_point = 0.0
        self.inertia_control = 0
        self.emcy_hook = None  # set by the node: callable(code) for faults
        self.fault_reset_hook = None  # set by the node: callable() after transition 15
        self._n_transitions = len(self.sm.transitions)

    # ---- bus-side inputs ---------------------------------------------------------------------
    def write_controlword(self, cw: int) -> None:
        self._fast = False
        self.halted = bool(cw & CW_HALT)
        prev_bit4 = self._last_cw_bit4
        self._last_cw_bit4 = bool(cw & 0x10)
        self.sm.controlword(cw, fault_persists=self.simulated_fault != 0)
        self._after_transitions()
        if self.mode == MODE_PROFILE_POSITION and self.sm.state == State.OPERATION_ENABLED:
            if cw & 0x10 and not prev_bit4:
                self._pp_new_setpoint(cw)
            elif not cw & 0x10:
                self.setpoint_ack = False

    _last_cw_bit4 = False

    def request_mode(self, mode: int) -> None:
        self._fast = False
        if mode not in self.profile.modes:
            raise ValueError(f"mode of operation {mode} is not supported")
        self.mode_requested = mode

    def set_target_position(self, value_units: float) -> None:
        self.target_position = value_units

    def on_sync(self) -> None:
        """SYNC received (after the synchronous RPDOs have been applied)."""
        if self.mode == MODE_CSP:
            if self._csp_valid:  # continue from the demand as it is: C1 across SYNCs
                self._csp_from, self._csp_v0 = self.demand.position, self.demand.velocity
            else:
                self._csp_from, self._csp_v0 = self.position, 0.0
            self._csp_to = self.target_position
            self._csp_elapsed_us = 0
            self._csp_valid = True
            # the cubic's coefficients in s = t / T, once per SYNC (the ticks only evaluate)
            T = max(self.params.interpolation_period_us, self.dt_us) * 1e-6
            p0, p1, m0 = self._csp_from, self._csp_to, self._csp_v0 * T
            m1 = p1 - p0
            self._csp_c = (2 * p0 + m0 - 2 * p1 + m1, -3 * p0 - 2 * m0 + 3 * p1 - m1, m0, p0)
            self._csp_T = T
        if self.segment_armed and self.brake.is_open and self._running_enabled():
            self._start_segments()

    def segment_control(self, value: int) -> None:
        """0x2300 written: bit 0 start (on the next SYNC), bit 1 stop, bit 2 clear tables.

        The whole word is checked before any of it acts, so a refused word changes nothing.
        """
        self._fast = False
        busy = self.follower is not None or self.segment_armed
        if value & ~(SEG_START | SEG_STOP | SEG_CLEAR):
            raise ValueError(f"segment control 0x{value:04X} has undefined bits")
        if value & SEG_START and value & (SEG_STOP | SEG_CLEAR):
            raise ValueError("segment control: start cannot be combined with stop or clear")
        if value & SEG_CLEAR and busy and not value & SEG_STOP:
            raise DriveRefusalError("cannot clear tables while a segment move is running")
        if value & SEG_START:
            if self.sm.state != State.OPERATION_ENABLED or self.sm.pending is not None:
                raise DriveRefusalError("segment start needs Operation enabled")
            if self.mode != MODE_SEGMENT_TABLE:
                raise DriveRefusalError("segment start needs the segment-table mode (-1)")
            if not self.location_table:
                raise DriveRefusalError("no location table loaded")
            if busy:
                raise DriveRefusalError("a segment move is already running")
        if value & SEG_STOP and busy:
            self.segment_armed = False
            self._stop_segments(JointStatus.STOPPED)
        if value & SEG_CLEAR:
            self.location_table = ()
            self.inertia_table = ()
        if value & SEG_START:
            self.segment_armed = True
            self.parked = False  # release the brake now; the move starts on the SYNC after
            self.joint_status = JointStatus(0)

    def load_location_table(self, table: tuple[LocationSegment, ...]) -> None:
        if self.follower is not None or self.segment_armed:
            raise DriveRefusalError("cannot replace a table while a segment move is running")
        self.location_table = table

    def load_inertia_table(self, table: tuple[InertiaSegment, ...]) -> None:
        if self.follower is not None or self.segment_armed:
            raise DriveRefusalError("cannot replace a table while a segment move is running")
        self.inertia_table = table

    def raise_fault(self, code: int) -> None:
        """A fault signal (transition 13) with its EMCY error code. A further fault while
        already faulted is still recorded and reported (EMCY), without a transition."""
        self._fast = False
        self.fault_codes.append(code)
        self.error_code = code
        if self.faulted:
            if self.emcy_hook is not None:
                self.emcy_hook(code)
            return
        if self.follower is not None or self.segment_armed:
            self.segment_armed = False
            self._stop_segments(JointStatus.ERROR)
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

    def local_command(self, cmd: Command) -> None:
        """A command from the drive itself (a 0x6007 reaction, the rack shutting down)."""
        self._fast = False
        self.sm.command(cmd)
        self._after_transitions()

    @property
    def faulted(self) -> bool:
        return self.sm.state in (State.FAULT_REACTION_ACTIVE, State.FAULT)

    # ---- the servo tick -------------------------------------------------------------------------
    def step(self) -> None:
        if self._fast:
            self._step_csp_steady()
            return
        self._step()
        sm = self.sm
        # Steady cyclic synchronous position (the common case on a real bus): nothing but the
        # set point changes from tick to tick, so the next ticks can take the short path.
        # Every input that could change that (controlword, fault, mode, local command) clears
        # the flag before the next tick.
        self._fast = (self.mode == MODE_CSP and self.mode_requested == MODE_CSP
                      and sm.state == State.OPERATION_ENABLED and sm.pending is None
                      and self.brake.is_open and not self.halted and not self.parked
                      and self.follower is None and self._stop_started_us is None
                      and self.hold_position is None)

    _fast = False

    def _step_csp_steady(self) -> None:
        """The servo tick of steady CSP: the same as the general path would do, less the
        checks that cannot change while the drive stays in it."""
        prm = self.params
        self.now_us += self.dt_us
        p = self.position = self.port.position()
        v = self.velocity = self.port.velocity()
        d = self.demand
        if self._csp_valid:
            self._csp_interpolate(d)
        self.internal_limit = False
        sp, sv = self._limit(d.position, d.velocity)
        self.set_point = sp
        fe = sp - p
        self.following_error = fe
        tau = self.servo.torque(sp, sv, p, v, self.torque_offset, prm.tau_max, self.dt)
        if self.servo.saturated:
            self.internal_limit = True
        self.torque = tau
        self.port.set_torque(tau)
        self._check_following_error(fe)  # a fault here clears the fast path
        self._update_target_reached(p, v)

    def _step(self) -> None:
        dt, dt_us, prm = self.dt, self.dt_us, self.params
        self.now_us += dt_us
        p = self.position = self.port.position()
        v = self.velocity = self.port.velocity()

        if self.mode_requested != self.mode:
            self._switch_mode()

        sm = self.sm
        release = sm.brake_release_allowed and not self.parked
        brake = self.brake
        brake.command(release)
        brake.advance(dt_us)

        stopped = False
        tau_ff = 0.0
        ramp = sm.stop_ramp
        servo_on = sm.state in BRAKE_RELEASED_STATES and ramp is not StopRamp.NONE
        if not (servo_on and (ramp is not None or self.halted)):
            self._stop_started_us = None  # no stop in progress: the next one starts afresh
        self.internal_limit = self._pp_limited and self.mode == MODE_PROFILE_POSITION
        d = self.demand
        if not servo_on:
            d.position, d.velocity = p, 0.0
            self.servo.reset()
            stopped = abs(v) <= prm.standstill_velocity
        else:
            if ramp is not None:
                stopped = self._follow_stop_ramp(ramp)
            elif self.parked or not self.brake.is_open:
                # Brake releasing (hold where we are; set points are not followed yet), or
                # closing/closed after a segment move ended (hold until it has closed).
                if self.hold_position is None:
                    self.hold_position = p
                d.position, d.velocity = self.hold_position, 0.0
                if self.parked and self.brake.is_closed:
                    servo_on = False
            elif self.halted:
                stopped = self._follow_stop_ramp(HALT_RAMPS[prm.halt_option])
                if self.follower is not None:
                    if not self.segment_stopping:
                        self._stop_segments(JointStatus.STOPPED)
                    if stopped:  # the halted move is over: park as after any stop
                        self.follower = None
                        self.segment_stopping = False
                        self._park()
            else:
                self.hold_position = None
                tau_ff, servo_on = self._mode_demand(v)
        sp, sv = self._limit(d.position, d.velocity)
        self.set_point = sp

        if servo_on:
            fe = sp - p
            self.following_error = fe
            tau = self.servo.torque(sp, sv, p, v, tau_ff, prm.tau_max, dt)
            if self.servo.saturated:
                self.internal_limit = True
            self._check_following_error(fe)
        else:
            self.following_error = 0.0
            self._fe_since_us = None
            self.following_error_flag = False
            # no position control: only a segment's FORCE feed-forward (from _mode_demand, so
            # with the drive function on) is not 0 here
            tau = max(-prm.tau_max, min(prm.tau_max, tau_ff))
            self.servo.reset()
        self.torque = tau
        self.port.set_torque(tau)
        engaged = brake.engaged_command
        if engaged is not self._brake_out:
            self._brake_out = engaged
            self.port.set_brake(engaged)

        self._update_segments_after_step(p, v)  # (first: bit 10 in mode -1 is its TERMINATED)
        self._update_target_reached(p, v)
        sm.update(stopped, self.brake.is_closed)
        self._after_transitions()

    # ---- statusword ---------------------------------------------------------------------------
    @property
    def statusword(self) -> int:
        sw = self.sm.statusword_state_bits
        if self.remote:
            sw |= 0x0200
        if self.target_reached:
            sw |= 0x0400
        if self.internal_limit:
            sw |= 0x0800
        if self.mode == MODE_PROFILE_POSITION:
            if self.setpoint_ack:
                sw |= 0x1000
            if self.following_error_flag:
                sw |= 0x2000
        elif self.mode == MODE_CSP:
            if self._following_command():
                sw |= 0x1000
            if self.following_error_flag:
                sw |= 0x2000
        elif self.mode == MODE_SEGMENT_TABLE:
            if self.joint_status & JointStatus.RUNNING:
                sw |= 0x1000
            if self.following_error_flag:
                sw |= 0x2000
        if self.brake.is_open:
            sw |= self._brake_open_mask  # manufacturer-specific (full profile: bit 14)
        return sw

    def _following_command(self) -> bool:
        return (self.sm.state == State.OPERATION_ENABLED and self.sm.pending is None
                and self.brake.is_open and not self.halted)

    # ---- internals ----------------------------------------------------------------------------
    def _running_enabled(self) -> bool:
        return self.sm.state == State.OPERATION_ENABLED and self.sm.pending is None \
            and not self.halted

    def _after_transitions(self) -> None:
        n = len(self.sm.transitions)
        new = self.sm.transitions[self._n_transitions:] if n != self._n_transitions else ()
        self._n_transitions = n
        for t in new:
            if t in (4, 16):
                # Enable operation: clear internal set points, start from where the joint is.
                self.demand = Demand(self.position)
                self.hold_position = None
                self._pp_target = self._pp_next = None
                self.setpoint_ack = False
                self._csp_valid = False
                self.segment_armed = False
                self.follower = None
                self.segment_stopping = False
                self.parked = False
                self.servo.reset()
            elif t == 11 and (self.follower is not None or self.segment_armed):
                self.segment_armed = False
                self._stop_segments(JointStatus.STOPPED)
            if t in (5, 8, 9, 11, 13):
                self.setpoint_ack = False  # leaving Operation enabled
            if t == 15:
                self.fault_codes.clear()
                self.error_code = 0
                if self.fault_reset_hook is not None:
                    self.fault_reset_hook()
        if not (self.follower is not None or self.segment_armed):
            return
        leaving = self.sm.state not in BRAKE_RELEASED_STATES or (
            self.sm.pending is not None and not self.segment_stopping)
        if leaving:
            self.segment_armed = False
            self._stop_segments(JointStatus.STOPPED)

    def _switch_mode(self) -> None:
        if self.follower is not None or self.segment_armed:
            self.segment_armed = False
            self._stop_segments(JointStatus.STOPPED)
        self.mode = self.mode_requested
        self.demand = Demand(self.position)
        self._in_window_since_us = None  # each mode times its position window afresh
        self._pp_target = self._pp_next = None
        self.setpoint_ack = False
        self._csp_valid = False
        self.parked = False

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

    def _mode_demand(self, v: float) -> tuple[float, bool]:
        """Demand for the active mode; returns (torque feed-forward, servo on)."""
        d, prm = self.demand, self.params
        mode = self.mode
        if mode == MODE_CSP:
            if self._csp_valid:
                self._csp_interpolate(d)
            return self.torque_offset, True
        if mode == MODE_PROFILE_POSITION:
            if self._pp_target is not None:
                arrived = profile_step(d, self._pp_target, prm.profile_velocity,
                                       prm.profile_acceleration, prm.profile_deceleration,
                                       self.dt)
                if arrived:
                    self._pp_target, self._pp_next = self._pp_next, None
            return 0.0, True
        if mode == MODE_SEGMENT_TABLE and self.follower is not None:
            f = self.follower
            if self.segment_stopping:
                done = ramp_to_standstill(d, prm.quick_stop_deceleration, self.dt)
                timed_out = self.now_us - self._seg_stop_since_us >= prm.stop_timeout_us
                if (done and abs(v) <= prm.standstill_velocity) or timed_out:
                    self.segment_stopping = False
                    self.follower = None
                    self._park()
                return 0.0, True
            f.advance(self.dt_us)
            if f.then_reached:
                self.then_tag = f.then_reached[-1]
                f.then_reached.clear()
            s = f.sample()
            d.position, d.velocity = s.position, s.velocity
            self.inertia_control = int(s.control)
            if s.control == InertiaControl.FREE:
                return 0.0, False
            if s.control == InertiaControl.FORCE:
                return s.gravity, False
            if s.control == InertiaControl.NODRIVE:
                return 0.0, True
            return s.inertia * s.acceleration + s.gravity, True
        d.velocity = 0.0  # no mode, or nothing to follow: hold
        return 0.0, True

    def _csp_interpolate(self, d: Demand) -> None:
        """Cubic (Hermite) interpolation from the present demand to the target latched at
        SYNC over the interpolation period 0x60C2: it starts with the demand's velocity and
        ends with the slope of this step, so position and velocity demand are continuous
        across SYNCs (a linear interpolation would step the velocity demand every period and
        kick the servo's damping term). Reached, the target is held."""
        T_us = max(self.params.interpolation_period_us, self.dt_us)
        self._csp_elapsed_us = e = self._csp_elapsed_us + self.dt_us
        if e > T_us:  # the next SYNC is late: hold the target (at e == T it is just reached,
            #           with this step's velocity, as the next interpolation begins)
            d.position, d.velocity = self._csp_to, 0.0
            self._csp_elapsed_us = T_us + self.dt_us
            return
        T = self._csp_T
        s = e / T_us
        c3, c2, c1, c0 = self._csp_c
        # exactly the target at the end (the polynomial would round next to it, and a joint
        # at rest would look as if it were still moving)
        d.position = self._csp_to if e == T_us else ((c3 * s + c2) * s + c1) * s + c0
        d.velocity = ((3 * c3 * s + 2 * c2) * s + c1) / T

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

    def _check_following_error(self, fe: float) -> None:
        prm = self.params
        if abs(fe) > prm.following_error_window:
            self.following_error_flag = True
            if self._fe_since_us is None:
                self._fe_since_us = self.now_us
            elif self.now_us - self._fe_since_us >= prm.following_error_timeout_us:
                self._fe_since_us = None
                self.raise_fault(EMCY_FOLLOWING_ERROR)
        else:
            self.following_error_flag = False
            self._fe_since_us = None

    def _update_target_reached(self, p: float, v: float) -> None:
        prm = self.params
        if self.sm.state != State.OPERATION_ENABLED:
            self.target_reached = False
            self._in_window_since_us = None
            return
        if self.mode == MODE_CSP and not self._csp_target_reached:
            self.target_reached = False  # CiA 402 defines bit 10 for the profile modes only
            self._in_window_since_us = None
            return
        if self.halted:
            self.target_reached = abs(v) <= prm.standstill_velocity
            return
        if self.mode == MODE_SEGMENT_TABLE:
            self.target_reached = bool(self.joint_status & JointStatus.TERMINATED)
            return
        if self.mode == MODE_PROFILE_POSITION:
            # while a target is pending the joint is on its way; once none is, the demand
            # rests on the last one
            goal = self.demand.position
            moving = self._pp_target is not None
        elif self.mode == MODE_CSP:
            # the set point the drive may reach (a target in a warning track is deflected;
            # bit 11 says so): reached when the joint is there and the interpolation is done
            goal = self.set_point
            interpolating = self._csp_elapsed_us < self.params.interpolation_period_us
            moving = self._csp_valid and interpolating and self._csp_to != self._csp_from
        else:
            self.target_reached = False
            return
        if not moving and abs(goal - p) <= prm.position_window:
            if self._in_window_since_us is None:
                self._in_window_since_us = self.now_us
            self.target_reached = (self.now_us - self._in_window_since_us
                                   >= prm.position_window_time_us)
        else:
            self._in_window_since_us = None
            self.target_reached = False

    def _pp_new_setpoint(self, cw: int) -> None:
        target = self.target_position
        if cw & 0x40:  # relative
            base = self._pp_target if self._pp_target is not None else self.demand.position
            target = base + target
        # The target itself is limited (software limits, and never beyond L1/L2), so that the
        # generator does not run on outside the range while the set point is clamped.
        prm = self.params
        lo, hi = prm.sw_min, prm.sw_max
        if prm.tracks is not None:
            lo, hi = max(lo, prm.tracks.l1), min(hi, prm.tracks.l2)
        self._pp_limited = not lo <= target <= hi
        target = min(max(target, lo), hi)
        if self._pp_target is None or cw & 0x20:  # idle, or change set immediately
            self._pp_target, self._pp_next = target, None
        else:
            self._pp_next = target
        self.setpoint_ack = True

    # ---- segment moves --------------------------------------------------------------------------
    def _start_segments(self) -> None:
        self.segment_armed = False
        self.follower = SegmentFollower(self.location_table, self.inertia_table)
        self.joint_status = JointStatus.STARTED | JointStatus.RUNNING
        self.then_tag = 0
        self.demand = Demand(self.position)

    def _stop_segments(self, why: JointStatus) -> None:
        """End a segment move early: STOPPED (someone stopped it) or ERROR (a fault)."""
        status = self.joint_status & ~JointStatus.RUNNING
        self.joint_status = status | why
        enabled = self.sm.state == State.OPERATION_ENABLED and self.sm.pending is None
        if why == JointStatus.STOPPED and enabled and self.follower is not None:
            # Stop command or halt in Operation enabled: ramp down, then park the brake.
            self.segment_stopping = True
            self._seg_stop_since_us = self.now_us
            self.demand.velocity = self.velocity
            return
        self.follower = None
        self.segment_stopping = False

    def _update_segments_after_step(self, p: float, v: float) -> None:
        f = self.follower
        if f is None or not f.finished or self.segment_stopping:
            return
        prm = self.params
        if self.joint_status & JointStatus.RUNNING:
            self.joint_status &= ~JointStatus.RUNNING
            self._in_window_since_us = None
            self._settle_since_us = self.now_us
        settled = abs(f.end_position - p) <= prm.position_window \
            and abs(v) <= prm.standstill_velocity
        if settled:
            if self._in_window_since_us is None:
                self._in_window_since_us = self.now_us
            if self.now_us - self._in_window_since_us >= prm.position_window_time_us:
                self.joint_status |= JointStatus.TERMINATED
                self.follower = None
                self._park()
        else:
            self._in_window_since_us = None
            if self.now_us - self._settle_since_us >= prm.stop_timeout_us:
                self.joint_status |= JointStatus.ERROR  # could not settle on the target
                self.follower = None
                self._park()

    _settle_since_us = 0
    _brake_out: bool | None = None  # the brake output last written to the port
    _pp_limited = False  # the present profile-position target was limited (bit 11)
    _stop_ramp_kind: StopRamp | None = None
    _seg_stop_since_us = 0

    def _park(self) -> None:
        """Motors stopped, brakes applied, resting point determined (the seed's termination)."""
        self.parked = True
        self.hold_position = self.position
        self.resting_point = self.position
