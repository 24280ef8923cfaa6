"""What every CiA 301 node of the rack does alike: the communication side of a node.

A drive (``node.ServoNode``) and the wrist sensor (``ft_sensor.ForceTorqueNode``) are both
CiA 301 nodes: NMT, the boot-up message, SDO, SYNC (and its monitoring by 0x1006), heartbeat
producer and consumer, EMCY, PDOs. This base class holds that once; a subclass makes its object
dictionary, store, EMCY producer and PDO engine, and says what its own application does: on a
reset (``_reset_application``), a lost or regained heartbeat (``_heartbeat_lost``,
``_heartbeat_back``), a lost SYNC (``_sync_lost``), an NMT state change (``_nmt_changed``), at a
SYNC and each servo tick.

Frames in (:meth:`on_frame`): NMT, SYNC (a longer SYNC is refused with EMCY 0x8240), SDO
requests, heartbeats of the producers 0x1016 watches, RPDOs (operational only). Timers
(:meth:`_communication_timers`, called first in a tick): heartbeat production (0x1017), the
consumer's time-outs, an SDO transfer's time-out, the SYNC monitor.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

from can import BusState

from firmware_model.emcy import EmcyProducer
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

Transmit = Callable[[int, bytes], None]
EMCY_SYNC_LENGTH: Final = 0x8240  # CiA 301: unexpected SYNC data length
_OPERATIONAL: Final = NmtState.OPERATIONAL  # (per frame: an Enum attribute look-up is slow)


class Cia301Node:
    """The CiA 301 side of a node (see the module's docstring)."""

    store: ObjectStore
    emcy: EmcyProducer
    pdo: PdoEngine

    def __init__(self, node_id: int, transmit: Transmit | None, servo_period_us: int) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"node id {node_id} out of range 1..127")
        self.id = node_id
        self.transmit: Transmit = transmit or (lambda can_id, data: None)
        self.servo_period_us = servo_period_us
        self.now_us = 0
        self.nmt = NmtSlaveState()
        self.hb_consumer = HeartbeatConsumer()
        self.hb_period_us = 0
        self._next_hb_us = 0
        self.sync_cob_id = 0x80
        self.sync_period_us = 0  # 0x1006: expected SYNC period, 0 = no SYNC monitoring
        self._sync_due_us = NEVER  # the first tick at which the SYNC monitor runs out
        self.powered = False
        self.can_state = BusState.ACTIVE  # its CAN controller's error state (the bus reports)
        self._operational = False

    # ---- life cycle ---------------------------------------------------------------------------
    def power_on(self) -> None:
        """Switch on: initialise, send the boot-up message, enter pre-operational."""
        self.powered = True
        self._reset(NMT_RESET_NODE)

    def _reset(self, kind: int) -> None:
        """NMT reset node (the application and all objects) or reset communication (the
        communication objects), then boot-up and pre-operational (CiA 301 7.2.8.2.2.1)."""
        if kind == NMT_RESET_NODE:
            self._reset_application()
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
        self._after_reset()
        self.transmit(0x700 + self.id, b"\x00")
        self.nmt.booted()
        self._nmt_changed()
        self._next_hb_us = self.now_us + self.hb_period_us

    def _reset_application(self) -> None:
        """Reset node: the application's own state starts afresh (before its objects)."""

    def _after_reset(self) -> None:
        """The objects are reset: what the application derives from them, before boot-up."""

    def _nmt_changed(self) -> None:
        self.emcy.can_send = self.nmt.state in EMCY_STATES
        self._operational = self.nmt.state == _OPERATIONAL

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
        if self.nmt.state != _OPERATIONAL:
            self.pdo.reset_counters()

    def sync_received(self) -> None:
        raise NotImplementedError

    def transmit_sync_pdos(self) -> None:
        """SYNC: send the synchronous TPDOs that are due (operational only)."""
        if self.nmt.state is _OPERATIONAL:
            self.pdo.on_sync(self.now_us)

    def _arm_sync_monitor(self) -> None:
        """A SYNC: lost once a tick is more than 2 x 0x1006 past it."""
        if self.sync_period_us:
            self._sync_due_us = self.now_us + 2 * self.sync_period_us + 1

    def monitor_sync(self, period_us: int) -> None:
        """0x1006 written: the expected SYNC period (0: no monitoring); monitoring starts with
        the next SYNC."""
        self.sync_period_us = period_us
        self._sync_due_us = NEVER

    # ---- time ---------------------------------------------------------------------------------
    def _communication_timers(self, now: int) -> None:
        """Heartbeat production and consumption, an SDO transfer's time-out, the SYNC
        monitor (each looked at only once it can be due)."""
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

    def _event_tpdos(self, now: int) -> None:
        """Event-driven TPDOs, operational only (an SDO write may have just enabled one)."""
        if self._operational:
            pdo = self.pdo
            if pdo._dirty:
                pdo.compile()
            if pdo.event_tpdos:
                pdo.poll_events(now)

    def _heartbeat_lost(self) -> None:
        raise NotImplementedError

    def _heartbeat_back(self) -> None:
        raise NotImplementedError

    def _sync_lost(self) -> None:
        raise NotImplementedError

    # ---- frames out ---------------------------------------------------------------------------
    def _send(self, can_id: int, data: bytes) -> None:
        self.transmit(can_id, data)

    def _emcy_warning(self, code: int) -> None:
        self.emcy.warn(code, self.now_us)
