"""The host's CANopen master: boot, configure and watch a robot of CiA 402 drives.

What a careful integrator does, with canopen's SDO client and raw PDO frames:

* **boot**: reset every node (NMT 0x81) and wait for each boot-up; check each identity
  (0x1018 vendor and product) against its EDS;
* **configure** by SDO: the PDO layout built from what the drive's EDS offers and the joint's
  drive profile (``drives.pdo_layout``, remapped by the CiA 301 procedure), the drive's
  heartbeat (0x1017), its watch on the master's (0x1016), the SYNC period (0x1006) and the
  interpolation period (0x60C2), both from the one SYNC period of the config, warning tracks
  where the drive has them, then the profile's start-up writes; then NMT start;
* **run**: produce SYNC, produce the master's heartbeat, consume the drives' heartbeats (a silent
  drive is *lost*), turn EMCY into a joint error with its code, and notice a drive that boots
  again mid-run (re-configured by :meth:`service`, outside the frame callback);
* **stop** (:meth:`stop_drives`, also on leaving the ``with`` block): every drive the host
  commanded is quick-stopped, then disabled, and seen in a state with its power stage off.

Every frame the host sends goes out through this class. It imports nothing of the simulation.
"""

from __future__ import annotations

import contextlib
import logging
import struct
import time
from collections.abc import Callable
from typing import Any

import can
import canopen

from hal_hil import cia402, drive_sdo
from hal_hil.clock import Clock, HostTimeoutError
from hal_hil.config import RobotConfig
from hal_hil.drive_sdo import MasterError
from hal_hil.drives import (
    STATUSWORD,
    DriveProfileError,
    Pdo,
    capabilities,
    load_dictionary,
    pdo_layout,
)
from hal_hil.force_sensor import ForceSensor
from hal_hil.hand import Hand
from hal_hil.joint_link import JointLink
from hal_hil.rogue import DuplicateWatch, ForeignWatch

logger = logging.getLogger(__name__)
canopen_logger = logging.getLogger(canopen.network.__name__)

NMT_START, NMT_RESET_NODE = 0x01, 0x81
MODES = {"csp": cia402.Mode.CSP, "segments": cia402.Mode.SEGMENT_TABLES,
         "pp": cia402.Mode.PROFILE_POSITION}  # (pp: the hand's drive, hal_hil/hand.py)


# EMCY codes that report a condition the drive runs on (CiA 301 communication warnings); any
# other non-zero code ends the move of the joint that sent it
EMCY_WARNINGS = {0x8120: "CAN in error passive mode"}


class _Tapped:
    """The bus as the master (and canopen's SDO client on its behalf) sends on it: every frame
    sent is also handed to the taps, stamped with the wall clock's time."""

    def __init__(self, bus: can.BusABC, taps: list[Callable[[can.Message], None]]) -> None:
        self._bus = bus
        self._taps = taps

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._bus.send(msg, timeout)
        if self._taps:
            msg.timestamp = time.time()
            for tap in self._taps:
                tap(msg)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)


