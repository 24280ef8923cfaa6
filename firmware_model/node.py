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
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from can import BusState
from canopen.sdo import SdoAbortedError

from firmware_model.cia402 import BRAKE_RELEASED_STATES, OptionCodes
from firmware_model.drive import Drive, DriveParams, DriveRefusalError
from firmware_model.drive_profile import DEFAULT_EDS, FULL_PROFILE, DriveProfile
from firmware_model.emcy import EmcyProducer
from firmware_model.nmt import (
    EMCY_STATES,
    NMT_RESET_NODE,
    SDO_STATES,
    SYNC_STATES,
    HeartbeatConsumer,
    NmtSlaveState,
    NmtState,
)
from firmware_model.object_store import (
    ABORT_INVALID_VALUE,
    ABORT_MAX_LESS_MIN,
    ABORT_STATE,
    ObjectStore,
)
from firmware_model.pdo import PdoEngine, is_restricted
from firmware_model.port import JointPort
from firmware_model.segments import (
    TableError,
    decode_inertia_table,
    decode_location_table,
    encode_inertia_table,
    encode_location_table,
)
from firmware_model.swing_time import WarningTrackError, WarningTracks

logger = logging.getLogger(__name__)

EMCY_HEARTBEAT = 0x8130
EMCY_SYNC_LENGTH = 0x8240
EMCY_SYNC_LOST = 0xFF10  # manufacturer-specific: no SYNC within 2 x 0x1006 (monitoring on)
EMCY_CAN_PASSIVE = 0x8120  # CAN controller in error passive (CiA 301)
EMCY_BUS_OFF_RECOVERED = 0x8140  # recovered from bus-off (CiA 301); also the bus-off fault

# Objects the drive works from: a write marks its parameters for recomputation.
PARAM_OBJECTS = (0x2010, 0x2400, 0x2500, 0x2600, 0x2610, 0x2611, 0x2000, 0x605A, 0x605B,
                 0x605C, 0x605D, 0x605E, 0x6065, 0x6066, 0x6067, 0x6068, 0x6072, 0x6076,
                 0x607D, 0x6081, 0x6083, 0x6084, 0x6085, 0x60C2, 0x608F)
# Configuration refused while the power stage is enabled (CiA 402 "configuration allowed").
LOCKED_WHEN_ENABLED = (0x2010, 0x608F)

Transmit = Callable[[int, bytes], None]


def _int32(x: float) -> int:
    if x != x:
        return 0
    return max(-0x80000000, min(0x7FFFFFFF, round(x)))


