"""The drive's object map as data: every object, what it is and what a write to it does.

One table serves both sides of the contract, so they cannot disagree: ``tools/make_eds.py``
renders it as the EDS files a master loads (``configs/servo_drive.eds`` for the full profile,
``configs/plain_drive.eds`` for the plain one), and the node (``node_objects.py``) binds its
reads and writes from it. Per object: index, sub-indices, CiA 301 data type, access (ro, rw,
wo, const), PDO-mappable, default, LowLimit/HighLimit (the node enforces them on every write:
SDO abort 0x06090032 / 0x06090031), and

* ``read``: a live value, answered by the node's getter of that name (statusword, actual
  values, segment progress, the error history);
* ``write``: the node's write action of that name, run before a write is stored (it may refuse
  the write with an SDO abort and the value is then not stored): ``param`` (the drive's
  parameters are recomputed from the dictionary, ``locked`` ones refused while the power stage
  is enabled), ``pdo`` (the PDO engine's), or a named action (``controlword``, ``mode``,
  ``target_position``, ...);
* ``command``: a command object (controlword, segment control, tables, the error history, the
  simulated fault): its write acts once and is not replayed at a reset, and it cannot be part of
  a drive's stored commissioning. Every other write action is configuration: replayed with the
  restored value after every reset, so a stored value acts as if written after boot.

Data types are CiA 301 codes.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

from firmware_model import hardware_monitors

BOOLEAN, I8, I16, I32, U8, U16, U32, REAL32, VSTRING, DOMAIN = (
    0x1, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x8, 0x9, 0xF)


@dataclass
class Var:
    """One entry (a variable, or one sub-index of an array or record)."""

    name: str
    dtype: int
    access: str = "rw"
    default: str | None = "0"
    pdo: bool = False
    low: str | None = None
    high: str | None = None
    read: str | None = None  # a live value: the node's getter of this name answers reads


@dataclass
class Obj:
    """One object: its entries and what a write to it does."""

    index: int
    name: str
    kind: str  # "var", "array", "record"
    var: Var | None = None
    subs: dict[int, Var] = field(default_factory=dict)
    write: str | None = None  # the node's write action of this name (see WRITE_ACTIONS)
    command: bool = False  # a command, not configuration: not replayed, never stored
    locked: bool = False  # refused (0x08000022) while the power stage is enabled

    def entries(self) -> list[tuple[int, Var]]:
        return [(0, self.var)] if self.var is not None else sorted(self.subs.items())


def var(index: int, name: str, dtype: int, access: str = "rw", default: str | None = "0",
        pdo: bool = False, low: str | None = None, high: str | None = None, *,
        read: str | None = None, write: str | None = None, command: bool = False,
        locked: bool = False) -> Obj:
    return Obj(index, name, "var", Var(name, dtype, access, default, pdo, low, high, read),
               write=write, command=command, locked=locked)


def group(index: int, name: str, kind: str, subs: dict[int, Var], *,
          write: str | None = None, locked: bool = False) -> Obj:
    highest = max(subs)
    all_subs = {0: Var("Highest sub-index supported", U8, "ro", f"0x{highest:02X}")}
    all_subs.update(subs)
    return Obj(index, name, kind, None, all_subs, write=write, locked=locked)


@dataclass(frozen=True)
class Variant:
    """What differs between the generated EDS files."""

    file_name: str
    description: str
    vendor_name: str
    product_name: str  # also 0x1008
    vendor_id: int
    product_code: int
    serial_base: str  # 0x1018:04 = $NODEID + this
    modes: frozenset[int]  # 0x6502 is made from these (SUPPORTED_MODE_BITS)
    # default PDOs: (COB-ID, transmission type, mapped entries) per PDO number
    rpdos: tuple[tuple[str, str, tuple[str, ...]], ...]
    tpdos: tuple[tuple[str, str, tuple[str, ...]], ...]
    standard_only: bool  # drop the manufacturer objects and NOT_STANDARD_ONLY


# 0x6502 supported drive modes: the bit of each mode (CiA 402 6.3.3; bits 16.. manufacturer)
SUPPORTED_MODE_BITS = {1: 0, 3: 2, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9, -1: 16}

FULL = Variant(
    file_name="servo_drive.eds",
    description="hal-hil simulated CiA 402 servo drive (one joint per node)",
    vendor_name="hal-hil", product_name="hal-hil servo drive",
    vendor_id=0x00000A1A, product_code=0x00000402, serial_base="0x4C000000",
    modes=frozenset({0, 1, 8, 10, -1}),
    rpdos=(("$NODEID+0x200", "0xFF", ("0x60400010", "0x60600008")),
           ("$NODEID+0x300", "0x01", ("0x607A0020", "0x60B20010")),
           ("$NODEID+0x80000400", "0xFF", ("0x23000010",)),
           ("$NODEID+0x80000500", "0xFF", ())),
    tpdos=(("$NODEID+0x180", "0x01", ("0x60410010", "0x60640020", "0x60610008")),
           ("$NODEID+0x80000280", "0x01", ("0x606C0020", "0x60770010")),
           ("$NODEID+0x80000380", "0x01",
            ("0x23100008", "0x23110010", "0x23120010", "0x603F0010")),
           ("$NODEID+0x80000480", "0xFF", ())),
    standard_only=False,
)

PLAIN = Variant(
    file_name="plain_drive.eds",
    description="plain CiA 402 drive: standard objects only, profile position and CSP",
    vendor_name="Plain Drives", product_name="plain CiA 402 drive",
    vendor_id=0x00000ABC, product_code=0x00005020, serial_base="0x50200000",
    modes=frozenset({0, 1, 8}),
    rpdos=(("$NODEID+0x200", "0xFF", ("0x60400010", "0x60600008")),
           ("$NODEID+0x300", "0x01", ("0x607A0020",)),
           ("$NODEID+0x80000400", "0xFF", ()),
           ("$NODEID+0x80000500", "0xFF", ())),
    tpdos=(("$NODEID+0x180", "0x01", ("0x60410010", "0x60640020", "0x60610008")),
           ("$NODEID+0x80000280", "0x01", ("0x606C0020", "0x60770010")),
           ("$NODEID+0x80000380", "0x01", ()),
           ("$NODEID+0x80000480", "0xFF", ())),
    standard_only=True,
)

VARIANTS = (FULL, PLAIN)

# CiA 402 objects the plain drive does not have: torque offset, torque target (no torque modes)
NOT_STANDARD_ONLY = (0x60B1, 0x60B2, 0x6071)


def supported_modes_mask(modes: frozenset[int]) -> int:
    """0x6502 for the modes a drive offers (CiA 402: one bit per mode; mode 0 has none)."""
    return sum(1 << SUPPORTED_MODE_BITS[m] for m in modes if m)


@functools.lru_cache(maxsize=4)
def objects(variant: Variant = FULL) -> tuple[Obj, ...]:
    """Every object of ``variant``'s dictionary, by index (FULL: every object the firmware
    has; a profile's internal objects are those its own variant drops)."""
    objs: list[Obj] = []
    for section in (_communication, _manufacturer, _device_profile):
        section(objs.append, variant)
    if variant.standard_only:
        objs = [o for o in objs
                if not 0x2000 <= o.index < 0x6000 and o.index not in NOT_STANDARD_ONLY]
    return tuple(sorted(objs, key=lambda o: o.index))


