"""One simulated CiA 402 servo drive on a CAN bus: the CANopen services around a :class:`Drive`.

The node is driven from outside, which is what makes it usable both in virtual time and in real
time: the caller hands it every received frame (:meth:`ServoNode.on_frame`) and calls
:meth:`ServoNode.tick` once per servo period; the node sends frames through the ``transmit``
callable it was given. It never sleeps, never reads a clock and owns no thread.

Services (CiA 301): boot-up and NMT, heartbeat producer (0x1017) and consumer (0x1016, loss
handled per 0x6007), SYNC consumer (0x1005), SDO server (canopen's, hardened), RPDO/TPDO with
remapping (``pdo.py``), EMCY with 0x1001/0x1003 (``emcy.py``). The object dictionary comes from
the EDS that masters load too: ``configs/servo_drive.eds``, or another per drive profile
(``drive_profile.py``: ``PLAIN_PROFILE`` is a standard-only drive, ``configs/plain_drive.eds``).
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from can import BusState
from canopen.sdo import SdoAbortedError

from firmware_model import node_objects
from firmware_model.cia301_node import Cia301Node, Transmit
from firmware_model.cia402 import Command, State
from firmware_model.drive import Drive, DriveParams
from firmware_model.drive_params import apply_params
from firmware_model.drive_profile import DEFAULT_EDS, FULL_PROFILE, DriveProfile
from firmware_model.emcy import EmcyProducer
from firmware_model.hardware_monitors import EMCY_TRIPPED, HALT, QUICK_STOP, MonitorTable
from firmware_model.nmt import (
    NEVER,
    NmtState,
)
from firmware_model.object_store import ObjectStore
from firmware_model.pdo import PdoEngine
from firmware_model.port import JointPort

logger = logging.getLogger(__name__)

EMCY_HEARTBEAT: Final = 0x8130
EMCY_SYNC_LOST: Final = 0xFF10  # manufacturer-specific: no SYNC within 2 x 0x1006 (monitoring on)
EMCY_CAN_PASSIVE: Final = 0x8120  # CAN controller in error passive (CiA 301)
EMCY_BUS_OFF_RECOVERED: Final = 0x8140  # recovered from bus-off (CiA 301); also the bus-off fault

_OPERATIONAL: Final = NmtState.OPERATIONAL  # (per frame: an Enum attribute look-up is slow)



class ServoNode(Cia301Node):
    """A CiA 402 servo drive node with one axis, of the given drive profile (its object
    dictionary is ``eds`` if given, else the profile's)."""

    def __init__(self, node_id: int, port: JointPort, transmit: Transmit | None = None, *,
                 profile: DriveProfile = FULL_PROFILE, eds: str | Path | None = None,
                 servo_period_us: int = 1000,
                 stored: dict[tuple[int, int], Any]
                 | Sequence[tuple[int, int, Any]] | None = None) -> None:
        super().__init__(node_id, transmit, servo_period_us)
        self.port = port
        self.profile = profile
        self.od, hidden = profile.object_dictionary(node_id, eds)
        self.store = ObjectStore(node_id, self.od, self._send, hidden=hidden)
        self.emcy = EmcyProducer(self._send)
        self.emcy.cob_id = 0x80 + node_id
        self.pdo = PdoEngine(self.store, self._send, self._emcy_warning)
        self._last_sync_us: int | None = None  # the last SYNC's time (monitoring from it)
        self.monitors = MonitorTable()  # the hardware on-monitors (0x2800-0x2811)
        self.drive = self._new_drive()
        self.params_dirty = True
        node_objects.bind(self)
        # The drive's commissioning: parameters written in order through the normal checks,
        # then kept as its non-volatile values (restored by every reset node).
        writes = [(i, s, v) for (i, s), v in stored.items()] if isinstance(stored, dict) \
            else list(stored or [])
        commands = node_objects.command_objects()
        for index, sub, value in writes:
            if index in commands:
                raise ValueError(f"node {node_id}: 0x{index:04X} is a command object, not a "
                                 f"parameter: it cannot be stored")
            try:
                self.store.write(index, sub, value)
            except SdoAbortedError as exc:
                raise ValueError(f"node {node_id}: stored parameter 0x{index:04X}:{sub:02X} ="
                                 f" {value!r} refused ({exc})") from None
            self.store.stored[(index, sub)] = value

    # ---- life cycle -------------------------------------------------------------------------
    def power_off(self) -> None:
        """Power lost: logic and power stage go dark at once. The holding brake is spring-
        applied (it needs current to stay open), so it closes now, whatever state the drive
        was in; the next :meth:`power_on` boots the drive from its stored parameters."""
        self.powered = False
        self.port.set_torque(0.0)
        self.port.set_brake(True)

    def _new_drive(self) -> Drive:
        d = Drive(self.port, self.servo_period_us, DriveParams(), self.profile)
        d.emcy_hook = self._on_fault
        d.fault_reset_hook = self._on_fault_reset
        return d

    def _reset_application(self) -> None:
        self.monitors = MonitorTable()  # all disabled; the definitions are replayed
        self.drive = self._new_drive()  # the application restarts before its objects

    def _after_reset(self) -> None:
        self.params_dirty = True
        self.sync_params()

    def _nmt_changed(self) -> None:
        super()._nmt_changed()
        self.drive.remote = self._operational

    def sync_params(self) -> None:
        """Recompute the drive's SI parameters from the object dictionary, if one changed."""
        if self.params_dirty:
            self.params_dirty = False
            apply_params(self.drive, self.store.value, self.profile)

    def sync_received(self) -> None:
        """SYNC: apply latched RPDOs, let the drive latch its set points."""
        self.pdo.compile()
        self.sync_params()
        self._last_sync_us = self.now_us
        self._arm_sync_monitor()
        if self.nmt.state is _OPERATIONAL:
            self.pdo.apply_latched()
        self.drive.on_sync()

    # ---- time -----------------------------------------------------------------------------------
    def tick(self) -> None:
        """One servo period: timers (each checked only once it can be due), then the drive's
        servo step."""
        if not self.powered:
            return
        now = self.now_us = self.now_us + self.servo_period_us
        if self.params_dirty:
            self.sync_params()
        self._communication_timers(now)
        self.drive.step()
        if self.monitors.enabled:
            self._check_monitors()
        self._event_tpdos(now)

    def monitor_sync(self, period_us: int) -> None:
        super().monitor_sync(period_us)
        self._last_sync_us = None

    def _sync_lost(self) -> None:
        """SYNC monitoring (0x1006 set, a SYNC seen): the set points stopped coming. With the
        power stage enabled that is a fault (EMCY 0xFF10); otherwise a warning."""
        self._sync_due_us = NEVER  # (reported once; the next SYNC re-arms the monitor)
        if self.drive.sm.power_on and not self.drive.faulted:
            self.drive.raise_fault(EMCY_SYNC_LOST)
        else:
            self.emcy.warn(EMCY_SYNC_LOST, self.now_us)

    def _check_monitors(self) -> None:
        """Hardware on-monitors, after the servo step: each that trips acts at once (halt or
        quick stop its joint) and is reported (EMCY 0xFF20 + its number, with the monitored
        value; 0x2811; statusword bit 15)."""
        for i, value in self.monitors.check():
            m = self.monitors.monitors[i]
            self.emcy.warn(EMCY_TRIPPED + i, self.now_us, struct.pack("<Bi", i, value))
            if m.action == HALT:
                self.drive.hold_by_monitor(True)
            elif m.action == QUICK_STOP and self.drive.sm.state is State.OPERATION_ENABLED:
                self.drive.local_command(Command.QUICK_STOP)

    def _heartbeat_lost(self) -> None:
        option = self.store.value(0x6007)
        if option != 1:  # (a fault's EMCY is sent by the fault hook)
            self.emcy.emit(EMCY_HEARTBEAT, self.now_us)
        self.drive.connection_lost(option, EMCY_HEARTBEAT)

    def _heartbeat_back(self) -> None:
        """A lost producer is heard again: its communication error is gone. The register
        clears (EMCY 0x0000) unless the drive is still in a fault that a reset must clear."""
        if not self.drive.faulted and self.emcy.register:
            self.emcy.clear(self.now_us)

    # ---- CAN controller error state (ISO 11898-1, reported by the bus) --- issue 10 ---------
    def can_state_changed(self, state: BusState) -> None:
        """The node's CAN controller changed error state (python-can's BusState: ACTIVE, PASSIVE,
        ERROR = bus-off); whoever runs the controller calls this (the rack, for the bus model).

        CiA 301: entering error passive, EMCY 0x8120 (register bit 4, communication); back out
        of bus-off, EMCY 0x8140; back to error active, the error reset EMCY (0x0000) unless
        another error remains (a fault, a lost heartbeat). Bus-off itself is one of CiA 402's
        abort-connection events: 0x6007 acts on it as on a lost heartbeat (1, the default:
        fault 0x8140 with its fault reaction; 2 disable voltage; 3 quick stop; 0 nothing). The
        EMCY of that moment cannot go out (the controller is off the bus): it is in 0x1003, and
        the 0x8140 after the recovery tells the master. A node in bus-off hears nothing either,
        so its SYNC (0x1006) and heartbeat (0x1016) monitors run out as on any lost bus."""
        old, self.can_state = self.can_state, state
        if state is old:
            return
        now = self.now_us
        if state is BusState.ERROR:
            option = self.store.value(0x6007)
            if option != 1 or not self.drive.faulted:  # (its EMCY cannot go out: off the bus)
                self.drive.connection_lost(option, EMCY_BUS_OFF_RECOVERED)
            return
        if old is BusState.ERROR:
            self.emcy.emit(EMCY_BUS_OFF_RECOVERED, now)
        elif state is BusState.PASSIVE:
            self.emcy.emit(EMCY_CAN_PASSIVE, now)
            return
        if not self.drive.faulted and not self.hb_consumer.lost:
            self.emcy.clear(now)
    # ---- end of the CAN controller error state ----------------------------------------------

    # ---- the drive's EMCYs -----------------------------------------------------------------------
    def _on_fault(self, code: int) -> None:
        self.emcy.emit(code, self.now_us)  # (its error register bits follow from the code)

    def _on_fault_reset(self) -> None:
        self.emcy.clear(self.now_us)

__all__ = ["DEFAULT_EDS", "ServoNode"]
