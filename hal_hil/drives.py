"""What a drive can do, from its EDS, and the PDO layout the host gives it. No I/O but reading
an EDS (:func:`load_dictionary`: each file parsed once per process).

Vendors differ in which objects their drives have, not in what the objects mean: CiA 402 fixes
the meaning of 0x6000-0x67FF, and the EDS (the file a vendor ships) says which of them this
drive has and which can be mapped into a PDO. :func:`capabilities` reads that from canopen's
object dictionary; :func:`pdo_layout` turns it, with the joint's drive profile from robot.yaml,
into the PDOs the master writes by the CiA 301 remapping procedure and decodes afterwards.

Manufacturer objects (0x2000-0x5FFF) mean different things on different vendors' drives, so the
host recognises this project's segment-table and warning-track objects only where index, type
and object kind all match docs/protocol.md, never by index alone.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import os
import pickle
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import canopen
from canopen.objectdictionary import ODArray, ODRecord, ODVariable
from canopen.objectdictionary.eds import _convert_variable

from hal_hil.cia402 import Mode, modes_supported

# CiA 301 data type -> (struct code, bits) for the types a PDO can carry
PDO_TYPES = {0x01: ("?", 8), 0x02: ("b", 8), 0x03: ("h", 16), 0x04: ("i", 32), 0x05: ("B", 8),
             0x06: ("H", 16), 0x07: ("I", 32), 0x08: ("f", 32)}

STATUSWORD, POSITION_ACTUAL, MODE_DISPLAY = 0x6041, 0x6064, 0x6061
CONTROLWORD, MODE_OF_OPERATION, TARGET_POSITION = 0x6040, 0x6060, 0x607A
TORQUE_OFFSET, VELOCITY_OFFSET = 0x60B2, 0x60B1
TORQUE_ACTUAL = 0x6077  # thousandths of rated torque 0x6076 (CiA 402)
ERROR_CODE = 0x603F
SEGMENT_CONTROL, JOINT_STATUS, SEGMENT_INDEX, THEN_TAG = 0x2300, 0x2310, 0x2311, 0x2312

# This project's segment-table objects (docs/protocol.md), each a VAR: index -> data type
SEGMENT_OBJECTS = {0x2100: 0x0F, 0x2101: 0x06, 0x2200: 0x0F, 0x2300: 0x06, 0x2310: 0x05,
                   0x2311: 0x06, 0x2312: 0x06}
WARNING_TRACKS = 0x2500  # record, sub 1..4 = L1, W1, W2, L2 (REAL32, SI units)
MONITOR_TABLE = 0x2800  # hardware monitor n: record 0x2800 + n, sub 1..4 (docs/protocol.md)
MONITORS_ENABLED = 0x2810  # U8, bit n enables monitor n

FEED_FORWARD_KINDS = ("auto", "torque", "velocity", "off")


class DriveProfileError(ValueError):
    """A drive profile that this drive's EDS cannot honour; the message names joint and object."""


@dataclass(frozen=True)
class ObjectRef:
    index: int
    sub: int = 0

    def __str__(self) -> str:
        return f"0x{self.index:04X}:{self.sub:02X}"

    @classmethod
    def parse(cls, text: str | int) -> ObjectRef:
        """``0x607A``, ``0x607A:00`` or an integer index."""
        if isinstance(text, int):
            return cls(text)
        idx, _, sub = str(text).partition(":")
        return cls(int(idx, 16), int(sub, 16) if sub else 0)


@dataclass(frozen=True)
class StartupWrite:
    """One SDO write of the drive profile, done after the PDO mapping, before NMT start."""

    ref: ObjectRef
    value: int | float


@dataclass(frozen=True)
class DriveProfile:
    """The per-joint ``drive:`` mapping of robot.yaml (docs/connecting-a-drive.md)."""

    feed_forward: str = "auto"  # auto | torque | velocity | off
    pdo: dict[str, tuple[ObjectRef, ...]] = field(default_factory=dict)  # rpdo2, tpdo1, ...
    startup_sdo: tuple[StartupWrite, ...] = ()
    position_window: float | None = None  # SI units; None: from the encoder resolution
    position_window_ms: int = 10
    brake_release_ms: int = 100
    brake_engage_ms: int = 100
    brake_open_bit: int | None = None  # statusword bit the drive sets while its brake is open
    warning_tracks: str = "auto"  # auto | drive | host


