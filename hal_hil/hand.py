"""The host's side of the hand: a CiA 402 drive in profile position opening and closing the
fingers (issue 12 item 6; robot.yaml ``hand:``, docs/connecting-a-drive.md).

The hand's drive is one of the master's drives (``Master.joints`` holds its link, so boot,
configuration, heartbeat watch, EMCY, lost-node and ``Master.stop_drives`` treat it as every
joint: every way out of the host leaves it disabled with its brake closed), but it is not one of
the robot's joints: the language's arm group never moves it. What this module adds is the
hand's actions, each started by a call that returns at once and advanced once per SYNC
(``Master.on_sync``), as the program runtime interprets per SYNC:

* :meth:`Hand.open` moves the fingers to the open limit; done at target reached (statusword bit
  10, CiA 402 profile position);
* :meth:`Hand.close` moves them to the closed limit with the grip force limited by max torque
  0x6072; done at target reached (nothing between the fingers) or once the fingers have stalled
  on what they hold with the grip force reached (:attr:`Hand.holding`);
* :meth:`Hand.center` (AL's CENTER) closes until the fingers meet resistance: done only when
  they stall on an object with the grip force reached; closing on nothing fails.

Profile position as CiA 402 writes it: the target 0x607A goes in RPDO2 (latched by the drive at
the next SYNC), then, after that SYNC, the controlword's new set-point bit 4 with change
immediately (bit 5) in RPDO1; the drive acknowledges with statusword bit 12, the host clears bit
4, and bit 10 says target reached. The grip force is max torque 0x6072 (per mille of the rated
torque 0x6076) in RPDO4, sent with each action; velocity 0x606C and torque actual 0x6077 come in
TPDO2 every SYNC (the stall and the grip force). No SDO while running (a drive whose EDS cannot
map 0x6072 gets it by SDO when an action starts, from the caller, never from a callback).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from typing import TYPE_CHECKING

from hal_hil import cia402, drive_sdo
from hal_hil.clock import HostTimeoutError
from hal_hil.config import HandConfig
from hal_hil.drives import MODE_DISPLAY

if TYPE_CHECKING:
    from hal_hil.master import Master

logger = logging.getLogger(__name__)

MAX_TORQUE = 0x6072
NEW_SETPOINT = 0x0010  # controlword bit 4 (profile position)
CHANGE_IMMEDIATELY = 0x0020  # controlword bit 5
SETPOINT_ACK = cia402.SW_OPERATION_MODE_SPECIFIC  # statusword bit 12 in profile position
FORCE_REACHED = 0.9  # stalled with at least this share of the asked grip force: holding
RESEND_SYNCS = 10  # an enabling controlword unanswered for this many SYNCs is sent again

IDLE, ENABLING, LATCH, SETPOINT, MOVING = range(5)  # an action's phases, in order
PHASE_NAMES = ("idle", "enabling", "target sent", "set point sent", "moving")


class HandError(RuntimeError):
    """An action the hand cannot start, or one that failed (the message says why)."""


class Hand:
    """The hand's drive as the program sees it: actions, their state, width and grip."""

    def __init__(self, master: Master, cfg: HandConfig) -> None:
        self.master = master
        self.cfg = cfg
        self.link = master.joints[cfg.node_id]
        self.who = f"hand {cfg.name} (node {cfg.node_id})"
        self.action: str | None = None  # the last action started: open, close, center
        self.force = cfg.max_force  # the grip force of that action, N
        self.target = cfg.targets[1]
        self._phase = IDLE
        self._done = True
        self._failed: str | None = None
        self._holding = False
        self._deadline_k = 0
        self._phase_k = 0  # the SYNC at which the phase began (or a controlword went out)
        self._cw_state: cia402.State | None = None  # the state an enabling word was sent in
        self._enabled_k: int | None = None  # the SYNC Operation enabled was first seen at
        # stop_drives calls when the action began: one more since ends it (one before it does
        # not: an action may start after a stop, its enabling word ends the master's stopping)
        self._stops_at_start = 0
        period = master.cfg.sync_period_us * 1e-6
        self._period = period
        self._widths: deque[float] = deque(maxlen=max(2, math.ceil(cfg.stall_ms * 1e-3
                                                                       / period) + 1))
        rpdo4 = self.link.layout.rpdos.get("rpdo4")
        self._rpdo4 = rpdo4 if rpdo4 is not None and rpdo4.indices == (MAX_TORQUE,) else None
        master.on_sync.append(self._on_sync)

    # ---- the actions ---------------------------------------------------------------------------
    def open(self, width: float | None = None) -> None:
        """Start opening the fingers to ``width`` m (default: the open limit, inside its
        warning track), with the configured max force."""
        self._start("open", self._width(width, 1), self.cfg.max_force)

    def close(self, force: float | None = None, width: float | None = None) -> None:
        """Start closing to ``width`` m (default: the closed limit) with at most ``force`` N
        (default: the configured max force)."""
        self._start("close", self._width(width, 0), self._checked(force))

    def center(self, force: float) -> None:
        """AL's CENTER: close until the fingers meet resistance, gripping with ``force`` N;
        done when they stall on the object with that force."""
        self._start("center", self.cfg.targets[0], self._checked(force))

    def disable(self) -> None:
        """Disable voltage: the fingers stop and the brake closes (what a held object feels
        then is the brake's, or the self-locking screw's). Ends any action, unfinished."""
        if self._phase != IDLE:
            self._fail(f"{self.who}: {self.action} ended by disable")
        self._holding = False
        self.master.controlword(self.cfg.node_id, cia402.DISABLE_VOLTAGE)

    @property
    def done(self) -> bool:
        """The last action has finished as asked (True before any action)."""
        return self._done

    @property
    def failed(self) -> str | None:
        """Why the last action failed (a fault, a lost drive, a time-out, nothing to center
        on, the host stopping the drives), else None."""
        return self._failed

    @property
    def busy(self) -> bool:
        return self._phase != IDLE

    @property
    def holding(self) -> bool:
        """The fingers stalled on an object with the grip force (a close or center) and the
        drive still holds it: enabled, not closed through."""
        return self._holding

    def width(self) -> float:
        """The fingers' opening, m (position actual 0x6064 of the last TPDO)."""
        return self.link.position

    def grip_force(self) -> float:
        """The squeeze, N, positive closing: torque actual 0x6077 in thousandths of the rated
        torque 0x6076, through the lead screw for a rotary motor (F = 2 pi T / lead). 0 before
        the first TPDO2."""
        t = self.link.torque()
        if t is None:
            return 0.0
        force = t * 2 * math.pi / self.cfg.lead if self.cfg.motor == "rotary" and \
            self.cfg.lead else t
        return -force  # closing is toward smaller widths: a negative force squeezes

    def wait(self, timeout_s: float | None = None) -> None:
        """Block until the action is done (tests, scripts); :class:`HandError` if it fails or
        is not done in ``timeout_s`` (default: the configured time-out and a second)."""
        limit = self.cfg.timeout_ms * 1e-3 + 1.0 if timeout_s is None else timeout_s
        try:
            self.master.clock.wait_until(lambda: self._done or self._failed is not None,
                                         limit, f"the hand's {self.action}")
        except HostTimeoutError as exc:
            raise HandError(f"{self.who}: {exc} ({self.progress()})") from None
        if self._failed is not None:
            raise HandError(self._failed)

    def progress(self) -> str:
        """Where the action is, for messages."""
        return (f"{self.action or 'no action'} {PHASE_NAMES[self._phase]}, width "
                f"{self.width():.4f} m, grip {self.grip_force():.1f} N, "
                f"{cia402.describe(self.link.statusword)}")

    # ---- starting ----------------------------------------------------------------------------
    def _width(self, width: float | None, limit: int) -> float:
        """A target opening: ``width`` if it is between the two targets off the warning
        tracks, else refused; None: the closed (0) or open (1) one."""
        lo, hi = self.cfg.targets
        if width is None:
            return (lo, hi)[limit]
        if not (math.isfinite(width) and lo <= width <= hi):
            raise HandError(f"{self.who}: opening {width!r} m outside [{lo:g}, {hi:g}] m (its "
                            "limits, off the warning tracks)")
        return float(width)

    def _checked(self, force: float | None) -> float:
        if force is None:
            return self.cfg.max_force
        if not (math.isfinite(force) and 0 < force <= self.cfg.max_force):
            raise HandError(f"{self.who}: grip force {force!r} N outside (0, max_force "
                            f"{self.cfg.max_force:g} N]")
        return float(force)

    def _start(self, action: str, target: float, force: float) -> None:
        if self.master.closed:
            raise HandError(f"{self.who}: the master is closed")
        self.action, self.target, self.force = action, target, force
        self._done, self._failed, self._holding = False, None, False
        k = self.master.sync_count
        self._deadline_k = k + math.ceil(self.cfg.timeout_ms * 1e-3 / self._period)
        self._phase, self._phase_k, self._cw_state = ENABLING, k, None
        self._stops_at_start = self.master.stops
        self._widths.clear()
        if self._rpdo4 is None:  # no PDO for it: by SDO now (from the caller, not a callback)
            drive_sdo.write(self.link, MAX_TORQUE, 0, self._permille(force))

    def _permille(self, force: float) -> int:
        """Max torque 0x6072 for a grip of ``force`` N: per mille of the rated torque."""
        drive_units = force
        if self.cfg.motor == "rotary" and self.cfg.lead:
            drive_units = force * self.cfg.lead / (2 * math.pi)  # motor torque, N m
        return max(0, min(0xFFFF, round(drive_units / self.link.rated_torque * 1000.0)))

    # ---- per SYNC ----------------------------------------------------------------------------
    def _on_sync(self, k: int) -> None:
        """SYNC k went out: judge the last feedback, send what the action needs next."""
        if self._phase == IDLE:
            if self._holding and (self.link.state is not cia402.State.OPERATION_ENABLED
                                  or self.link.statusword & cia402.SW_TARGET_REACHED):
                self._holding = False  # disabled, or closed through: nothing held
                if not self.master.stopping:  # (not the host's own stop): it let go
                    self._failed = (f"{self.who}: no longer holding "
                                    f"({cia402.describe(self.link.statusword)})")
            return
        why = self._trouble()
        if why is None and k > self._deadline_k:
            why = (f"{self.who}: {self.action} not done within {self.cfg.timeout_ms} ms "
                   f"({self.progress()})")
        if why is not None:
            self._fail(why)
            return
        if self._phase == ENABLING:
            self._enable(k)
        elif self._phase == LATCH:
            if k > self._phase_k:  # the target was latched at this SYNC: take it now
                self._send_cw(cia402.ENABLE_OPERATION | NEW_SETPOINT | CHANGE_IMMEDIATELY)
                self._phase, self._phase_k = SETPOINT, k
        elif self._phase == SETPOINT:
            if self.link.statusword & SETPOINT_ACK:
                self._send_cw(cia402.ENABLE_OPERATION)  # bit 4 back to 0
                self._phase, self._phase_k = MOVING, k
        else:
            self._moving()

    def _trouble(self) -> str | None:
        lk = self.link
        if self.master.stops != self._stops_at_start:
            return f"{self.who}: {self.action} ended: the host is stopping the drives"
        if lk.lost:
            return f"{self.who}: drive lost" + (f" ({lk.lost_why})" if lk.lost_why else "")
        if lk.failed is not None:
            return f"{self.who}: {lk.failed}"
        if lk.state in (cia402.State.FAULT, cia402.State.FAULT_REACTION_ACTIVE):
            return f"{self.who}: drive fault, error code 0x{lk.error_code:04X} " \
                   f"({cia402.describe(lk.statusword)})"
        if self._phase > ENABLING and lk.state is not cia402.State.OPERATION_ENABLED:
            return f"{self.who}: drive left Operation enabled during {self.action} " \
                   f"({cia402.describe(lk.statusword)})"
        return None

    def _enable(self, k: int) -> None:
        """Walk the power state machine to Operation enabled in profile position, wait for
        the brake, then send the target and the grip force."""
        lk, st = self.link, self.link.state
        if st is cia402.State.OPERATION_ENABLED and (
                MODE_DISPLAY not in lk.values
                or lk.mode_display == cia402.Mode.PROFILE_POSITION):
            if self._enabled_k is None:
                self._enabled_k = k
            released = lk.brake_released()
            if released is None:  # the drive does not say: allow the configured time
                released = (k - self._enabled_k) * self._period * 1000 >= \
                    lk.cfg.drive.brake_release_ms
            if released:
                self.master.target(self.cfg.node_id, self.target)  # latched at SYNC k + 1
                if self._rpdo4 is not None:
                    self.master.send(self._rpdo4.cob_id,
                                     self._rpdo4.codec.pack(self._permille(self.force)))
                self._phase, self._phase_k = LATCH, k
            return
        self._enabled_k = None
        if st is self._cw_state and k - self._phase_k < RESEND_SYNCS:
            return  # sent in this state already: wait for the drive's answer
        if st in (cia402.State.SWITCH_ON_DISABLED, cia402.State.NOT_READY_TO_SWITCH_ON):
            cw = cia402.SHUTDOWN
        elif st in (cia402.State.READY_TO_SWITCH_ON, cia402.State.SWITCHED_ON,
                    cia402.State.OPERATION_ENABLED):  # (enabled in another mode: this one)
            cw = cia402.ENABLE_OPERATION
        else:
            return  # quick stop active: it ends by itself (0x605A), then from the start
        self._send_cw(cw)
        self._cw_state, self._phase_k = st, k

    def _moving(self) -> None:
        sw = self.link.statusword
        reached = bool(sw & cia402.SW_TARGET_REACHED) and not sw & SETPOINT_ACK
        if self.action != "open":
            self._widths.append(self.width())
            if self._stalled():
                self._finish(holding=True)
                return
        if reached:
            if self.action == "center":
                self._fail(f"{self.who}: center met no resistance: closed to "
                           f"{self.width():.4f} m")
            else:
                self._finish(holding=False)

    def _stalled(self) -> bool:
        w = self._widths
        return len(w) == w.maxlen and max(w) - min(w) <= self.link.in_position.window and \
            self.grip_force() >= FORCE_REACHED * self.force

    def _finish(self, holding: bool) -> None:
        self._phase, self._done, self._holding = IDLE, True, holding
        logger.info("%s: %s done (width %.4f m, grip %.1f N%s)", self.who, self.action,
                    self.width(), self.grip_force(), ", holding" if holding else "")

    def _fail(self, why: str) -> None:
        self._phase, self._failed, self._holding = IDLE, why, False
        logger.error("%s", why)

    def _send_cw(self, cw: int) -> None:
        self.master.controlword(self.cfg.node_id, cw)


__all__ = ["FORCE_REACHED", "Hand", "HandError"]