class Master:
    def __init__(self, cfg: RobotConfig, bus: can.BusABC, clock: Clock) -> None:
        self.cfg = cfg
        # every frame the master sends and receives, in order (a run's candump log on a real
        # bus, where the master's socket does not see its own frames come back)
        self.taps: list[Callable[[can.Message], None]] = []
        # (the bus as canopen and the clock use one, tapped: typed as what it stands in for)
        tapped: Any = _Tapped(bus, self.taps)
        self.bus = tapped
        self.clock = clock
        self.net = canopen.Network(self.bus)
        listener = canopen.network.MessageListener(self.net)

        subscribers, on_tpdo = self.net.subscribers, self._on_tpdo

        def received(msg: can.Message) -> None:
            for tap in self.taps:
                tap(msg)
            if not msg.is_error_frame:
                cid = msg.arbitration_id
                if self.foreign.heard(cid) and not (cid == 0x080 and self._kernel_sync):
                    logger.warning("a frame on the master's own COB-ID 0x%03X that this host "
                                   "did not send: %03X#%s (foreign; counted in "
                                   "Master.foreign)", cid, cid, bytes(msg.data).hex().upper())
                # A TPDO that only the master listens to (every drive's, every SYNC) goes
                # straight to it: what canopen's listener would do, without its layers
                subs = subscribers.get(cid) if cid in self._tpdo else None
                if subs is not None and len(subs) == 1 and subs[0] == on_tpdo and \
                        not msg.is_remote_frame:
                    try:
                        on_tpdo(cid, msg.data, msg.timestamp)
                    except Exception as exc:  # as canopen's MessageListener: logged
                        canopen_logger.error(str(exc))
                    self.net.scanner.on_message_received(cid)
                    return
                listener.on_message_received(msg)

        self._unlisten = clock.listen(bus, received)
        self.joints: dict[int, JointLink] = {}
        self.notes: list[str] = []  # said once: what the host falls back to, per joint
        for jc in cfg.drives:  # the joints' drives and the hand's
            # (the EDS parsed once per process, not once per joint: load_dictionary)
            od = load_dictionary(jc.eds, jc.node_id)
            node = self.net.add_node(canopen.RemoteNode(jc.node_id, od))
            caps = capabilities(node.object_dictionary)
            try:
                layout = pdo_layout(caps, jc.drive, jc.node_id, jc.name, MODES[jc.mode])
            except DriveProfileError as exc:
                raise MasterError(str(exc)) from None
            link = JointLink(jc, node, caps, layout, cfg.sync_period_us * 1e-6)
            self.joints[jc.node_id] = link
            self.net.subscribe(0x700 + jc.node_id, self._on_heartbeat)
            self.net.subscribe(0x080 + jc.node_id, self._on_emcy)
            for pdo in layout.tpdos.values():
                self.net.subscribe(pdo.cob_id, self._on_tpdo)
            if jc.mode != "pp":
                self._note_fallbacks(link)
        self.duplicates = DuplicateWatch(cfg.node_heartbeat_ms * 1e-3)
        self.foreign = ForeignWatch(frozenset(
            {0x000, 0x080, 0x700 + cfg.master_node_id}
            | {0x600 + n for n in self.joints}
            | {p.cob_id for link in self.joints.values() for p in link.layout.rpdos.values()}))
        self._tpdo: dict[int, tuple[JointLink, Pdo]] = {
            p.cob_id: (link, p)
            for link in self.joints.values() for p in link.layout.tpdos.values()}
        self.on_emcy: Callable[[JointLink, int], None] | None = None
        self.on_lost: Callable[[JointLink], None] | None = None
        # called after SYNC k went out, to send what the drives latch at SYNC k + 1
        self.on_sync: list[Callable[[int], None]] = []
        # called once every drive's TPDOs for SYNC k are in (never, for a SYNC after which
        # one of them stayed silent): the freshest moment to judge what the drives report
        self.on_feedback: list[Callable[[int], None]] = []
        self.sync_count = 0
        self._tpdos_since_sync = 0  # TPDOs received since the last SYNC (a full round wakes)
        self._cancels: list[Callable[[], None]] = []
        self._kernel_sync = False
        self._booted: set[int] = set()
        self.any_reboot = False  # a drive has booted again mid-run, at some time
        self.running = False
        self.stopping = False  # stop_drives has begun: the devices' callbacks are off
        self.stops = 0  # stop_drives calls so far
        self.closed = False
        self.was_enabled = False  # a controlword that may enable a drive has gone out
        # the hand (its drive is in ``joints``: watched and stopped as theirs), the F/T sensor
        self.hand = Hand(self, cfg.hand) if cfg.hand is not None else None
        self.force_sensor = ForceSensor(self, cfg.force_sensor) \
            if cfg.force_sensor is not None else None

    def _note_fallbacks(self, link: JointLink) -> None:
        jc = link.cfg
        if link.layout.feed_forward == "off" and jc.drive.feed_forward != "off":
            self._note(f"joint {jc.name}: the drive maps no torque offset (0x60B2) or velocity "
                       "offset (0x60B1): feed-forward off")
        elif link.layout.feed_forward == "velocity":
            self._note(f"joint {jc.name}: no torque offset (0x60B2): velocity offset 0x60B1 "
                       "used as feed-forward")
        if not link.drive_tracks:
            self._note(f"joint {jc.name}: the drive has no warning tracks: the host applies "
                       "the swing-time formula to its CSP targets")

    def _note(self, text: str) -> None:
        self.notes.append(text)
        logger.info("%s", text)

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- frames in --------------------------------------------------------------------------
    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 1:
            return
        link = self.joints[can_id - 0x700]
        news = link.nmt_state != data[0] or link.lost  # a steady heartbeat wakes no one
        link.nmt_state = data[0]
        link.last_heartbeat = self.clock.now()
        why = self.duplicates.heartbeat(link.cfg.node_id, data[0], timestamp)
        if why is not None:  # nothing it reports can be trusted: it is lost, for good
            logger.error("%s", why)
            link.lost_why = why
            self._mark_lost(link)
            self.clock.changed()
            return
        if link.lost_why is not None:
            return
        if data[0] == 0x00:  # boot-up
            news = True
            self._booted.add(link.cfg.node_id)
            if self.running and not link.rebooted:
                link.rebooted = self.any_reboot = True
                logger.warning("node %d (%s) booted again mid-run", link.cfg.node_id,
                               link.cfg.name)
                self._mark_lost(link)
        elif link.lost and not link.rebooted and link.failed is None:
            link.lost = False  # heard again
        if news:
            self.clock.changed()

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 8:
            return
        link = self.joints[can_id - 0x80]
        code, reg = struct.unpack_from("<HB", data)
        link.error_code, link.error_register = code, reg
        link.emcy_log.append(code)
        if code in EMCY_WARNINGS:
            logger.warning("%s: EMCY 0x%04X (%s), a warning: the drive runs on",
                           drive_sdo.who(link), code, EMCY_WARNINGS[code])
        elif code and self.on_emcy is not None and not self.stopping:
            self.on_emcy(link, code)
        self.clock.changed()

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        link, pdo = self._tpdo[can_id]
        values = pdo.decode(bytes(data))
        if values is not None:
            link.received(pdo, values)
        self._tpdos_since_sync += 1
        if self._tpdos_since_sync == len(self._tpdo):  # every drive has reported this SYNC
            for fn in self.on_feedback:
                fn(self.sync_count)
            self.clock.changed()

    def _mark_lost(self, link: JointLink) -> None:
        if not link.lost:
            link.lost = True
            if self.on_lost is not None and not self.stopping:
                self.on_lost(link)
            self.clock.changed()

    def _watch_heartbeats(self) -> None:
        if not self.running or not self.cfg.node_timeout_ms:
            return
        now = self.clock.now()
        for link in self.joints.values():
            seen = link.last_heartbeat
            if seen is not None and now - seen > self.cfg.node_timeout_ms * 1e-3:
                if not link.lost:
                    logger.warning("node %d (%s) heartbeat lost", link.cfg.node_id,
                                   link.cfg.name)
                self._mark_lost(link)

    # ---- frames out -------------------------------------------------------------------------
    def send(self, can_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def nmt(self, command: int, node_id: int = 0) -> None:
        self.send(0x000, bytes([command, node_id]))
        self.duplicates.commanded(node_id)

    def controlword(self, node_id: int, cw: int, mode: int | None = None) -> None:
        """RPDO1: controlword (and mode of operation where mapped); event-driven."""
        link = self.joints[node_id]
        if cw not in (cia402.DISABLE_VOLTAGE, cia402.QUICK_STOP):
            link.commanded = self.was_enabled = True
            self.stopping = False  # a new enable: the devices' callbacks are on again
        if mode is None:
            mode = MODES[link.cfg.mode]
        self.send(link.layout.rpdos["rpdo1"].cob_id, link.encode_rpdo1(cw, mode))

    def target(self, node_id: int, position: float, feed_forward: float = 0.0) -> None:
        """RPDO2: target position, with the torque (N m or N) or velocity offset the drive
        maps (latched by the drive, applied at SYNC)."""
        link = self.joints[node_id]
        self.send(link.rpdo2_cob_id, link.encode_target(position, feed_forward))

    def arm_segments(self, node_id: int) -> None:
        """RPDO3: segment control bit 0, the drive starts its tables at the next SYNC."""
        link = self.joints[node_id]
        self.send(link.layout.rpdos["rpdo3"].cob_id, struct.pack("<H", 1))

    def _sync(self) -> None:
        try:
            self.send(0x080, b"")
        except can.CanError as exc:  # the host's own controller is bus-off or its queue full:
            self.sync_send_errors += 1  # the drives see SYNC lost and stop by themselves
            if self.sync_send_errors == 1 or self.sync_send_errors % 1000 == 0:
                logger.error("SYNC not sent (%d so far): %s", self.sync_send_errors, exc)
            return
        self._after_sync()

    sync_send_errors = 0

    def _after_sync(self) -> None:
        self.sync_count += 1
        self._tpdos_since_sync = 0
        for fn in self.on_sync:
            fn(self.sync_count)
        self.clock.changed()

    def _on_own_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """SYNC produced by the kernel's broadcast manager, seen on our socket."""
        if self._kernel_sync:
            self._after_sync()

    # ---- SDO (hal_hil/drive_sdo.py) ----------------------------------------------------------
    def write(self, link: JointLink, index: int, sub: int, value: Any) -> None:
        """One SDO download; a refusal is a :class:`MasterError` naming node, object, code."""
        drive_sdo.write(link, index, sub, value)

    def read(self, link: JointLink, index: int, sub: int = 0) -> Any:
        """One SDO upload, decoded by the EDS; a failure is a :class:`MasterError`."""
        return drive_sdo.read(link, index, sub)

    def download_block(self, link: JointLink, index: int, sub: int, data: bytes) -> None:
        """A large object by SDO block download (segmented where the drive has no block
        transfer)."""
        drive_sdo.download_block(link, index, sub, data)

    # ---- boot and configuration ---------------------------------------------------------------
    def boot(self, timeout_s: float = 5.0) -> None:
        """Reset all nodes, wait for every boot-up, check identities, configure, start."""
        self._booted.clear()
        sensor = self.force_sensor
        if sensor is not None:
            sensor.booted = False
        self.nmt(NMT_RESET_NODE)
        ids = set(self.joints)
        try:
            self.clock.wait_until(lambda: ids <= self._booted and (
                sensor is None or sensor.booted), timeout_s, "boot-up")
        except HostTimeoutError:
            missing = sorted(ids - self._booted) + (
                [sensor.node_id] if sensor is not None and not sensor.booted else [])
            raise MasterError(f"no boot-up from node(s) {missing} within {timeout_s:g} s") \
                from None
        for link in self.joints.values():
            self.configure(link)
        if sensor is not None:
            sensor.configure()
        self.nmt(NMT_START)
        self.running = True
        if self.cfg.master_heartbeat_ms:
            beat = bytes([0x05])
            hb_id = 0x700 + self.cfg.master_node_id
            self._cancels.append(self.clock.call_every(
                self.cfg.master_heartbeat_ms * 1e-3, lambda: self.send(hb_id, beat)))
        if self.cfg.node_timeout_ms:
            self._cancels.append(self.clock.call_every(
                self.cfg.node_timeout_ms * 1e-3 / 4, self._watch_heartbeats))

    def configure(self, link: JointLink) -> None:
        """Check the drive's identity and configure it by SDO (``drive_sdo.configure``)."""
        drive_sdo.configure(link, self.cfg)

    def service(self) -> list[JointLink]:
        """Re-configure drives that booted again (call from the program, not a callback).
        Returns the drives handled; they come back in pre-operational, then started. A drive
        that refuses its configuration stays lost, with the reason in ``failed``."""
        done = []
        for link in self.joints.values():
            if link.rebooted and link.failed is None:
                try:
                    self.configure(link)
                except MasterError as exc:
                    link.failed = str(exc)
                    logger.error("%s", exc)
                    continue
                self.nmt(NMT_START, link.cfg.node_id)
                done.append(link)
        if self.force_sensor is not None:
            self.force_sensor.service()  # (it logs and keeps a refusal: ``failed``)
        return done

    # ---- SYNC ---------------------------------------------------------------------------------
    def start_sync(self) -> None:
        """Produce SYNC: by the kernel's broadcast manager where the clock has one (the
        master follows each SYNC it sees on its socket), else by the clock's timer (virtual
        time: exact; real time: a deadline-paced thread, spinning as configured)."""
        period = self.cfg.sync_period_us * 1e-6
        self.net.subscribe(0x080, self._on_own_sync)
        stop = self.clock.kernel_periodic(
            self.bus, can.Message(arbitration_id=0x080, data=b"", is_extended_id=False), period)
        if stop is not None:
            self._kernel_sync = True
            self._cancels.append(stop)
            return
        self._cancels.append(self.clock.call_every(period, self._sync,
                                                   spin_s=self.cfg.sync_spin_us * 1e-6))

    # ---- stopping -----------------------------------------------------------------------------
    def stop_drives(self, timeout_s: float = 1.0) -> list[str]:
        """Bring every drive the host commanded to a stop with its power stage off: quick stop,
        wait for standstill (or the drive leaving its powered states), disable voltage, and
        wait to see a state with the power off (the drive applies its brake before it leaves
        Operation enabled or Quick stop active). Returns what could not be confirmed, one line
        per drive; never raises for a drive that does not answer."""
        self.stops += 1  # (an action begun before this call is ended by it: hal_hil/hand.py)
        links = [lk for lk in self.joints.values() if lk.commanded]
        if not links or self.closed:
            return []
        # from here on the drives are the master's to stop: what they report while they do
        # (a SYNC-loss EMCY once SYNC ends, a lost heartbeat) is logged, and no device reacts
        # to it with controlwords of its own after the last disable voltage
        self.stopping = True
        clock = self.clock

        def send_all(cw: int) -> None:
            for lk in links:
                if lk.failed is None or lk.powered:
                    try:
                        self.controlword(lk.cfg.node_id, cw)
                    except can.CanError as exc:
                        logger.error("%s: cannot send controlword: %s", drive_sdo.who(lk), exc)

        def quiet(lk: JointLink) -> bool:
            return not lk.powered or lk.at_standstill() or lk.silent()

        send_all(cia402.QUICK_STOP)
        # then disable voltage whatever came of it: the drive ramps down per 0x605C itself
        with contextlib.suppress(HostTimeoutError):
            clock.wait_until(lambda: all(quiet(lk) for lk in links), timeout_s / 2,
                             "standstill after quick stop")
        send_all(cia402.DISABLE_VOLTAGE)
        for lk in links:
            lk.commanded = False

        def off(lk: JointLink) -> bool:
            return lk.disabled_seen() or lk.silent()

        with contextlib.suppress(HostTimeoutError):
            clock.wait_until(lambda: all(off(lk) for lk in links), timeout_s,
                             "every drive's power stage off")
        for lk in links:
            if not off(lk):
                self._statusword_by_sdo(lk)
        problems = []
        for lk in links:
            if lk.silent() and not lk.disabled_seen():
                problems.append(f"{drive_sdo.who(lk)} not answering (last seen "
                                f"{cia402.describe(lk.statusword)})")
            elif not lk.disabled_seen():
                problems.append(f"{drive_sdo.who(lk)} still {cia402.describe(lk.statusword)}")
        for p in problems:
            logger.error("%s", p)
        return problems

    def _statusword_by_sdo(self, link: JointLink) -> None:
        """A drive's TPDOs can stop while it lives (its SYNC lost, it left Operational): its
        statusword 0x6041 is always readable by SDO, so ask before calling it unconfirmed."""
        try:
            link.values[STATUSWORD] = int(self.read(link, STATUSWORD))
        except MasterError as exc:
            logger.error("%s", exc)

    def close(self) -> None:
        """Stop every drive the host commanded, then SYNC, then the heartbeat (last)."""
        if self.closed:
            return
        try:
            self.stop_drives()
        finally:
            for cancel in reversed(self._cancels):  # SYNC first, the heartbeat last
                cancel()
            self._cancels.clear()
            self.running = False
            self.closed = True
            self._unlisten()