def _communication(add: Callable[[Obj], None], variant: Variant) -> None:
    """CiA 301: the communication profile area (0x1000-0x1FFF)."""
    add(var(0x1000, "Device type", U32, "ro", "0x00020192"))
    add(var(0x1001, "Error register", U8, "ro", "0", pdo=True, read="error_register"))
    history = group(0x1003, "Pre-defined error field", "array",
                    {i: Var(f"Standard error field {i}", U32, "ro", "0", read="error_field")
                     for i in range(1, 9)}, write="error_history")
    history.subs[0] = Var("Number of errors", U8, "rw", "0", read="error_count")
    history.command = True  # only "0" (clear the history) may be written
    add(history)
    add(var(0x1005, "COB-ID SYNC", U32, "rw", "0x00000080", write="sync_cob_id"))
    add(var(0x1006, "Communication cycle period", U32, "rw", "0", write="cycle_period"))
    add(var(0x1007, "Synchronous window length", U32, "rw", "0"))
    add(var(0x1008, "Manufacturer device name", VSTRING, "const", variant.product_name))
    add(var(0x1009, "Manufacturer hardware version", VSTRING, "const", "sim-1"))
    add(var(0x100A, "Manufacturer software version", VSTRING, "const", "0.1.0"))
    add(var(0x1014, "COB-ID EMCY", U32, "rw", "$NODEID+0x80", write="emcy_cob_id"))
    add(var(0x1015, "Inhibit time EMCY", U16, "rw", "0", write="emcy_inhibit"))
    add(group(0x1016, "Consumer heartbeat time", "array",
              {1: Var("Consumer heartbeat time 1", U32, "rw", "0"),
               2: Var("Consumer heartbeat time 2", U32, "rw", "0")},
              write="heartbeat_consumer"))
    add(var(0x1017, "Producer heartbeat time", U16, "rw", "0", write="heartbeat_producer"))
    add(group(0x1018, "Identity object", "record", {
        1: Var("Vendor-ID", U32, "ro", f"0x{variant.vendor_id:08X}"),
        2: Var("Product code", U32, "ro", f"0x{variant.product_code:08X}"),
        3: Var("Revision number", U32, "ro", "0x00010000"),
        4: Var("Serial number", U32, "ro", f"$NODEID+{variant.serial_base}"),
    }))
    rpdos, tpdos = variant.rpdos, variant.tpdos
    for kind, comm_base, defaults in (("RPDO", 0x1400, rpdos), ("TPDO", 0x1800, tpdos)):
        for n, (cob, ttype, _) in enumerate(defaults):
            subs = {1: Var(f"COB-ID used by {kind}", U32, "rw", cob),
                    2: Var("Transmission type", U8, "rw", ttype)}
            if kind == "TPDO":
                subs[3] = Var("Inhibit time", U16, "rw", "0")
                subs[5] = Var("Event timer", U16, "rw", "0")
            add(group(comm_base + n, f"{kind}{n + 1} communication parameter", "record", subs,
                      write="pdo"))
    for kind, map_base, defaults in (("RPDO", 0x1600, rpdos), ("TPDO", 0x1A00, tpdos)):
        for n, (_, _, entries) in enumerate(defaults):
            subs = {i: Var(f"Mapped object {i}", U32, "rw", "0") for i in range(1, 9)}
            for i, e in enumerate(entries, 1):
                subs[i].default = e
            obj = group(map_base + n, f"{kind}{n + 1} mapping parameter", "record", subs,
                        write="pdo")
            obj.subs[0] = Var("Number of mapped objects", U8, "rw", str(len(entries)))
            add(obj)


