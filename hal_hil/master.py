"""The host's CANopen master: boot, configure and watch a robot of CiA 402 drives.

What a careful integrator does, with canopen's SDO client and raw PDO frames:

* **boot**: reset every node (NMT 0x81) and wait for each boot-up; check each identity
  (0x1018 vendor and product) against its EDS;
* **configure** by SDO: the PDO layout the host decodes (remapped by the CiA 301 procedure, so
  any CiA 402 drive works: RPDO1 controlword + mode, RPDO2 target position + torque offset
  latched at SYNC, TPDO1 statusword + position + mode at every SYNC, TPDO3 segment progress in
  segment mode), the drive's heartbeat (0x1017), its watch on the master's (0x1016), the SYNC
  period (0x1006); then NMT start;
* **run**: produce SYNC (a timer of the bus's virtual clock; in real time the kernel's
  broadcast manager on SocketCAN, else a deadline-paced thread), produce the master's heartbeat,
  consume the drives' heartbeats (a silent drive is *lost*), turn EMCY into a joint error with
  its code, and notice a drive that boots again mid-run (handled by :meth:`service`, outside the
  frame callback, so the master never blocks inside the bus).

It imports nothing of the simulation: the same code drives real drives on a real adapter.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import canopen

from hal_hil.clock import Clock, HostTimeoutError, WallClock
from hal_hil.config import JointConfig, RobotConfig
from hal_hil.estimation import JointEstimator

logger = logging.getLogger(__name__)

PDO_INVALID = 0x80000000
DRIVE_MODES = {0: "none", 1: "profile position", 8: "cyclic synchronous position",
               -1: "segment tables"}


class MasterError(RuntimeError):
    """A drive that does not boot, answers the wrong identity, or refuses its configuration."""


@dataclass
class JointLink:
    """The master's view of one drive: what its PDOs, heartbeats and EMCYs last said."""

    cfg: JointConfig
    node: canopen.RemoteNode
    estimator: JointEstimator
    rated_torque: float = 1.0  # N m (0x6076), to scale the torque offset
    statusword: int = 0
    position_counts: int = 0
    mode_display: int = 0
    joint_status: int = 0  # segment mode: 0x2310
    segment: int = 0
    then_tag: int = 0
    nmt_state: int | None = None
    last_heartbeat: float | None = None
    error_code: int = 0
    error_register: int = 0
    lost: bool = False
    rebooted: bool = False
    tpdo_count: int = 0
    emcy_log: list[int] = field(default_factory=list)

    @property
    def position(self) -> float:
        return self.position_counts / self.cfg.counts_per_unit


