"""The seed's segment-table mode (-1, manufacturer-specific): a whole move from loaded tables.

The master loads a location table (0x2100) and an inertia table (0x2200), then writes 0x2300
bit 0 (start): the move begins on the next SYNC with the brake open in Operation enabled, and
the drive follows the tables by itself (the seed's servo level), reporting the segment
(0x2311/0x2315), the last THEN tag passed (0x2312) and the joint status (0x2310: STARTED,
RUNNING, then TERMINATED once settled within 0x6067 for 0x6068, or STOPPED / ERROR). At the end
the drive parks: it applies its brake and records the resting point (0x2313), as the seed's
termination did. A stop (0x2300 bit 1, halt, quick stop, disable) ends the move STOPPED, a
fault ERROR. Bit 12: RUNNING; bit 10: TERMINATED (or standstill with halt set).
"""

from __future__ import annotations

from enum import IntFlag
from typing import TYPE_CHECKING, Final

from firmware_model.cia402 import BRAKE_RELEASED_STATES
from firmware_model.modes import BIT_FOLLOWING_ERROR, BIT_SETPOINT_ACK, OperationMode
from firmware_model.profile import Demand, ramp_to_standstill
from firmware_model.segments import (
    InertiaControl,
    InertiaSegment,
    LocationSegment,
    SegmentFollower,
)

if TYPE_CHECKING:
    from firmware_model.drive import Drive

SEG_START: Final = 0x0001
SEG_STOP: Final = 0x0002
SEG_CLEAR: Final = 0x0004


class JointStatus(IntFlag):
    """Per-joint status of the seed's device (0x2310)."""

    STARTED = 0x01
    RUNNING = 0x02
    TERMINATED = 0x04
    ERROR = 0x08
    STOPPED = 0x10


# as module constants: an Enum class attribute look-up costs ~0.1 us, and these are per tick
_RUNNING, _TERMINATED = JointStatus.RUNNING, JointStatus.TERMINATED
_FREE, _FORCE, _NODRIVE = InertiaControl.FREE, InertiaControl.FORCE, InertiaControl.NODRIVE


class DriveRefusalError(Exception):
    """A request the drive cannot take in its present state (SDO abort 0x08000022)."""