def _int16(x: float) -> int:
    if x != x:
        return 0
    return max(-0x8000, min(0x7FFF, round(x)))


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
        self._last_sync_us: int | None = None
        self._sync_lost_reported = False
        self.powered = False
        self.drive = self._new_drive()
        self._params_dirty = True
        self._bind()
        # The drive's commissioning: parameters written in order through the normal checks,
        # then kept as its non-volatile values (restored by every reset node).
        writes = [(i, s, v) for (i, s), v in stored.items()] if isinstance(stored, dict) \
            else list(stored or [])
        for index, sub, value in writes:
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
        self._params_dirty = True
        self._sync_params()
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
        if rpdo is not None and state == NmtState.OPERATIONAL:
            self.pdo.on_rpdo(rpdo, bytes(data))

    def _nmt_command(self, cs: int) -> None:
        reset = self.nmt.command(cs)
        if reset is not None:
            self._reset(reset)
        self._nmt_changed()
        if self.nmt.state != NmtState.OPERATIONAL:
            self.pdo.reset_counters()

    def sync_received(self) -> None:
        """SYNC: apply latched RPDOs, let the drive latch its set points."""
        self.pdo.compile()
        self._sync_params()
        self._last_sync_us = self.now_us
        self._sync_lost_reported = False
        if self.nmt.state == NmtState.OPERATIONAL:
            self.pdo.apply_latched()
        self.drive.on_sync()

    def transmit_sync_pdos(self) -> None:
        """SYNC: send the synchronous TPDOs that are due (operational only)."""
        if self.nmt.state == NmtState.OPERATIONAL:
            self.pdo.on_sync(self.now_us)

    # ---- time -----------------------------------------------------------------------------------
    def tick(self) -> None:
        """One servo period: timers, then the drive's servo step."""
        if not self.powered:
            return
        self.now_us += self.servo_period_us
        now = self.now_us
        if self._params_dirty:
            self._sync_params()
        if self.hb_period_us and now >= self._next_hb_us:
            self.transmit(0x700 + self.id, bytes((int(self.nmt.state),)))
            self._next_hb_us = now + self.hb_period_us
        if self.hb_consumer.times_us:
            for _node in self.hb_consumer.expired(now):
                self._heartbeat_lost()
        sdo = self.store.sdo
        if sdo.busy:
            sdo.check_timeout(now * 1e-6)
        if self.sync_period_us and self._last_sync_us is not None \
                and not self._sync_lost_reported \
                and now - self._last_sync_us > 2 * self.sync_period_us:
            self._sync_lost()
        self.drive.step()
        if self._operational:
            pdo = self.pdo
            if pdo._dirty:
                pdo.compile()  # an SDO write may have just enabled an event TPDO
            if pdo.event_tpdos:
                pdo.poll_events(now)

    def _sync_lost(self) -> None:
        """SYNC monitoring (0x1006 set, a SYNC seen): the set points stopped coming. With the
        power stage enabled that is a fault (EMCY 0xFF10); otherwise a warning."""
        self._sync_lost_reported = True
        if self.drive.sm.power_on and not self.drive.faulted:
            self.drive.raise_fault(EMCY_SYNC_LOST)
        else:
            self.emcy.warn(EMCY_SYNC_LOST, self.now_us)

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
    can_state = BusState.ACTIVE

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

    # ---- object bindings ----------------------------------------------------------------------
    def _bind(self) -> None:
        s = self.store
        node = self

        def cpu() -> float:
            return node.drive.params.counts_per_unit

        s.live(0x6041, 0, lambda: node.drive.statusword)
        s.live(0x6061, 0, lambda: node.drive.mode)
        s.live(0x6062, 0, lambda: _int32(node.drive.set_point * cpu()))
        s.live(0x6064, 0, lambda: _int32(node.drive.position * cpu()))
        s.live(0x606C, 0, lambda: _int32(node.drive.velocity * cpu()))
        s.live(0x6077, 0, lambda: _int16(
            node.drive.torque / node.drive.params.rated_torque * 1000.0))
        s.live(0x60F4, 0, lambda: _int32(node.drive.following_error * cpu()))
        s.live(0x603F, 0, lambda: node.drive.error_code)
        s.live(0x1001, 0, lambda: node.emcy.register)
        s.live(0x1003, 0, lambda: len(node.emcy.history))
        for i in range(1, 9):
            s.live(0x1003, i, lambda i=i: node.emcy.history[i - 1]
                   if i <= len(node.emcy.history) else 0)
        s.live(0x2310, 0, lambda: int(node.drive.segments.joint_status))
        s.live(0x2311, 0, lambda: node.drive.segments.follower.loc_index
               if node.drive.segments.follower is not None else 0)
        s.live(0x2315, 0, lambda: node.drive.segments.follower.in_index
               if node.drive.segments.follower is not None else 0)
        s.live(0x2312, 0, lambda: node.drive.segments.then_tag)
        s.live(0x2313, 0, lambda: node.drive.segments.resting_point)
        s.live(0x2314, 0, lambda: node.drive.segments.inertia_control)
        s.live(0x2600, 3, lambda: int(node.drive.brake.state))
        s.live(0x60FE, 1, lambda: 1 if node.drive.brake.engaged_command else 0)
        s.live(0x2101, 0, lambda: len(node.drive.segments.location_table))
        s.live(0x2201, 0, lambda: len(node.drive.segments.inertia_table))
        s.live(0x2100, 0, lambda: encode_location_table(node.drive.segments.location_table))
        s.live(0x2200, 0, lambda: encode_inertia_table(node.drive.segments.inertia_table))

        # communication objects
        def sync_cob(sub: int, v: int) -> None:
            if v & 0x20000000 or (v & 0x7FF != 0x080 and is_restricted(v & 0x7FF)):
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            node.sync_cob_id = v & 0x7FF

        def emcy_cob(sub: int, v: int) -> None:
            if v & 0x20000000 or is_restricted(v & 0x7FF):
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            node.emcy.cob_id, node.emcy.enabled = v & 0x7FF, not v & 0x80000000

        def emcy_inhibit(sub: int, v: int) -> None:
            node.emcy.inhibit_us = v * 100

        def producer(sub: int, v: int) -> None:
            node.hb_period_us = v * 1000
            node._next_hb_us = node.now_us + node.hb_period_us

        def consumer(sub: int, v: int) -> None:
            entries = [s.value(0x1016, i) for i in (1, 2)]
            if sub in (1, 2):
                entries[sub - 1] = v
                ids = [(e >> 16) & 0x7F for e in entries if e & 0xFFFF and (e >> 16) & 0x7F]
                if len(ids) != len(set(ids)):
                    raise SdoAbortedError(0x06040043)  # one node watched twice
            node.hb_consumer.configure(entries)

        def error_history(sub: int, v: int) -> None:
            if sub != 0 or v != 0:
                raise SdoAbortedError(ABORT_INVALID_VALUE)  # only "0" (clear) may be written
            node.emcy.history.clear()

        def cycle_period(sub: int, v: int) -> None:
            node.sync_period_us = v
            node._last_sync_us = None  # monitoring starts with the next SYNC

        s.on_write(0x1005, sync_cob)
        s.on_write(0x1006, cycle_period)
        s.on_write(0x1014, emcy_cob)
        s.on_write(0x1015, emcy_inhibit)
        s.on_write(0x1017, producer)
        s.on_write(0x1016, consumer)
        s.on_write(0x1003, error_history, config=False)

        # command objects of the drive
        def controlword(sub: int, v: int) -> None:
            node._sync_params()  # a set point takes the limits written just before it
            node.drive.write_controlword(v)

        def mode(sub: int, v: int) -> None:
            if v not in node.profile.modes:
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            if node.drive.segments.follower is not None and v != node.drive.mode:
                raise SdoAbortedError(ABORT_STATE)  # a segment move is running
            node.drive.request_mode(v)

        def target(sub: int, v: int) -> None:
            node.drive.set_target_position(v / cpu())

        def torque_offset(sub: int, v: int) -> None:
            node.drive.torque_offset = v / 1000.0 * node.drive.params.rated_torque

        def refusing(index: int, fn: Callable[[Any], None]) -> None:
            """``fn(value)`` handles writes to ``index``; its refusal is the SDO abort, and its
            reason (which the abort code cannot carry) goes to the log."""
            def handler(sub: int, v: Any) -> None:
                try:
                    fn(v)
                except (TableError, DriveRefusalError, ValueError) as exc:
                    code = exc.abort_code if isinstance(exc, TableError) else \
                        ABORT_STATE if isinstance(exc, DriveRefusalError) else ABORT_INVALID_VALUE
                    logger.info("node %d: 0x%04X refused (abort 0x%08X): %s", node.id, index,
                                code, exc)
                    raise SdoAbortedError(code) from None
            s.on_write(index, handler, config=False)

        def simulated_fault(v: int) -> None:
            node.drive.simulated_fault = v
            if v:
                node.drive.raise_fault(v)

        cap = s.value(0x2000)
        s.on_write(0x6040, controlword, config=False)
        s.on_write(0x6060, mode, config=False)
        s.on_write(0x607A, target, config=False)
        s.on_write(0x60B2, torque_offset)
        refusing(0x2100, lambda v: node.drive.segments.load_location_table(
            decode_location_table(v, cap)))
        refusing(0x2200, lambda v: node.drive.segments.load_inertia_table(
            decode_inertia_table(v, cap)))
        refusing(0x2300, lambda v: node.drive.segment_control(v))
        refusing(0x2700, simulated_fault)
        for index in PARAM_OBJECTS:
            s.on_write(index, self._param_written(index))

    def _param_written(self, index: int) -> Callable[[int, Any], None]:
        node = self

        def handler(sub: int, v: Any) -> None:
            if isinstance(v, float) and not math.isfinite(v):
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            if index in LOCKED_WHEN_ENABLED and node.drive.sm.state in BRAKE_RELEASED_STATES:
                raise SdoAbortedError(ABORT_STATE)
            if index == 0x2010 and sub == 1 and not v > 0.0:
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            if index == 0x2400 and v < 0.0:
                raise SdoAbortedError(ABORT_INVALID_VALUE)
            if index == 0x2500 and sub in (1, 2, 3, 4):
                vals = [node.store.value(0x2500, i) for i in (1, 2, 3, 4)]
                vals[sub - 1] = v
                try:
                    WarningTracks(*vals)
                except WarningTrackError:
                    raise SdoAbortedError(ABORT_INVALID_VALUE) from None
            if index == 0x607D and sub in (1, 2):
                lo, hi = node.store.value(0x607D, 1), node.store.value(0x607D, 2)
                lo, hi = (v, hi) if sub == 1 else (lo, v)
                if lo > hi:
                    raise SdoAbortedError(ABORT_MAX_LESS_MIN)
            node._params_dirty = True

        return handler

    def _sync_params(self) -> None:
        """Recompute the drive's SI parameters from the object dictionary."""
        if not self._params_dirty:
            return
        self._params_dirty = False
        v = self.store.value
        d = self.drive
        cpu = v(0x2010, 1)
        rated = v(0x6076) / 1000.0
        fe_window = v(0x6065)
        lo, hi = v(0x607D, 1), v(0x607D, 2)
        period_value, period_index = v(0x60C2, 1), v(0x60C2, 2)
        p = DriveParams(
            counts_per_unit=cpu,
            rated_torque=rated,
            tau_max=v(0x6072) / 1000.0 * rated,
            following_error_window=math.inf if fe_window == 0xFFFFFFFF else fe_window / cpu,
            following_error_timeout_us=v(0x6066) * 1000,
            position_window=v(0x6067) / cpu,
            position_window_time_us=v(0x6068) * 1000,
            profile_velocity=v(0x6081) / cpu,
            profile_acceleration=v(0x6083) / cpu,
            profile_deceleration=v(0x6084) / cpu,
            quick_stop_deceleration=v(0x6085) / cpu,
            sw_min=-math.inf if lo == hi == 0 else lo / cpu,
            sw_max=math.inf if lo == hi == 0 else hi / cpu,
            tracks=WarningTracks(*(v(0x2500, i) for i in (1, 2, 3, 4)))
            if self.profile.warning_tracks else None,
            standstill_velocity=v(0x2610) / cpu,
            stop_timeout_us=v(0x2611) * 1000,
            halt_option=v(0x605D),
            interpolation_period_us=max(1, round(period_value * 10.0 ** period_index * 1e6)),
            segment_capacity=v(0x2000),
        )
        d.params = p
        g = d.servo.gains
        g.kp, g.kd, g.ki, g.integral_limit = (v(0x2400, i) for i in (1, 2, 3, 4))
        d.brake.release_delay_us = v(0x2600, 1) * 1000
        d.brake.engage_delay_us = v(0x2600, 2) * 1000
        opts = OptionCodes(quick_stop=v(0x605A), shutdown=v(0x605B),
                           disable_operation=v(0x605C), fault_reaction=v(0x605E))
        d.sm.options = opts
        # from 0x607A itself: after a reset node it holds the stored or EDS value, not 0
        d.set_target_position(v(0x607A) / cpu)
        d.torque_offset = v(0x60B2) / 1000.0 * rated


__all__ = ["DEFAULT_EDS", "ServoNode"]