@dataclass(frozen=True)
class Capabilities:
    """What this drive's EDS says it has."""

    objects: frozenset[tuple[int, int]]
    mappable: frozenset[tuple[int, int]]
    types: dict[tuple[int, int], int]
    modes: frozenset[int]
    segment_tables: bool
    warning_tracks: bool
    # hal-hil's hardware on-monitors (0x2800 + n with its 4 entries, and the enable bits of
    # 0x2810; docs/protocol.md section 10): how many; 0 = none, monitor in software instead
    hardware_monitors: int = 0

    def has(self, index: int, sub: int = 0) -> bool:
        return (index, sub) in self.objects


def _variables(od: canopen.ObjectDictionary
               ) -> Iterator[tuple[int, int, ODVariable]]:
    """Every variable, by index then sub-index, as ``od.values()`` and each record's
    ``values()`` give them, from their dictionaries directly (canopen's mapping protocol
    looks each one up by name first: most of the host's boot-time work on a dictionary)."""
    indices = od.indices
    for index in sorted(indices):
        obj = indices[index]
        if isinstance(obj, ODVariable):
            yield obj.index, 0, obj
        elif isinstance(obj, ODRecord | ODArray):
            subs = obj.subindices
            for sub in sorted(subs):
                var = subs[sub]
                yield obj.index, var.subindex, var


# ---- EDS files, parsed once per process ---------------------------------------------------------
# canopen.import_od costs some 30 ms per EDS (configparser), and a rack and its host load the same
# file once per node on each side: twelve parses per embedded boot, per test. The dictionary
# differs between nodes only where a value names $NODEID, so each file is parsed once (for node
# _PARSE_ID), kept pickled (unpickling is a deep copy at a fifth of copy.deepcopy's cost), and
# each caller gets its own copy with its node's $NODEID values worked out as canopen does.
_PARSE_ID = 1


@functools.lru_cache(maxsize=16)
def _pickled(path: str, mtime_ns: int, size: int) -> bytes:
    """The parse of one version of one EDS file (the stat in the key: a rewritten file is
    parsed again)."""
    return pickle.dumps(canopen.import_od(path, _PARSE_ID), protocol=pickle.HIGHEST_PROTOCOL)


def _members(od: canopen.ObjectDictionary) -> Iterator[ODVariable]:
    for obj in od.indices.values():
        if isinstance(obj, ODVariable):
            yield obj
        else:
            yield from obj.subindices.values()


def load_dictionary(eds: str | Path, node_id: int) -> canopen.ObjectDictionary:
    """``canopen.import_od(eds, node_id)``, object for object, without parsing the file again:
    a fresh copy (the caller may change it) of the one parse, its $NODEID defaults and
    parameter values resolved for ``node_id`` by canopen's own conversion."""
    path = str(eds)
    if not path.lower().endswith((".eds", ".dcf")):  # (an EPF has no $NODEID: canopen's own)
        return canopen.import_od(path, node_id)
    st = os.stat(path)
    data = _pickled(path, st.st_mtime_ns, st.st_size)
    # Unpickling makes a few thousand objects that all live on: with the cyclic collector
    # off meanwhile it takes half the time in a big process (a test session's), and a cycle
    # it could have found is left for the collector's next run.
    collecting = gc.isenabled()
    gc.disable()
    try:
        od: canopen.ObjectDictionary = pickle.loads(data)
    finally:
        if collecting:
            gc.enable()
    if node_id == _PARSE_ID:
        return od
    if od.node_id == _PARSE_ID:  # (set from the argument where the file has DeviceComissioning)
        od.node_id = node_id
    for var in _members(od):
        for raw_attr, attr in (("default_raw", "default"), ("value_raw", "value")):
            raw = getattr(var, raw_attr, None)
            if raw is not None and "$NODEID" in raw:
                with contextlib.suppress(ValueError):  # (as canopen's parser: left unset)
                    setattr(var, attr, _convert_variable(node_id, var.data_type, raw))
    return od


