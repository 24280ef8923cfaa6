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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

from can import BusState
from canopen.sdo import SdoAbortedError

from firmware_model import node_objects
from firmware_model.cia402 import Command, State
from firmware_model.drive import Drive, DriveParams
from firmware_model.drive_params import apply_params
from firmware_model.drive_profile import DEFAULT_EDS, FULL_PROFILE, DriveProfile
from firmware_model.emcy import EmcyProducer
from firmware_model.hardware_monitors import EMCY_TRIPPED, HALT, QUICK_STOP, MonitorTable
from firmware_model.nmt import (
    EMCY_STATES,
    NEVER,
    NMT_RESET_NODE,
    SDO_STATES,
    SYNC_STATES,
    HeartbeatConsumer,
    NmtSlaveState,
    NmtState,
)
from firmware_model.object_store import ObjectStore
from firmware_model.pdo import PdoEngine
from firmware_model.port import JointPort

logger = logging.getLogger(__name__)

EMCY_HEARTBEAT: Final = 0x8130
EMCY_SYNC_LENGTH: Final = 0x8240
EMCY_SYNC_LOST: Final = 0xFF10  # manufacturer-specific: no SYNC within 2 x 0x1006 (monitoring on)
EMCY_CAN_PASSIVE: Final = 0x8120  # CAN controller in error passive (CiA 301)
EMCY_BUS_OFF_RECOVERED: Final = 0x8140  # recovered from bus-off (CiA 301); also the bus-off fault

_OPERATIONAL: Final = NmtState.OPERATIONAL  # (per frame: an Enum attribute look-up is slow)

Transmit = Callable[[int, bytes], None]