class Master:
    def __init__(self, cfg: RobotConfig, bus: can.BusABC, clock: Clock) -> None:
        self.cfg = cfg
        self.bus = bus
        self.clock = clock
        self.net = canopen.Network(bus)
        self._notifier: can.Notifier | None = None
        if hasattr(bus, "add_listener"):  # a bus that delivers synchronously (virtual time)
            bus.add_listener(self._notify)
        else:
            self._notifier = can.Notifier(bus, [canopen.network.MessageListener(self.net)])
        self.joints: dict[int, JointLink] = {}
        for jc in cfg.joints:
            node = self.net.add_node(canopen.RemoteNode(jc.node_id, str(jc.eds)))
            est = JointEstimator(jc.name, cfg.sync_period_us * 1e-6, jc.counts_per_unit)
            link = JointLink(jc, node, est)
            self.joints[jc.node_id] = link
            self.net.subscribe(0x700 + jc.node_id, self._on_heartbeat)
            self.net.subscribe(0x080 + jc.node_id, self._on_emcy)
            self.net.subscribe(0x180 + jc.node_id, self._on_tpdo1)
            self.net.subscribe(0x380 + jc.node_id, self._on_tpdo3)
        self.on_emcy: Callable[[JointLink, int], None] | None = None
        self.on_lost: Callable[[JointLink], None] | None = None
        # called after SYNC k went out, to send what the drives latch at SYNC k + 1
        self.on_sync: list[Callable[[int], None]] = []
        self.sync_count = 0
        self._cancels: list[Callable[[], None]] = []
        self._sync_task: can.CyclicSendTaskABC | None = None
        self._booted: set[int] = set()
        self.running = False

    # ---- frames in --------------------------------------------------------------------------
    def _notify(self, msg: can.Message) -> None:
        if not msg.is_error_frame:
            self.net.notify(msg.arbitration_id, msg.data, msg.timestamp)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 1:
            return
        link = self.joints[can_id - 0x700]
        link.nmt_state = data[0]
        link.last_heartbeat = self.clock.now()
        if data[0] == 0x00:  # boot-up
            self._booted.add(link.cfg.node_id)
            if self.running and not link.rebooted:
                link.rebooted = True
                logger.warning("node %d (%s) booted again mid-run", link.cfg.node_id,
                               link.cfg.name)
                self._mark_lost(link)
        elif link.lost and not link.rebooted:
            link.lost = False  # heard again

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 8:
            return
        link = self.joints[can_id - 0x80]
        code, reg = struct.unpack_from("<HB", data)
        link.error_code, link.error_register = code, reg
        link.emcy_log.append(code)
        if code and self.on_emcy is not None:
            self.on_emcy(link, code)

    def _on_tpdo1(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 7:
            return
        link = self.joints[can_id - 0x180]
        link.statusword, link.position_counts, link.mode_display = struct.unpack_from(
            "<HiB", data)
        link.tpdo_count += 1
        jcb = link.estimator.update(link.position)
        jcb.drive = DRIVE_MODES.get(link.mode_display, f"mode {link.mode_display}")

    def _on_tpdo3(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 7:
            return
        link = self.joints[can_id - 0x380]
        link.joint_status, link.segment, link.then_tag = struct.unpack_from("<BHH", data)
        link.estimator.jcb.traj = link.segment

    def _mark_lost(self, link: JointLink) -> None:
        if not link.lost:
            link.lost = True
            if self.on_lost is not None:
                self.on_lost(link)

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

    def controlword(self, node_id: int, cw: int, mode: int) -> None:
        """RPDO1: controlword and mode of operation (event-driven: applied at once)."""
        self.send(0x200 + node_id, struct.pack("<Hb", cw, mode))

    def target(self, node_id: int, position: float, torque_offset: float = 0.0) -> None:
        """RPDO2: target position and torque offset (latched by the drive, applied at SYNC)."""
        link = self.joints[node_id]
        counts = round(position * link.cfg.counts_per_unit)
        permille = round(torque_offset / link.rated_torque * 1000.0)
        permille = max(-32768, min(32767, permille))
        link.estimator.jcb.torque = permille * link.rated_torque / 1000.0  # commanded
        self.send(0x300 + node_id, struct.pack("<ih", counts, permille))

    def _sync(self) -> None:
        self.send(0x080, b"")
        self._after_sync()

    def _after_sync(self) -> None:
        self.sync_count += 1
        for fn in self.on_sync:
            fn(self.sync_count)

    def _on_own_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """SYNC produced by the kernel's broadcast manager, seen on our socket."""
        if self._sync_task is not None:
            self._after_sync()

    # ---- boot and configuration ---------------------------------------------------------------
    def boot(self, timeout_s: float = 5.0) -> None:
        """Reset all nodes, wait for every boot-up, check identities, configure, start."""
        self._booted.clear()
        self.send(0x000, bytes([0x81, 0]))
        ids = set(self.joints)
        try:
            self.clock.wait_until(lambda: ids <= self._booted, timeout_s, "boot-up")
        except HostTimeoutError:
            missing = sorted(ids - self._booted)
            raise MasterError(f"no boot-up from node(s) {missing} within {timeout_s:g} s") \
                from None
        for link in self.joints.values():
            self.configure(link)
        self.send(0x000, bytes([0x01, 0]))
        self.running = True
        if self.cfg.master_heartbeat_ms:
            beat = bytes([0x05])
            hb_id = 0x700 + self.cfg.master_node_id
            self._cancels.append(self.clock.call_every(
                self.cfg.master_heartbeat_ms * 1e-3, lambda: self.send(hb_id, beat)))
        if self.cfg.node_timeout_ms:
            self._cancels.append(self.clock.call_every(
                self.cfg.node_timeout_ms * 1e-3 / 4, self._watch_heartbeats))

    @staticmethod
    def _od_var(link: JointLink, index: int, sub: int) -> canopen.objectdictionary.ODVariable:
        obj = link.node.object_dictionary[index]
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            return obj
        return obj[sub]

    def _sdo_write(self, link: JointLink, index: int, sub: int, value: int | float) -> None:
        try:
            data = self._od_var(link, index, sub).encode_raw(value)
            link.node.sdo.download(index, sub, data)
        except canopen.SdoAbortedError as exc:
            raise MasterError(f"node {link.cfg.node_id} ({link.cfg.name}) refused "
                              f"0x{index:04X}:{sub:02X} = {value!r}: {exc}") from None
        except canopen.SdoCommunicationError as exc:
            raise MasterError(f"node {link.cfg.node_id} ({link.cfg.name}) did not answer "
                              f"0x{index:04X}:{sub:02X}: {exc}") from None

    def download_block(self, link: JointLink, index: int, sub: int, data: bytes) -> None:
        """A large object by SDO block download (about one frame per 7 bytes, one answer per
        127 frames); a drive that has no block transfer gets a segmented one instead."""
        try:
            with link.node.sdo.open(index, sub, "wb", size=len(data),
                                    block_transfer=True) as stream:
                stream.write(data)
        except canopen.SdoAbortedError as exc:
            if exc.code == 0x05040001:  # block transfer not supported: segmented
                self._sdo_write(link, index, sub, data)
                return
            raise MasterError(f"node {link.cfg.node_id} ({link.cfg.name}) refused "
                              f"0x{index:04X}:{sub:02X} ({len(data)} bytes): {exc}") from None
        except canopen.SdoCommunicationError as exc:
            raise MasterError(f"node {link.cfg.node_id} ({link.cfg.name}) did not answer "
                              f"0x{index:04X}:{sub:02X}: {exc}") from None

    def _sdo_read(self, link: JointLink, index: int, sub: int = 0) -> int | float:
        try:
            return self._od_var(link, index, sub).decode_raw(link.node.sdo.upload(index, sub))
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            raise MasterError(f"node {link.cfg.node_id} ({link.cfg.name}): reading "
                              f"0x{index:04X}:{sub:02X} failed: {exc}") from None

    def _map_pdo(self, link: JointLink, comm: int, mapping: int, cob: int, ttype: int,
                 entries: list[int]) -> None:
        """CiA 301 remapping: invalidate, clear, write entries, set count, validate."""
        w = self._sdo_write
        w(link, comm, 1, PDO_INVALID | cob)
        w(link, comm, 2, ttype)
        w(link, mapping, 0, 0)
        for i, e in enumerate(entries, 1):
            w(link, mapping, i, e)
        w(link, mapping, 0, len(entries))
        w(link, comm, 1, cob)

    def configure(self, link: JointLink) -> None:
        jc, nid = link.cfg, link.cfg.node_id
        od = link.node.object_dictionary
        for sub, what in ((1, "vendor"), (2, "product code")):
            expected = od[0x1018][sub].default
            got = self._sdo_read(link, 0x1018, sub)
            if expected is not None and got != expected:
                raise MasterError(f"node {nid} ({jc.name}): identity {what} 0x{got:08X}, "
                                  f"EDS {jc.eds.name} says 0x{expected:08X}")
        self._map_pdo(link, 0x1400, 0x1600, 0x200 + nid, 255, [0x60400010, 0x60600008])
        self._map_pdo(link, 0x1401, 0x1601, 0x300 + nid, 1, [0x607A0020, 0x60B20010])
        self._map_pdo(link, 0x1800, 0x1A00, 0x180 + nid, 1,
                      [0x60410010, 0x60640020, 0x60610008])
        if jc.mode == "segments":  # progress out, segment control in (arming by PDO)
            self._map_pdo(link, 0x1802, 0x1A02, 0x380 + nid, 1,
                          [0x23100008, 0x23110010, 0x23120010, 0x603F0010])
            self._map_pdo(link, 0x1402, 0x1602, 0x400 + nid, 255, [0x23000010])
        self._sdo_write(link, 0x1017, 0, self.cfg.node_heartbeat_ms)
        if self.cfg.drive_timeout_ms:
            self._sdo_write(link, 0x1016, 1,
                            (self.cfg.master_node_id << 16) | self.cfg.drive_timeout_ms)
        self._sdo_write(link, 0x1006, 0, self.cfg.sync_period_us)
        link.rated_torque = self._sdo_read(link, 0x6076) / 1000.0
        link.lost = link.rebooted = False
        link.error_code = 0

    def service(self) -> list[JointLink]:
        """Re-configure drives that booted again (call from the program, not a callback).
        Returns the drives handled; they come back in pre-operational, then started."""
        done = []
        for link in self.joints.values():
            if link.rebooted:
                self.configure(link)
                self.send(0x000, bytes([0x01, link.cfg.node_id]))
                done.append(link)
        return done

    # ---- SYNC ---------------------------------------------------------------------------------
    def start_sync(self) -> None:
        """Produce SYNC. On SocketCAN the kernel's broadcast manager sends it (no user-space
        jitter) and the master follows each one it sees; elsewhere the clock's timer sends it
        (virtual time: exact; real time: a deadline-paced thread)."""
        period = self.cfg.sync_period_us * 1e-6
        if getattr(self.bus, "channel_info", "").startswith("socketcan") and \
                not hasattr(self.bus, "add_listener"):
            self.net.subscribe(0x080, self._on_own_sync)
            self._sync_task = self.bus.send_periodic(
                can.Message(arbitration_id=0x080, data=b"", is_extended_id=False), period)
            self._cancels.append(self._sync_task.stop)
            return
        clock = self.clock
        if isinstance(clock, WallClock):  # its own timer, spinning as configured
            clock = WallClock(spin_s=self.cfg.sync_spin_us * 1e-6)
        self._cancels.append(clock.call_every(period, self._sync))

    def close(self) -> None:
        for cancel in self._cancels:
            cancel()
        self._cancels.clear()
        self.running = False
        if self._notifier is not None:
            self._notifier.stop()