def capabilities(od: canopen.ObjectDictionary) -> Capabilities:
    objects, mappable, types = set(), set(), {}
    for index, sub, var in _variables(od):
        objects.add((index, sub))
        types[(index, sub)] = var.data_type
        if var.pdo_mappable:
            mappable.add((index, sub))
    modes = {Mode.NONE}
    if 0x6502 in od and od[0x6502].default is not None:
        modes |= modes_supported(int(od[0x6502].default))
    segs = all(isinstance(od.get(i), ODVariable) and od[i].data_type == t
               for i, t in SEGMENT_OBJECTS.items())
    if segs:
        modes.add(Mode.SEGMENT_TABLES)
    tracks = isinstance(od.get(WARNING_TRACKS), ODRecord) and all(
        types.get((WARNING_TRACKS, s)) == 0x08 for s in (1, 2, 3, 4))
    monitors = 0
    if (MONITORS_ENABLED, 0) in objects:
        while all((MONITOR_TABLE + monitors, s) in objects for s in (1, 2, 3, 4)):
            monitors += 1
    return Capabilities(frozenset(objects), frozenset(mappable), types, frozenset(modes),
                        segs, tracks, monitors)


@dataclass(frozen=True)
class Pdo:
    """One PDO as the host configures it: parameters, COB-ID, transmission type, entries."""

    name: str  # rpdo1 ... tpdo4
    comm: int
    mapping: int
    cob_id: int
    transmission: int
    entries: tuple[ObjectRef, ...]
    codec: struct.Struct

    def mapping_words(self, caps: Capabilities) -> list[int]:
        return [(e.index << 16) | (e.sub << 8) | PDO_TYPES[caps.types[(e.index, e.sub)]][1]
                for e in self.entries]

    @cached_property
    def indices(self) -> tuple[int, ...]:
        """The mapped objects' indices, in the PDO's order."""
        return tuple(e.index for e in self.entries)

    def decode(self, data: bytes) -> dict[int, int | float] | None:
        if len(data) < self.codec.size:
            return None
        return dict(zip(self.indices, self.codec.unpack_from(data), strict=True))


@dataclass(frozen=True)
class PdoLayout:
    rpdos: dict[str, Pdo]
    tpdos: dict[str, Pdo]
    feed_forward: str  # torque | velocity | off (what RPDO2 carries besides the target)

    def all(self) -> list[Pdo]:
        return [*self.rpdos.values(), *self.tpdos.values()]


# name -> (comm index, mapping index, COB-ID base, transmission type)
PDO_SLOTS = {"rpdo1": (0x1400, 0x1600, 0x200, 255), "rpdo2": (0x1401, 0x1601, 0x300, 1),
             "rpdo3": (0x1402, 0x1602, 0x400, 255), "rpdo4": (0x1403, 0x1603, 0x500, 255),
             "tpdo1": (0x1800, 0x1A00, 0x180, 1), "tpdo2": (0x1801, 0x1A01, 0x280, 1),
             "tpdo3": (0x1802, 0x1A02, 0x380, 1), "tpdo4": (0x1803, 0x1A03, 0x480, 1)}


def _pdo(name: str, node_id: int, entries: list[ObjectRef], caps: Capabilities,
         joint: str) -> Pdo:
    comm, mapping, base, ttype = PDO_SLOTS[name]
    fmt, bits = "<", 0
    for e in entries:
        if not caps.has(e.index, e.sub):
            raise DriveProfileError(f"joint {joint}: {name} maps {e}, which the drive's EDS "
                                    "does not have")
        if (e.index, e.sub) not in caps.mappable:
            raise DriveProfileError(f"joint {joint}: {name} maps {e}, which the drive's EDS "
                                    "says is not PDO-mappable")
        code = PDO_TYPES.get(caps.types[(e.index, e.sub)])
        if code is None:
            raise DriveProfileError(f"joint {joint}: {name} maps {e}, of a type a PDO of "
                                    "this host cannot carry")
        fmt += code[0]
        bits += code[1]
    if bits > 64:
        raise DriveProfileError(f"joint {joint}: {name} maps {bits} bits (at most 64)")
    return Pdo(name, comm, mapping, base + node_id, ttype, tuple(entries), struct.Struct(fmt))