def _manufacturer(add: Callable[[Obj], None], variant: Variant) -> None:
    """hal-hil's manufacturer-specific objects (0x2000-0x5FFF)."""
    add(var(0x2000, "Segment table capacity", U16, "ro", "64", write="param"))
    add(group(0x2010, "Joint unit scaling", "record", {
        1: Var("Counts per SI unit", REAL32, "rw", "1000000.0"),
        2: Var("Joint kind (0 revolute, 1 prismatic)", U8, "rw", "0", high="1"),
    }, write="param", locked=True))
    add(var(0x2100, "Location segment table", DOMAIN, "rw", None, read="location_table",
            write="location_table", command=True))
    add(var(0x2101, "Location segments loaded", U16, "ro", "0", read="location_count"))
    add(var(0x2200, "Inertia segment table", DOMAIN, "rw", None, read="inertia_table",
            write="inertia_table", command=True))
    add(var(0x2201, "Inertia segments loaded", U16, "ro", "0", read="inertia_count"))
    add(var(0x2300, "Segment control", U16, "rw", "0", pdo=True, write="segment_control",
            command=True))
    add(var(0x2310, "Joint status", U8, "ro", "0", pdo=True, read="joint_status"))
    add(var(0x2311, "Current location segment", U16, "ro", "0", pdo=True,
            read="location_segment"))
    add(var(0x2312, "Last THEN tag reached", U16, "ro", "0", pdo=True, read="then_tag"))
    add(var(0x2313, "Resting point", REAL32, "ro", "0.0", pdo=True, read="resting_point"))
    add(var(0x2314, "Inertia control word", U16, "ro", "0", pdo=True, read="inertia_control"))
    add(var(0x2315, "Current inertia segment", U16, "ro", "0", pdo=True,
            read="inertia_segment"))
    add(group(0x2400, "Servo gains", "record", {
        1: Var("Position gain Kp (Nm per unit)", REAL32, "rw", "2000.0"),
        2: Var("Velocity gain Kd (Nm s per unit)", REAL32, "rw", "60.0"),
        3: Var("Integral gain Ki (Nm per unit s)", REAL32, "rw", "20000.0"),
        4: Var("Integral torque limit (Nm)", REAL32, "rw", "10.0"),
    }, write="param"))
    add(group(0x2500, "Warning tracks", "record", {
        1: Var("Limit L1 (low)", REAL32, "rw", "-3.0"),
        2: Var("Warning track W1 (low)", REAL32, "rw", "-2.8"),
        3: Var("Warning track W2 (high)", REAL32, "rw", "2.8"),
        4: Var("Limit L2 (high)", REAL32, "rw", "3.0"),
    }, write="param"))
    add(group(0x2600, "Brake", "record", {
        1: Var("Release delay (ms)", U16, "rw", "40"),
        2: Var("Engage delay (ms)", U16, "rw", "30"),
        3: Var("Brake status (0 engaged, 1 releasing, 2 released, 3 engaging)", U8, "ro",
               "0", pdo=True, read="brake_status"),
    }, write="param"))
    add(var(0x2700, "Simulated fault (error code; 0 = none)", U16, "rw", "0",
            write="simulated_fault", command=True))
    add(var(0x2610, "Standstill velocity window (counts/s)", U32, "rw", "2000", write="param"))
    add(var(0x2611, "Stop timeout (ms)", U16, "rw", "2000", write="param"))
    for i in range(hardware_monitors.COUNT):  # the hardware on-monitors (docs/protocol.md)
        add(group(0x2800 + i, f"Hardware monitor {i}", "record", {
            1: Var("Monitored object (0x6064, 0x606C, 0x6077, 0x60F4; 0 none)", U16, "rw",
                   "0"),
            2: Var("Comparison (1 above, 2 below, 3 magnitude above)", U8, "rw", "1", low="1",
                   high="3"),
            3: Var("Threshold (the monitored object's units)", I32, "rw", "0"),
            4: Var("Action (0 report, 1 halt, 2 quick stop)", U8, "rw", "0", low="0",
                   high="2"),
        }, write=f"monitor_{i}"))
    add(var(0x2810, "Hardware monitors enabled (bit i: monitor i)", U8, "rw", "0", pdo=True,
            high=f"0x{(1 << hardware_monitors.COUNT) - 1:02X}", write="monitors_enabled",
            command=True))
    add(var(0x2811, "Hardware monitors tripped (bit i: monitor i)", U8, "ro", "0", pdo=True,
            read="monitors_tripped"))