class ServoNode:
    """A CiA 402 servo drive node with one axis, of the given drive profile (its object
    dictionary is ``eds`` if given, else the profile's)."""

    def __init__(self, node_id: int, port: JointPort, transmit: Transmit | None = None, *,
                 profile: DriveProfile = FULL_PROFILE, eds: str | Path | None = None,
                 servo_period_us: int = 1000,
                 stored: dict[tuple[int, int], Any]
                 | Sequence[tuple[int, int, Any]] | None = None) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"node id {node_id} out of range 1..127")
        self.id = node_id
        self.port = port
        self.transmit: Transmit = transmit or (lambda can_id, data: None)
        self.servo_period_us = servo_period_us
        self.now_us = 0
        self.profile = profile
        self.od, hidden = profile.object_dictionary(node_id, eds)
        self.store = ObjectStore(node_id, self.od, self._send, hidden=hidden)
        self.emcy = EmcyProducer(self._send)
        self.emcy.cob_id = 0x80 + node_id
        self.pdo = PdoEngine(self.store, self._send, self._emcy_warning)
        self.nmt = NmtSlaveState()
        self.hb_consumer = HeartbeatConsumer()
        self.hb_period_us = 0
        self._next_hb_us = 0
        self.sync_cob_id = 0x80
        self.sync_period_us = 0  # 0x1006: expected SYNC period, 0 = no SYNC monitoring
        self._last_sync_us: int | None = None  # the last SYNC's time (monitoring from it)
        self._sync_due_us = NEVER  # the first tick at which the SYNC monitor runs out
        self.powered = False
        self.monitors = MonitorTable()  # the hardware on-monitors (0x2800-0x2811)
        self.drive = self._new_drive()
        self.can_state = BusState.ACTIVE  # its CAN controller's error state (the bus reports)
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
    def power_on(self) -> None:
        """Switch the drive on: initialise, send the boot-up message, enter pre-operational."""
        self.powered = True
        self._reset(NMT_RESET_NODE)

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

    def _reset(self, kind: int) -> None:
        if kind == NMT_RESET_NODE:
            self.monitors = MonitorTable()  # all disabled; the definitions are replayed
            self.drive = self._new_drive()  # the application restarts before its objects
            self.store.reset(communication_only=False)
            self.emcy.history.clear()
            self.emcy.register = 0
        else:
            self.store.reset(communication_only=True)
        consumer = HeartbeatConsumer()  # monitoring starts afresh with the next heartbeats
        consumer.configure([self.store.value(0x1016, i) for i in (1, 2)])
        self.hb_consumer = consumer
        self.pdo.reconfigure()
        self.pdo.compile()
        self.pdo.reset_counters()
        self.params_dirty = True
        self.sync_params()
        # Boot-up message, then pre-operational (CiA 301 7.2.8.2.2.1).
        self.transmit(0x700 + self.id, b"\x00")
        self.nmt.booted()
        self._nmt_changed()
        self._next_hb_us = self.now_us + self.hb_period_us

    def _nmt_changed(self) -> None:
        self.emcy.can_send = self.nmt.state in EMCY_STATES
        self._operational = self.nmt.state == NmtState.OPERATIONAL
        self.drive.remote = self._operational

    _operational = False

    # ---- frames in ----------------------------------------------------------------------------
    def on_frame(self, can_id: int, data: bytes, is_remote: bool = False) -> None:
        """Handle one received frame (any id, any length: garbage is ignored or refused)."""
        if not self.powered or is_remote:
            return
        if can_id == 0x000:
            if len(data) == 2 and data[1] in (0, self.id):
                self._nmt_command(data[0])
            return
        state = self.nmt.state
        if can_id == self.sync_cob_id:
            if state in SYNC_STATES:
                if len(data) > 1:
                    self._emcy_warning(EMCY_SYNC_LENGTH)
                    return
                self.sync_received()
                self.transmit_sync_pdos()
            return
        if can_id == 0x600 + self.id:
            if state in SDO_STATES:
                self.store.sdo.on_request(can_id, bytes(data), self.now_us * 1e-6)
            return
        if 0x701 <= can_id <= 0x77F:
            if self.hb_consumer.heard(can_id - 0x700, self.now_us):
                self._heartbeat_back()
            return
        self.pdo.compile()
        rpdo = self.pdo.rx_by_cob.get(can_id)
        if rpdo is not None and state is _OPERATIONAL:
            self.pdo.on_rpdo(rpdo, bytes(data))

    def _nmt_command(self, cs: int) -> None:
        reset = self.nmt.command(cs)
        if reset is not None:
            self._reset(reset)
        self._nmt_changed()
        if self.nmt.state != NmtState.OPERATIONAL:
            self.pdo.reset_counters()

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
        if self.sync_period_us:  # lost once a tick is more than 2 x 0x1006 past this SYNC
            self._sync_due_us = self.now_us + 2 * self.sync_period_us + 1
        if self.nmt.state is _OPERATIONAL:
            self.pdo.apply_latched()
        self.drive.on_sync()

    def transmit_sync_pdos(self) -> None:
        """SYNC: send the synchronous TPDOs that are due (operational only)."""
        if self.nmt.state is _OPERATIONAL:
            self.pdo.on_sync(self.now_us)

    # ---- time -----------------------------------------------------------------------------------
    def tick(self) -> None:
        """One servo period: timers (each checked only once it can be due), then the drive's
        servo step."""
        if not self.powered:
            return
        now = self.now_us = self.now_us + self.servo_period_us
        if self.params_dirty:
            self.sync_params()
        if now >= self._next_hb_us and self.hb_period_us:
            self.transmit(0x700 + self.id, bytes((int(self.nmt.state),)))
            self._next_hb_us = now + self.hb_period_us
        if now >= self.hb_consumer.next_due_us:
            for _node in self.hb_consumer.expired(now):
                self._heartbeat_lost()
        sdo = self.store.drive_sdo
        if sdo.busy:
            sdo.check_timeout(now * 1e-6)
        if now >= self._sync_due_us:
            self._sync_lost()
        self.drive.step()
        if self.monitors.enabled:
            self._check_monitors()
        if self._operational:
            pdo = self.pdo
            if pdo._dirty:
                pdo.compile()  # an SDO write may have just enabled an event TPDO
            if pdo.event_tpdos:
                pdo.poll_events(now)

    def monitor_sync(self, period_us: int) -> None:
        """0x1006 written: the expected SYNC period (0: no monitoring); monitoring starts with
        the next SYNC."""
        self.sync_period_us = period_us
        self._last_sync_us = None
        self._sync_due_us = NEVER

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

    # ---- frames out -----------------------------------------------------------------------------
    def _send(self, can_id: int, data: bytes) -> None:
        self.transmit(can_id, data)

    def _emcy_warning(self, code: int) -> None:
        self.emcy.warn(code, self.now_us)

    def _on_fault(self, code: int) -> None:
        self.emcy.emit(code, self.now_us)  # (its error register bits follow from the code)

    def _on_fault_reset(self) -> None:
        self.emcy.clear(self.now_us)

__all__ = ["DEFAULT_EDS", "ServoNode"]