def pdo_layout(caps: Capabilities, profile: DriveProfile, node_id: int, joint: str,
               mode: int) -> PdoLayout:
    """The PDOs for one joint: the defaults below, each replaced by the profile's ``pdo`` entry
    of the same name when it has one.

    * rpdo1 (event): controlword 0x6040, mode 0x6060;
    * rpdo2 (latched at SYNC): target position 0x607A, plus the feed-forward object: torque
      offset 0x60B2, else velocity offset 0x60B1, where mappable (``feed_forward`` chooses);
    * rpdo3 (event, segment mode only): segment control 0x2300;
    * tpdo1 (every SYNC): statusword 0x6041, position actual 0x6064, mode display 0x6061;
    * tpdo2 (every SYNC) only where the profile asks for it, e.g. velocity 0x606C and torque
      0x6077 (decoded into the link's ``values``): by default the bus carries one TPDO per
      drive and SYNC (a second one per drive starved hal-sim on the vcan tier's one CPU);
    * tpdo3 (every SYNC, segment mode only): joint status, segment, THEN tag, error code.
    """
    def mappable(index: int) -> bool:
        return (index, 0) in caps.mappable and (index, 0) in caps.types

    if mode not in caps.modes:
        raise DriveProfileError(f"joint {joint}: the drive's EDS does not offer mode {mode}"
                                + (" (segment tables need objects 0x2100, 0x2200, 0x2300, "
                                   "0x2310-0x2312 of docs/protocol.md)"
                                   if mode == Mode.SEGMENT_TABLES else ""))
    ff = profile.feed_forward
    want = {"torque": [TORQUE_OFFSET], "velocity": [VELOCITY_OFFSET], "off": [],
            "auto": [TORQUE_OFFSET, VELOCITY_OFFSET]}[ff]
    ff_obj = next((i for i in want if mappable(i)), None)
    if ff in ("torque", "velocity") and ff_obj is None:
        raise DriveProfileError(f"joint {joint}: feed_forward {ff} needs object "
                                f"0x{want[0]:04X}, which the drive's EDS does not map")
    default: dict[str, list[ObjectRef]] = {
        "rpdo1": [ObjectRef(CONTROLWORD), ObjectRef(MODE_OF_OPERATION)],
        "rpdo2": [ObjectRef(TARGET_POSITION)] + ([ObjectRef(ff_obj)] if ff_obj else []),
        "tpdo1": [ObjectRef(STATUSWORD), ObjectRef(POSITION_ACTUAL)]
        + ([ObjectRef(MODE_DISPLAY)] if mappable(MODE_DISPLAY) else []),
    }
    if mode == Mode.SEGMENT_TABLES:
        default["rpdo3"] = [ObjectRef(SEGMENT_CONTROL)]
        default["tpdo3"] = [ObjectRef(JOINT_STATUS), ObjectRef(SEGMENT_INDEX),
                            ObjectRef(THEN_TAG)] + (
            [ObjectRef(ERROR_CODE)] if mappable(ERROR_CODE) else [])
    chosen = {**default, **{k: list(v) for k, v in profile.pdo.items()}}
    pdos = {name: _pdo(name, node_id, entries, caps, joint)
            for name, entries in chosen.items() if entries}
    for name, needs in (("rpdo1", CONTROLWORD), ("rpdo2", TARGET_POSITION),
                        ("tpdo1", STATUSWORD), ("tpdo1", POSITION_ACTUAL)):
        if needs not in {e.index for e in chosen.get(name, [])}:
            raise DriveProfileError(f"joint {joint}: {name} must map 0x{needs:04X}")
    order = {"rpdo1": ([CONTROLWORD], [CONTROLWORD, MODE_OF_OPERATION]),
             "rpdo2": ([TARGET_POSITION], [TARGET_POSITION, TORQUE_OFFSET],
                       [TARGET_POSITION, VELOCITY_OFFSET]),
             "rpdo3": ([SEGMENT_CONTROL],)}
    for name, allowed in order.items():
        got = [e.index for e in chosen.get(name, [])]
        if got and got not in [list(a) for a in allowed]:
            raise DriveProfileError(
                f"joint {joint}: {name} must map one of "
                + " or ".join("[" + ", ".join(f"0x{i:04X}" for i in a) + "]" for a in allowed))
    rpdo2 = {e.index for e in pdos["rpdo2"].entries}
    carried = "torque" if TORQUE_OFFSET in rpdo2 else "velocity" if VELOCITY_OFFSET in rpdo2 \
        else "off"
    return PdoLayout({k: v for k, v in pdos.items() if k.startswith("r")},
                     {k: v for k, v in pdos.items() if k.startswith("t")}, carried)


def interpolation_period(period_us: int) -> tuple[int, int]:
    """0x60C2: (sub 1 value UNSIGNED8, sub 2 index INTEGER8) with value x 10^index s equal to
    ``period_us`` exactly, the coarsest such pair."""
    for exponent in range(0, -7, -1):
        scale = 10 ** (6 + exponent)  # microseconds per unit of 10^exponent s
        if period_us % scale == 0 and period_us // scale <= 255:
            return period_us // scale, exponent
    raise ValueError(f"SYNC period {period_us} us has no exact 0x60C2 form")
