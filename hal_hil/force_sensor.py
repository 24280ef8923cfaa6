"""The host's side of the wrist force/torque sensor node (robot.yaml ``force_sensor:``;
the node: docs/ft-sensor.md).

The sensor is a CiA 301 node of its own, not a drive: the master boots it with the drives (NMT
reset, its boot-up, then :meth:`ForceSensor.configure` before NMT start) and this class watches
it (heartbeat; a boot-up mid-run), configures it from its EDS alone (identity check, the TPDOs
of the EDS written by the CiA 301 remapping procedure, producer heartbeat 0x1017, SYNC period
0x1006, the resolution read back from 0x2A10), and decodes its TPDOs: the six process values
0x7130:01..06 (Fx Fy Fz in counts of 0x2A10:01 N, Tx Ty Tz in counts of 0x2A10:02 N m, in the
sensor's frame). A sample is *complete* once every TPDO of the layout has come for the same
SYNC; :meth:`ForceSensor.wrench` is the last complete one, and :attr:`ForceSensor.sample_sync`
the SYNC it was taken at (the master's ``sync_count`` when SYNC k went out: at ``on_sync(k + 1)``
the sample of SYNC k is in; ``Master.on_feedback`` counts the drives' TPDOs only, so at
``on_feedback(k)`` this one may still be SYNC k - 1's). No SDO while running.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import canopen

from hal_hil import drive_sdo
from hal_hil.config import ForceSensorConfig
from hal_hil.drive_sdo import PDO_INVALID, MasterError, od_var
from hal_hil.drives import PDO_TYPES, load_dictionary

if TYPE_CHECKING:
    from hal_hil.master import Master

logger = logging.getLogger(__name__)

AXIS_OBJECTS = tuple((0x7130, i) for i in range(1, 7))  # CiA 404 AI input PV: Fx .. Tz
RESOLUTION = 0x2A10  # sub 1 N per count, sub 2 N m per count
FULL_SCALE = 32767  # a value at +-full scale is saturated (docs/ft-sensor.md)
EMCY_SATURATED = 0xFF30
NMT_START = 0x01


@dataclass(frozen=True)
class SensorPdo:
    """One TPDO of the sensor as its EDS defines it (and the host writes it)."""

    number: int  # 0-based: 0x1800 + number, 0x1A00 + number
    cob_id: int
    transmission: int
    entries: tuple[tuple[int, int, int], ...]  # index, sub, bits
    codec: struct.Struct


def _default(od: canopen.ObjectDictionary, index: int, sub: int) -> Any:
    """An entry's EDS default (None where the EDS gives none or has no such entry)."""
    try:
        return od_var(od, index, sub).default
    except KeyError:
        return None


def eds_tpdos(od: canopen.ObjectDictionary, where: str) -> list[SensorPdo]:
    """The enabled TPDOs of an EDS's defaults; ``MasterError`` if they do not carry the six
    axes or carry what a PDO of this host cannot decode."""
    out = []
    for n in range(512):
        if 0x1800 + n not in od or 0x1A00 + n not in od:
            continue
        cob = _default(od, 0x1800 + n, 1)
        if cob is None or cob & PDO_INVALID:
            continue
        entries, fmt = [], "<"
        for i in range(1, int(_default(od, 0x1A00 + n, 0) or 0) + 1):
            e = int(_default(od, 0x1A00 + n, i) or 0)
            index, sub, bits = e >> 16, (e >> 8) & 0xFF, e & 0xFF
            try:
                code = PDO_TYPES.get(int(od_var(od, index, sub).data_type or 0))
            except KeyError:
                code = None
            if code is None or code[1] != bits:
                raise MasterError(f"{where}: TPDO{n + 1} maps 0x{index:04X}:{sub:02X} "
                                  f"({bits} bits), which this host cannot decode")
            entries.append((index, sub, bits))
            fmt += code[0]
        out.append(SensorPdo(n, cob & 0x7FF, int(_default(od, 0x1800 + n, 2) or 0),
                             tuple(entries), struct.Struct(fmt)))
    mapped = {(i, s) for p in out for i, s, _ in p.entries}
    missing = [f"0x{i:04X}:{s:02X}" for i, s in AXIS_OBJECTS if (i, s) not in mapped]
    if missing:
        raise MasterError(f"{where}: its EDS's TPDOs do not carry {', '.join(missing)}")
    return out