class SegmentTable(OperationMode):
    code = -1

    def __init__(self, drive: Drive) -> None:
        super().__init__(drive)
        self.location_table: tuple[LocationSegment, ...] = ()
        self.inertia_table: tuple[InertiaSegment, ...] = ()
        self.follower: SegmentFollower | None = None
        self.joint_status = JointStatus(0)
        self.armed = False  # started, waiting for its SYNC
        self.stopping = False  # stopped while moving: ramping down before it parks
        self.then_tag = 0
        self.resting_point = 0.0
        self.inertia_control = 0
        self._settle_since_us = 0
        self._stop_since_us = 0

    @property
    def busy(self) -> bool:
        """A move is armed or running (a stop, a fault or a mode switch ends it)."""
        return self.follower is not None or self.armed

    # ---- commands ---------------------------------------------------------------------------
    def control(self, value: int) -> None:
        """0x2300 written: bit 0 start (on the next SYNC), bit 1 stop, bit 2 clear tables.

        The whole word is checked before any of it acts, so a refused word changes nothing.
        """
        d = self.drive
        busy = self.busy
        if value & ~(SEG_START | SEG_STOP | SEG_CLEAR):
            raise ValueError(f"segment control 0x{value:04X} has undefined bits")
        if value & SEG_START and value & (SEG_STOP | SEG_CLEAR):
            raise ValueError("segment control: start cannot be combined with stop or clear")
        if value & SEG_CLEAR and busy and not value & SEG_STOP:
            raise DriveRefusalError("cannot clear tables while a segment move is running")
        if value & SEG_START:
            if not d.operation_enabled or d.sm.pending is not None:
                raise DriveRefusalError("segment start needs Operation enabled")
            if d.mode != self.code:
                raise DriveRefusalError("segment start needs the segment-table mode (-1)")
            if not self.location_table:
                raise DriveRefusalError("no location table loaded")
            if busy:
                raise DriveRefusalError("a segment move is already running")
        if value & SEG_STOP and busy:
            self.stop(JointStatus.STOPPED)
        if value & SEG_CLEAR:
            self.location_table = ()
            self.inertia_table = ()
        if value & SEG_START:
            self.armed = True
            d.parked = False  # release the brake now; the move starts on the SYNC after
            self.joint_status = JointStatus(0)

    def load_location_table(self, table: tuple[LocationSegment, ...]) -> None:
        if self.busy:
            raise DriveRefusalError("cannot replace a table while a segment move is running")
        self.location_table = table

    def load_inertia_table(self, table: tuple[InertiaSegment, ...]) -> None:
        if self.busy:
            raise DriveRefusalError("cannot replace a table while a segment move is running")
        self.inertia_table = table

    def stop(self, why: JointStatus) -> None:
        """End a segment move early: STOPPED (someone stopped it) or ERROR (a fault)."""
        self.armed = False
        d = self.drive
        self.joint_status = (self.joint_status & ~JointStatus.RUNNING) | why
        enabled = d.operation_enabled and d.sm.pending is None
        if why == JointStatus.STOPPED and enabled and self.follower is not None:
            # Stop command or halt in Operation enabled: ramp down, then park the brake.
            self.stopping = True
            self._stop_since_us = d.now_us
            d.demand.velocity = d.velocity
            return
        self.follower = None
        self.stopping = False

    # ---- the mode ---------------------------------------------------------------------------
    def on_sync(self) -> None:
        d = self.drive
        # (not while a mode switch is pending: the switch at the next tick would end the move
        # it started, leaving a follower no mode runs)
        if self.armed and d.brake.is_open and d.operation_enabled and d.sm.pending is None \
                and not d.halted and d.mode_requested == d.mode:
            self.armed = False
            self.follower = SegmentFollower(self.location_table, self.inertia_table)
            self.joint_status = JointStatus.STARTED | JointStatus.RUNNING
            self.then_tag = 0
            d.demand = Demand(d.position)

    def demand(self, v: float) -> tuple[float, bool]:
        f = self.follower
        d = self.drive
        dem = d.demand
        if f is None:
            dem.velocity = 0.0  # nothing to follow: hold
            return 0.0, True
        prm = d.params
        if self.stopping:
            done = ramp_to_standstill(dem, prm.quick_stop_deceleration, d.dt)
            timed_out = d.now_us - self._stop_since_us >= prm.stop_timeout_us
            if (done and abs(v) <= prm.standstill_velocity) or timed_out:
                self.stopping = False
                self.follower = None
                self._park()
            return 0.0, True
        f.advance(d.dt_us)
        if f.then_reached:
            self.then_tag = f.then_reached[-1]
            f.then_reached.clear()
        s = f.sample()
        dem.position, dem.velocity = s.position, s.velocity
        self.inertia_control = int(s.control)
        control = s.control
        if control == _FREE:
            return 0.0, False
        if control == _FORCE:
            return s.gravity, False
        if control == _NODRIVE:
            return 0.0, True
        return s.inertia * s.acceleration + s.gravity, True

    def status_bits(self) -> int:
        return (BIT_SETPOINT_ACK if self.joint_status & _RUNNING else 0) | \
            (BIT_FOLLOWING_ERROR if self.drive.following_error_flag else 0)

    def target_reached(self, p: float, v: float) -> bool:
        d = self.drive
        if d.halted:
            return abs(v) <= d.params.standstill_velocity
        return bool(self.joint_status & _TERMINATED)

    def halted_step(self, stopped: bool) -> None:
        """A tick with halt set (the drive calls it in any mode, as it does after_step): a
        running move ends STOPPED and parks once the halt ramp has stopped the joint."""
        if self.follower is not None:
            if not self.stopping:
                self.stop(JointStatus.STOPPED)
            if stopped:  # the halted move is over: park as after any stop
                self.follower = None
                self.stopping = False
                self._park()

    def after_step(self, p: float, v: float) -> None:
        """End of a tick with a move (the drive calls it in any mode), before bit 10: the
        table's end, then settling to TERMINATED (or ERROR once 0x2611 runs out)."""
        f = self.follower
        if f is None or not f.finished or self.stopping:
            return
        d = self.drive
        prm = d.params
        if self.joint_status & JointStatus.RUNNING:
            self.joint_status &= ~JointStatus.RUNNING
            d.in_window_since_us = None
            self._settle_since_us = d.now_us
        settled = abs(f.end_position - p) <= prm.position_window \
            and abs(v) <= prm.standstill_velocity
        if settled:
            if d.in_window_since_us is None:
                d.in_window_since_us = d.now_us
            if d.now_us - d.in_window_since_us >= prm.position_window_time_us:
                self.joint_status |= JointStatus.TERMINATED
                self.follower = None
                self._park()
        else:
            d.in_window_since_us = None
            if d.now_us - self._settle_since_us >= prm.stop_timeout_us:
                self.joint_status |= JointStatus.ERROR  # could not settle on the target
                self.follower = None
                self._park()

    def transition(self, number: int) -> None:
        if number in (4, 16):
            self.armed = False
            self.follower = None
            self.stopping = False
        elif number == 11 and self.busy:
            self.stop(JointStatus.STOPPED)

    def after_transitions(self) -> None:
        """The state machine moved: a move cannot outlive Operation enabled (or a stop that
        began in it and that it ramps itself)."""
        if not self.busy:
            return
        sm = self.drive.sm
        if sm.state not in BRAKE_RELEASED_STATES or (sm.pending is not None
                                                     and not self.stopping):
            self.stop(JointStatus.STOPPED)

    def switched(self) -> None:
        if self.busy:
            self.stop(JointStatus.STOPPED)

    def fault(self) -> None:
        if self.busy:
            self.stop(JointStatus.ERROR)

    def _park(self) -> None:
        """Motors stopped, brakes applied, resting point determined (the seed's termination)."""
        d = self.drive
        d.parked = True
        d.hold_position = d.position
        self.resting_point = d.position