def _device_profile(add: Callable[[Obj], None], variant: Variant) -> None:
    """CiA 402: the drive profile's objects (0x6000-)."""
    add(var(0x603F, "Error code", U16, "ro", "0", pdo=True, read="error_code"))
    add(var(0x6007, "Abort connection option code", I16, "rw", "1", low="0", high="3"))
    add(var(0x6040, "Controlword", U16, "rw", "0", pdo=True, write="controlword", command=True))
    add(var(0x6041, "Statusword", U16, "ro", "0", pdo=True, read="statusword"))
    add(var(0x605A, "Quick stop option code", I16, "rw", "2", low="0", high="8",
            write="param"))
    add(var(0x605B, "Shutdown option code", I16, "rw", "1", low="0", high="1",
            write="param"))
    add(var(0x605C, "Disable operation option code", I16, "rw", "1", low="0", high="1",
            write="param"))
    add(var(0x605D, "Halt option code", I16, "rw", "1", low="1", high="4",
            write="param"))
    add(var(0x605E, "Fault reaction option code", I16, "rw", "2", low="0", high="4",
            write="param"))
    add(var(0x6060, "Modes of operation", I8, "rw", "0", pdo=True, write="mode"))
    add(var(0x6061, "Modes of operation display", I8, "ro", "0", pdo=True, read="mode_display"))
    add(var(0x6062, "Position demand value", I32, "ro", "0", pdo=True, read="position_demand"))
    add(var(0x6064, "Position actual value", I32, "ro", "0", pdo=True, read="position_actual"))
    add(var(0x6065, "Following error window", U32, "rw", "200000", pdo=True,
            write="param"))
    add(var(0x6066, "Following error time out", U16, "rw", "50", pdo=True,
            write="param"))
    add(var(0x6067, "Position window", U32, "rw", "2000", pdo=True,
            write="param"))
    add(var(0x6068, "Position window time", U16, "rw", "10", pdo=True,
            write="param"))
    add(var(0x606C, "Velocity actual value", I32, "ro", "0", pdo=True, read="velocity_actual"))
    add(var(0x6071, "Target torque", I16, "rw", "0", pdo=True, write="target_torque"))
    add(var(0x6072, "Max torque", U16, "rw", "3000", pdo=True,
            write="param"))
    add(var(0x6076, "Motor rated torque (mNm)", U32, "rw", "10000", low="1", write="param"))
    add(var(0x6077, "Torque actual value", I16, "ro", "0", pdo=True, read="torque_actual"))
    add(var(0x607A, "Target position", I32, "rw", "0", pdo=True, write="target_position"))
    add(group(0x607D, "Software position limit", "array", {
        1: Var("Min position limit", I32, "rw", "-2147483648"),
        2: Var("Max position limit", I32, "rw", "2147483647"),
    }, write="param"))
    add(var(0x6081, "Profile velocity", U32, "rw", "1000000", pdo=True,
            write="param"))
    add(var(0x6083, "Profile acceleration", U32, "rw", "2000000", pdo=True,
            write="param"))
    add(var(0x6084, "Profile deceleration", U32, "rw", "2000000", pdo=True,
            write="param"))
    add(var(0x6085, "Quick stop deceleration", U32, "rw", "8000000", pdo=True,
            write="param"))
    add(group(0x608F, "Position encoder resolution", "array", {
        1: Var("Encoder increments", U32, "rw", "131072"),
        2: Var("Motor revolutions", U32, "rw", "1"),
    }, write="param", locked=True))
    add(var(0x60B2, "Torque offset", I16, "rw", "0", pdo=True, write="torque_offset"))
    add(group(0x60C2, "Interpolation time period", "record", {
        1: Var("Interpolation time period value", U8, "rw", "10"),
        2: Var("Interpolation time index", I8, "rw", "-3", low="-6", high="0"),
    }, write="param"))
    add(var(0x60F4, "Following error actual value", I32, "ro", "0", pdo=True,
            read="following_error"))
    add(group(0x60FE, "Digital outputs", "array", {
        1: Var("Physical outputs (bit 0 = set brake)", U32, "ro", "1", pdo=True,
               read="brake_output"),
        2: Var("Bit mask", U32, "ro", "0x00000001"),
    }))
    add(var(0x6502, "Supported drive modes", U32, "ro",
            f"0x{supported_modes_mask(variant.modes):08X}"))


def find(index: int, variant: Variant = FULL) -> Obj | None:
    """The object ``index`` of ``variant``, or None."""
    return _by_index(variant).get(index)


@functools.lru_cache(maxsize=4)
def _by_index(variant: Variant) -> dict[int, Obj]:
    return {o.index: o for o in objects(variant)}