class ForceSensor:
    """The sensor node as the program sees it: the last complete wrench, its SYNC, its age."""

    def __init__(self, master: Master, cfg: ForceSensorConfig) -> None:
        self.master = master
        self.cfg = cfg
        self.node_id = cfg.node_id
        self.who = f"force sensor {cfg.name} (node {cfg.node_id})"
        od = load_dictionary(cfg.eds, cfg.node_id)
        self.node: canopen.RemoteNode = master.net.add_node(canopen.RemoteNode(cfg.node_id, od))
        self.tpdos = eds_tpdos(od, self.who)
        self._by_cob = {p.cob_id: p for p in self.tpdos}
        self.force_resolution = cfg.force_resolution or self._eds_resolution(od, 1)
        self.torque_resolution = cfg.torque_resolution or self._eds_resolution(od, 2)
        self.booted = False  # a boot-up seen since the master's last reset
        self.configured = False
        self.rebooted = False  # booted again mid-run: call :meth:`service`
        self.lost = False
        self.failed: str | None = None  # why a re-configuration was refused
        self.nmt_state: int | None = None
        self.last_heartbeat: float | None = None
        self.error_code = 0
        self.emcy_log: list[int] = []
        self.counts: tuple[int, ...] = (0,) * 6  # the last complete sample, raw
        self.sample_sync: int | None = None  # the master's SYNC count it was taken at
        self.samples = 0
        self._parts: dict[int, tuple[int, dict[tuple[int, int], Any]]] = {}
        self.on_lost: Callable[[ForceSensor], None] | None = None
        master.net.subscribe(0x700 + cfg.node_id, self._on_heartbeat)
        master.net.subscribe(0x080 + cfg.node_id, self._on_emcy)
        for p in self.tpdos:
            master.net.subscribe(p.cob_id, self._on_tpdo)
        master.on_sync.append(self._on_sync)

    def _eds_resolution(self, od: canopen.ObjectDictionary, sub: int) -> float:
        value = _default(od, RESOLUTION, sub) if RESOLUTION in od else None
        if value is None or not float(value) > 0:
            raise MasterError(f"{self.who}: its EDS has no resolution 0x{RESOLUTION:04X}:"
                              f"{sub:02X}; give force_sensor.{'force' if sub == 1 else 'torque'}"
                              "_resolution in the config")
        return float(value)

    # ---- what the program reads ----------------------------------------------------------
    def wrench(self) -> tuple[float, float, float, float, float, float]:
        """(Fx, Fy, Fz, Tx, Ty, Tz) of the last complete sample: N and N m, sensor frame."""
        c, f, t = self.counts, self.force_resolution, self.torque_resolution
        return (c[0] * f, c[1] * f, c[2] * f, c[3] * t, c[4] * t, c[5] * t)

    def force(self, axis: int) -> float:
        """Force along axis 0, 1, 2 (x, y, z), N."""
        if not 0 <= axis <= 2:
            raise IndexError(f"force axis {axis} (0..2)")
        return self.counts[axis] * self.force_resolution

    def torque(self, axis: int) -> float:
        """Torque about axis 0, 1, 2 (x, y, z), N m."""
        if not 0 <= axis <= 2:
            raise IndexError(f"torque axis {axis} (0..2)")
        return self.counts[3 + axis] * self.torque_resolution

    def magnitude(self) -> float:
        """|F|, N."""
        return math.sqrt(sum(self.force(i) ** 2 for i in range(3)))

    def saturated(self) -> int:
        """Bit i set where axis i of the last sample is at full scale (its true value is at
        least that; the node also says so by EMCY 0xFF30 and 0x6150)."""
        return sum(1 << i for i, c in enumerate(self.counts) if abs(c) >= FULL_SCALE)

    def age(self) -> int | None:
        """SYNCs since the last complete sample's, None before the first."""
        return None if self.sample_sync is None else self.master.sync_count - self.sample_sync

    @property
    def stale(self) -> bool:
        """No complete sample for more than ``stale_syncs`` SYNCs (or none yet), or lost."""
        age = self.age()
        return self.lost or age is None or age > self.cfg.stale_syncs

    # ---- frames in ---------------------------------------------------------------------------
    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        p = self._by_cob[can_id]
        if len(data) < p.codec.size:
            return
        k = self.master.sync_count
        values = dict(zip([(i, s) for i, s, _ in p.entries], p.codec.unpack_from(bytes(data)),
                          strict=True))
        self._parts[p.number] = (k, values)
        if len(self._parts) == len(self.tpdos) and all(
                part[0] == k for part in self._parts.values()):
            merged: dict[tuple[int, int], Any] = {}
            for _, v in self._parts.values():
                merged.update(v)
            self.counts = tuple(int(merged[a]) for a in AXIS_OBJECTS)
            self.sample_sync, self.samples = k, self.samples + 1
            self.master.clock.changed()

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 1:
            return
        self.nmt_state = data[0]
        self.last_heartbeat = self.master.clock.now()
        if data[0] == 0x00:  # boot-up
            self.booted = True
            if self.configured and self.master.running and not self.rebooted:
                logger.warning("%s booted again mid-run", self.who)
                self.rebooted = True
                self._mark_lost()
        elif self.lost and not self.rebooted:
            self.lost = False  # heard again
        self.master.clock.changed()

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 8:
            return
        code = struct.unpack_from("<H", data)[0]
        self.error_code = code
        self.emcy_log.append(code)
        if code:
            logger.warning("%s: EMCY 0x%04X%s", self.who, code,
                           " (measuring range exceeded)" if code == EMCY_SATURATED else "")

    def _on_sync(self, k: int) -> None:
        """Each SYNC: the heartbeat watch (as the master's over the drives)."""
        timeout = self.master.cfg.node_timeout_ms * 1e-3
        seen = self.last_heartbeat
        if self.master.running and timeout and seen is not None and not self.lost and \
                self.master.clock.now() - seen > timeout:
            logger.warning("%s heartbeat lost", self.who)
            self._mark_lost()

    def _mark_lost(self) -> None:
        self.lost = True
        if self.on_lost is not None:
            self.on_lost(self)
        self.master.clock.changed()

    # ---- boot ------------------------------------------------------------------------------
    def configure(self) -> None:
        """After its boot-up, before NMT start: identity, TPDOs from the EDS, heartbeat,
        SYNC period, resolution. A refusal is a :class:`MasterError` naming the write."""
        od = self.node.object_dictionary
        for sub, what in ((1, "vendor"), (2, "product code")):
            expected = _default(od, 0x1018, sub)
            got = self._read(0x1018, sub)
            if expected is not None and got != expected:
                raise MasterError(f"{self.who}: identity {what} 0x{got:08X}, EDS "
                                  f"{self.cfg.eds.name} says 0x{expected:08X}")
        for p in self.tpdos:  # CiA 301 remapping: invalidate, type, clear, entries, count, on
            comm, mapping = 0x1800 + p.number, 0x1A00 + p.number
            self._write(comm, 1, PDO_INVALID | p.cob_id)
            self._write(comm, 2, p.transmission)
            self._write(mapping, 0, 0)
            for i, (index, sub, bits) in enumerate(p.entries, 1):
                self._write(mapping, i, (index << 16) | (sub << 8) | bits)
            self._write(mapping, 0, len(p.entries))
            self._write(comm, 1, p.cob_id)
        self._write(0x1017, 0, self.master.cfg.node_heartbeat_ms)
        if 0x1006 in od:
            self._write(0x1006, 0, self.master.cfg.sync_period_us)
        if RESOLUTION in od:
            if self.cfg.force_resolution is None:
                self.force_resolution = float(self._read(RESOLUTION, 1))
            if self.cfg.torque_resolution is None:
                self.torque_resolution = float(self._read(RESOLUTION, 2))
        self.configured, self.rebooted, self.lost = True, False, False
        self._parts.clear()

    def service(self) -> bool:
        """Re-configure and start the sensor after it booted again mid-run (call from the
        program, never a bus callback; ``Master.service`` does). True when it did; a refusal
        is logged and kept in :attr:`failed` (the sensor stays lost)."""
        if not self.rebooted or self.failed is not None:
            return False
        try:
            self.configure()
        except MasterError as exc:
            self.failed = str(exc)
            logger.error("%s", exc)
            return False
        self.master.nmt(NMT_START, self.node_id)
        return True

    def _write(self, index: int, sub: int, value: Any) -> None:
        drive_sdo.write_to(self.node, self.who, index, sub, value)

    def _read(self, index: int, sub: int) -> Any:
        return drive_sdo.read_from(self.node, self.who, index, sub)


__all__ = ["AXIS_OBJECTS", "ForceSensor", "SensorPdo", "eds_tpdos"]
