"""Process data objects on the node side: what canopen's LocalNode does not do.

* RPDOs: a received frame is unpacked by its mapping and each value is written through the
  object store, so a PDO write meets the same range checks and drive handlers as an SDO write.
  Synchronous RPDOs (types 0-240) are latched and applied at the next SYNC; event RPDOs
  (254/255) are applied at once. A write the drive refuses keeps the old value and raises an
  EMCY warning (0x6320); a frame shorter than the mapping raises EMCY 0x8210.
* TPDOs: sent on every n-th SYNC (types 1-240), at SYNC when changed (type 0), or on change
  and on the event timer (254/255) subject to the inhibit time.
* Remapping by SDO, with the CiA 301 procedure enforced: a PDO's mapping can be changed only
  while it is invalid (COB-ID bit 31), entries only while sub-index 0 is 0, and sub-index 0 is
  checked against the entries (mappable, direction, at most 64 bits) when it is set.

Each PDO is compiled once into a ``struct`` format for its whole payload and a list of getters
(TPDO) or entry writers (RPDO: the object store's checks and handler, the object looked up once);
recompiled only when its parameters are written. That keeps the SYNC path free of per-entry
dictionary look-ups.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Final

from canopen.sdo import SdoAbortedError

from firmware_model.object_store import (
    ABORT_INVALID_VALUE,
    ABORT_STATE,
    ABORT_VALUE_TOO_HIGH,
    STRUCT_CODES,
    ObjectStore,
)

PDO_INVALID: Final = 0x80000000  # COB-ID bit 30 (no RTR) is accepted and has no effect: no RTR here
EXTENDED_ID: Final = 0x20000000
ABORT_NOT_MAPPABLE: Final = 0x06040041
ABORT_PDO_LENGTH: Final = 0x06040042
ABORT_PARAM_INCOMPATIBLE: Final = 0x06040043
ABORT_NOT_IN_OD: Final = 0x06020000

EMCY_PDO_LENGTH: Final = 0x8210
EMCY_PDO_LENGTH_EXCEEDED: Final = 0x8220
EMCY_PARAMETER: Final = 0x6320

# CiA 301 7.3.5 restricted CAN-IDs: NMT, the low ids, TIME/EMCY area ends, SDO, LSS/NMT-EC.
RESTRICTED_IDS = (range(0x000, 0x080), range(0x101, 0x181), range(0x581, 0x600),
                  range(0x601, 0x680), range(0x6E0, 0x700), range(0x701, 0x780),
                  range(0x780, 0x800))


def is_restricted(can_id: int) -> bool:
    """True for the CAN-IDs CiA 301 forbids for PDO, SYNC, EMCY and TIME."""
    return any(can_id in r for r in RESTRICTED_IDS)


DUMMY_SIZES = {0x0002: 8, 0x0003: 16, 0x0004: 32, 0x0005: 8, 0x0006: 16, 0x0007: 32}


@dataclass
class CompiledPdo:
    number: int  # 0..3
    cob_id: int
    valid: bool
    trans_type: int
    inhibit_us: int = 0
    event_timer_us: int = 0
    entries: list[tuple[int, int, int]] = field(default_factory=list)  # index, sub, bits
    size: int = 0  # bytes: the mapped lengths added up
    fmt: struct.Struct = field(default_factory=lambda: struct.Struct("<"))  # the payload's
    getters: list[Callable[[], Any]] = field(default_factory=list)  # TPDO: per entry
    # RPDO: per entry (dummies left out) its writer and its bytes in the payload
    writers: list[tuple[Callable[[Any, bytes], None], int, int]] = field(default_factory=list)
    # TPDO run-time state
    sync_count: int = 0
    last_data: bytes | None = None
    last_sent_us: int = -(1 << 62)
    # RPDO run-time state
    latched: bytes | None = None


class PdoEngine:
    """Both directions of PDO for one node."""

    def __init__(self, store: ObjectStore, send: Callable[[int, bytes], None],
                 emcy: Callable[[int], None], rpdos: int = 4, tpdos: int = 4) -> None:
        # how many of each the node's dictionary has (0x1400/0x1600 + n, 0x1800/0x1A00 + n):
        # a drive has four of each, a sensor no RPDO at all (firmware_model/ft_sensor.py)
        self.rpdo_count, self.tpdo_count = rpdos, tpdos
        self.store = store
        self.send = send
        self.emcy = emcy
        self.rpdos: list[CompiledPdo] = []
        self.tpdos: list[CompiledPdo] = []
        self.rx_by_cob: dict[int, CompiledPdo] = {}
        self.event_tpdos: list[CompiledPdo] = []
        self.sync_tpdos: list[CompiledPdo] = []
        self._dirty = True
        for base, count in ((0x1400, rpdos), (0x1600, rpdos), (0x1800, tpdos), (0x1A00, tpdos)):
            for n in range(count):
                store.on_write(base + n, self._make_handler(base, n), config=False)

    # ---- configuration --------------------------------------------------------------------
    def _make_handler(self, base: int, n: int) -> Callable[[int, Any], None]:
        is_tx = base >= 0x1800
        comm = (0x1800 if is_tx else 0x1400) + n
        mapping = (0x1A00 if is_tx else 0x1600) + n

        def handler(sub: int, value: Any) -> None:
            cob = self.store.value(comm, 1)
            valid = not cob & PDO_INVALID
            if base in (0x1400, 0x1800):
                if sub == 1:
                    if value & EXTENDED_ID or is_restricted(value & 0x7FF):
                        raise SdoAbortedError(ABORT_INVALID_VALUE)  # 29-bit or reserved id
                    new_valid = not value & PDO_INVALID
                    if new_valid and not is_tx and any(
                            p.valid and p.cob_id == value & 0x7FF and p.number != n
                            for p in self.rpdos):
                        raise SdoAbortedError(ABORT_INVALID_VALUE)  # another RPDO has it
                    if valid and new_valid and (value & 0x7FF) != (cob & 0x7FF):
                        raise SdoAbortedError(ABORT_INVALID_VALUE)  # change id only when invalid
                    if new_valid and not valid:
                        self._check_mapping(mapping, self.store.value(mapping, 0), is_tx)
                elif sub == 2:
                    if not (value <= 240 or value in (254, 255)):
                        raise SdoAbortedError(ABORT_INVALID_VALUE)  # no RTR-only types
                elif sub == 3 and valid:
                    raise SdoAbortedError(ABORT_INVALID_VALUE)  # inhibit time only when invalid
            else:
                if valid:
                    raise SdoAbortedError(ABORT_STATE)  # mapping only while the PDO is invalid
                if sub == 0:
                    if value > 8:
                        raise SdoAbortedError(ABORT_VALUE_TOO_HIGH)
                    self._check_mapping(mapping, value, is_tx)
                else:
                    if self.store.value(mapping, 0) != 0:
                        raise SdoAbortedError(ABORT_STATE)  # set sub-index 0 to 0 first
                    if value:
                        self._check_entry(value, is_tx)
            self._dirty = True

        return handler

    def _check_entry(self, entry: int, is_tx: bool) -> int:
        index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
        if not is_tx and index in DUMMY_SIZES and sub == 0:
            if bits != DUMMY_SIZES[index]:
                # A dummy entry names a data type (CiA 301: 0x0002-0x0007), whose size is
                # fixed: one of another size cannot be mapped. (Not 0x06070010, which is about
                # the SDO's own data: the entry itself is a well-formed UNSIGNED32.)
                raise SdoAbortedError(ABORT_NOT_MAPPABLE)
            return bits
        try:
            obj = self.store.find_public(index, sub)
        except SdoAbortedError:
            raise SdoAbortedError(ABORT_NOT_IN_OD) from None
        if not obj.pdo_mappable or obj.data_type not in STRUCT_CODES:
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        if (is_tx and not obj.readable) or (not is_tx and not obj.writable):
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        if bits != len(obj):
            raise SdoAbortedError(ABORT_PARAM_INCOMPATIBLE)
        return bits

    def _check_mapping(self, mapping: int, count: int, is_tx: bool) -> None:
        total = 0
        for i in range(1, count + 1):
            entry = self.store.value(mapping, i)
            if not entry:
                raise SdoAbortedError(ABORT_NOT_MAPPABLE)
            total += self._check_entry(entry, is_tx)
        if total > 64:
            raise SdoAbortedError(ABORT_PDO_LENGTH)

    def reconfigure(self) -> None:
        """Mark every PDO for recompilation (after a reset restored the defaults)."""
        self._dirty = True

    version = 0  # bumped on every recompilation: routing tables key on it

    def compile(self) -> None:
        """Recompile every PDO from its parameters, once something marked them changed (a
        write to 0x1400-0x1BFF, a reset).

        A master remaps one PDO at a time and whoever routes frames recompiles after each of
        its writes (the rack: at the next frame), so most PDOs in a recompilation are as they
        were. What a PDO compiles to follows from the stored bytes of its two objects (the
        dictionary, its defaults and the object store's getters do not change, or bump
        ``live_version``), so it is kept by those bytes and copied (``_kept``); only a PDO whose
        bytes changed is read and built object by object again. Every recompilation still
        makes new CompiledPdo objects with their run-time state reset, as before."""
        if not self._dirty:
            return
        self._dirty = False
        self.version += 1
        old_tx = {p.number: p for p in self.tpdos}
        live = self.store.live_indices()
        self.rpdos = [self._compile(0x1400 + n, 0x1600 + n, n, False, live)
                      for n in range(self.rpdo_count)]
        self.tpdos = [self._compile(0x1800 + n, 0x1A00 + n, n, True, live)
                      for n in range(self.tpdo_count)]
        for p in self.tpdos:  # keep run-time counters across a recompilation
            if p.number in old_tx and old_tx[p.number].cob_id == p.cob_id:
                p.last_sent_us = old_tx[p.number].last_sent_us
        self.rx_by_cob = {p.cob_id: p for p in self.rpdos if p.valid}
        self.sync_tpdos = [p for p in self.tpdos if p.valid and p.trans_type <= 240]
        self.event_tpdos = [p for p in self.tpdos if p.valid and p.trans_type >= 254]

    _KEEP = 256  # compiled PDOs kept per engine (then started afresh)
    _kept: dict[tuple[Any, ...], CompiledPdo] | None = None

    def _compile(self, comm: int, mapping: int, n: int, is_tx: bool,
                 live: set[int]) -> CompiledPdo:
        """One PDO compiled: a copy of the one compiled from the same stored bytes (not where
        either object is live: a getter's value is not in the store), else built."""
        if comm in live or mapping in live:
            return self._build(comm, mapping, n, is_tx)
        stored = self.store.data_store
        key = (comm, self.store.live_version, tuple(sorted(stored.get(comm, {}).items())),
               tuple(sorted(stored.get(mapping, {}).items())))
        kept = self._kept
        if kept is None:
            kept = self._kept = {}
        t = kept.get(key)
        if t is None:
            if len(kept) >= self._KEEP:
                kept.clear()
            t = kept[key] = self._build(comm, mapping, n, is_tx)  # (never sent: a template)
        # (every field as the template has it, its run-time state at the defaults: a template
        # is never sent or applied; the lists copied, as a recompilation may not share them)
        return replace(t, entries=list(t.entries), getters=list(t.getters),
                       writers=list(t.writers))

    def _build(self, comm: int, mapping: int, n: int, is_tx: bool) -> CompiledPdo:
        v = self.store.value
        cob = v(comm, 1)
        p = CompiledPdo(number=n, cob_id=cob & 0x7FF, valid=not cob & PDO_INVALID,
                        trans_type=v(comm, 2))
        if is_tx:
            p.inhibit_us = v(comm, 3) * 100
            p.event_timer_us = v(comm, 5) * 1000
        codes = []
        for i in range(1, v(mapping, 0) + 1):
            entry = v(mapping, i)
            index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            p.entries.append((index, sub, bits))
            n = bits // 8
            if not is_tx and index in DUMMY_SIZES and sub == 0:
                codes.append(f"{n}x")  # a dummy entry: its bytes are skipped
            elif is_tx:
                codes.append(STRUCT_CODES[self.store.find(index, sub).data_type])
                p.getters.append(self.store.getter(index, sub))
            else:
                code = self._fixed_code(index, sub)
                if code is not None and struct.calcsize("<" + code) == n:
                    codes.append(code)
                    write = self.store.pdo_writer(index, sub)
                else:  # a default mapping that remapping would refuse (a missing object, the
                    #     wrong length, no fixed size): the generic write, refused per frame
                    codes.append(f"{n}s")
                    write = self._generic_writer(index, sub)
                p.writers.append((write, p.size, p.size + n))
            p.size += n
        p.fmt = struct.Struct("<" + "".join(codes))
        return p

    def _fixed_code(self, index: int, sub: int) -> str | None:
        """The struct code of a fixed-size object, or None (no such object, or no fixed size)."""
        try:
            return STRUCT_CODES.get(self.store.find(index, sub).data_type)
        except SdoAbortedError:
            return None

    def _generic_writer(self, index: int, sub: int) -> Callable[[Any, bytes], None]:
        """An entry written through the store's generic path (its look-up, length check, range
        check and handler): what every entry went through before writers were compiled."""
        set_data = self.store.set_data

        def write(value: Any, raw: bytes) -> None:
            set_data(index, sub, raw)

        return write

    # ---- receive --------------------------------------------------------------------------
    def on_rpdo(self, pdo: CompiledPdo, data: bytes) -> None:
        size = pdo.size
        if len(data) < size:
            self.emcy(EMCY_PDO_LENGTH)
            return
        if len(data) > size:
            self.emcy(EMCY_PDO_LENGTH_EXCEEDED)
            return
        if pdo.trans_type <= 240:
            pdo.latched = bytes(data)
        else:
            self._apply(pdo, data)

    def apply_latched(self) -> None:
        """At SYNC: apply the synchronous RPDOs received since the last SYNC."""
        for pdo in self.rpdos:
            if pdo.latched is not None:
                data, pdo.latched = pdo.latched, None
                self._apply(pdo, data)

    def _apply(self, pdo: CompiledPdo, data: bytes) -> None:
        """Each mapped entry in order, as an SDO write of it would be (one struct unpacks the
        payload); a refused entry keeps its old value and raises EMCY 0x6320."""
        for (write, start, end), value in zip(pdo.writers, pdo.fmt.unpack(data), strict=True):
            try:
                write(value, data[start:end])
            except SdoAbortedError:
                self.emcy(EMCY_PARAMETER)  # refused: the old value stays

    # ---- transmit -------------------------------------------------------------------------
    def _pack(self, pdo: CompiledPdo) -> bytes:
        return pdo.fmt.pack(*[g() for g in pdo.getters])

    def on_sync(self, now_us: int) -> None:
        for pdo in self.sync_tpdos:
            if pdo.trans_type == 0:
                data = self._pack(pdo)
                if data != pdo.last_data:
                    self._transmit(pdo, data, now_us)
                continue
            pdo.sync_count += 1
            if pdo.sync_count >= pdo.trans_type:
                pdo.sync_count = 0
                self._transmit(pdo, self._pack(pdo), now_us)

    def poll_events(self, now_us: int) -> None:
        """Each servo tick: send event TPDOs that changed or whose event timer ran out."""
        for pdo in self.event_tpdos:
            if now_us - pdo.last_sent_us < pdo.inhibit_us:
                continue
            data = self._pack(pdo)
            timer_due = pdo.event_timer_us and now_us - pdo.last_sent_us >= pdo.event_timer_us
            if data != pdo.last_data or timer_due:
                self._transmit(pdo, data, now_us)

    def _transmit(self, pdo: CompiledPdo, data: bytes, now_us: int) -> None:
        pdo.last_data = data
        pdo.last_sent_us = now_us
        self.send(pdo.cob_id, data)

    def reset_counters(self) -> None:
        for pdo in self.tpdos:
            pdo.sync_count = 0
            pdo.last_data = None
        for pdo in self.rpdos:
            pdo.latched = None
