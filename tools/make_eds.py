"""Generate the object dictionaries of the simulated CiA 402 drive, one per drive profile.

* ``configs/servo_drive.eds``: the full profile (hal-hil's own drive): CiA 301 / CiA 402 objects
  plus the manufacturer objects (segment tables, gains, warning tracks, brake, 0x2000-0x2FFF).
* ``configs/plain_drive.eds``: the plain profile, a standard-only CiA 402 drive as another
  vendor would build it: no manufacturer objects, no torque offset, PP and CSP only, its own
  identity and default PDOs.

The EDS is the single contract between the drive and any master: the node loads it for its own
object dictionary, the host loads it for its SDO/PDO client. Writing it from this table keeps the
hundreds of EDS lines consistent (sub-index counts, data types, defaults); a test checks that the
committed files are what this script writes, so edit the table and run::

    python tools/make_eds.py

Data types are CiA 301 codes. Access types: ro, rw, wo, const. ``pdo`` marks PDO-mappable
entries. ``low``/``high`` become LowLimit/HighLimit, which the node enforces on every write
(SDO abort 0x06090032 / 0x06090031).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

BOOLEAN, I8, I16, I32, U8, U16, U32, REAL32, VSTRING, DOMAIN = (
    0x1, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x8, 0x9, 0xF)


@dataclass
class Var:
    name: str
    dtype: int
    access: str = "rw"
    default: str | None = "0"
    pdo: bool = False
    low: str | None = None
    high: str | None = None


@dataclass
class Obj:
    index: int
    name: str
    kind: str  # "var", "array", "record"
    var: Var | None = None
    subs: dict[int, Var] = field(default_factory=dict)


def var(index: int, name: str, dtype: int, access: str = "rw", default: str | None = "0",
        pdo: bool = False, low: str | None = None, high: str | None = None) -> Obj:
    return Obj(index, name, "var", Var(name, dtype, access, default, pdo, low, high))


def group(index: int, name: str, kind: str, subs: dict[int, Var]) -> Obj:
    highest = max(subs)
    all_subs = {0: Var("Highest sub-index supported", U8, "ro", f"0x{highest:02X}")}
    all_subs.update(subs)
    return Obj(index, name, kind, None, all_subs)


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
    supported_modes: int  # 0x6502
    # default PDOs: (COB-ID, transmission type, mapped entries) per PDO number
    rpdos: tuple[tuple[str, str, tuple[str, ...]], ...]
    tpdos: tuple[tuple[str, str, tuple[str, ...]], ...]
    standard_only: bool  # drop the manufacturer objects and NOT_STANDARD_ONLY


FULL = Variant(
    file_name="servo_drive.eds",
    description="hal-hil simulated CiA 402 servo drive (one joint per node)",
    vendor_name="hal-hil", product_name="hal-hil servo drive",
    vendor_id=0x00000A1A, product_code=0x00000402, serial_base="0x4C000000",
    supported_modes=0x00010081,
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
    supported_modes=0x00000081,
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


def objects(variant: Variant = FULL) -> list[Obj]:
    objs: list[Obj] = []
    add = objs.append
    # ---- CiA 301 communication profile -------------------------------------------------------
    add(var(0x1000, "Device type", U32, "ro", "0x00020192"))
    add(var(0x1001, "Error register", U8, "ro", "0", pdo=True))
    add(group(0x1003, "Pre-defined error field", "array",
              {i: Var(f"Standard error field {i}", U32, "ro", "0") for i in range(1, 9)}))
    objs[-1].subs[0] = Var("Number of errors", U8, "rw", "0")
    add(var(0x1005, "COB-ID SYNC", U32, "rw", "0x00000080"))
    add(var(0x1006, "Communication cycle period", U32, "rw", "0"))
    add(var(0x1007, "Synchronous window length", U32, "rw", "0"))
    add(var(0x1008, "Manufacturer device name", VSTRING, "const", variant.product_name))
    add(var(0x1009, "Manufacturer hardware version", VSTRING, "const", "sim-1"))
    add(var(0x100A, "Manufacturer software version", VSTRING, "const", "0.1.0"))
    add(var(0x1014, "COB-ID EMCY", U32, "rw", "$NODEID+0x80"))
    add(var(0x1015, "Inhibit time EMCY", U16, "rw", "0"))
    add(group(0x1016, "Consumer heartbeat time", "array",
              {1: Var("Consumer heartbeat time 1", U32, "rw", "0"),
               2: Var("Consumer heartbeat time 2", U32, "rw", "0")}))
    add(var(0x1017, "Producer heartbeat time", U16, "rw", "0"))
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
            add(group(comm_base + n, f"{kind}{n + 1} communication parameter", "record", subs))
    for kind, map_base, defaults in (("RPDO", 0x1600, rpdos), ("TPDO", 0x1A00, tpdos)):
        for n, (_, _, entries) in enumerate(defaults):
            subs = {i: Var(f"Mapped object {i}", U32, "rw", "0") for i in range(1, 9)}
            for i, e in enumerate(entries, 1):
                subs[i].default = e
            obj = group(map_base + n, f"{kind}{n + 1} mapping parameter", "record", subs)
            obj.subs[0] = Var("Number of mapped objects", U8, "rw", str(len(entries)))
            add(obj)

    # ---- manufacturer-specific: hal-hil drive objects ----------------------------------------
    add(var(0x2000, "Segment table capacity", U16, "ro", "64"))
    add(group(0x2010, "Joint unit scaling", "record", {
        1: Var("Counts per SI unit", REAL32, "rw", "1000000.0"),
        2: Var("Joint kind (0 revolute, 1 prismatic)", U8, "rw", "0", high="1"),
    }))
    add(var(0x2100, "Location segment table", DOMAIN, "rw", None))
    add(var(0x2101, "Location segments loaded", U16, "ro", "0"))
    add(var(0x2200, "Inertia segment table", DOMAIN, "rw", None))
    add(var(0x2201, "Inertia segments loaded", U16, "ro", "0"))
    add(var(0x2300, "Segment control", U16, "rw", "0", pdo=True))
    add(var(0x2310, "Joint status", U8, "ro", "0", pdo=True))
    add(var(0x2311, "Current location segment", U16, "ro", "0", pdo=True))
    add(var(0x2312, "Last THEN tag reached", U16, "ro", "0", pdo=True))
    add(var(0x2313, "Resting point", REAL32, "ro", "0.0", pdo=True))
    add(var(0x2314, "Inertia control word", U16, "ro", "0", pdo=True))
    add(var(0x2315, "Current inertia segment", U16, "ro", "0", pdo=True))
    add(group(0x2400, "Servo gains", "record", {
        1: Var("Position gain Kp (Nm per unit)", REAL32, "rw", "2000.0"),
        2: Var("Velocity gain Kd (Nm s per unit)", REAL32, "rw", "60.0"),
        3: Var("Integral gain Ki (Nm per unit s)", REAL32, "rw", "20000.0"),
        4: Var("Integral torque limit (Nm)", REAL32, "rw", "10.0"),
    }))
    add(group(0x2500, "Warning tracks", "record", {
        1: Var("Limit L1 (low)", REAL32, "rw", "-3.0"),
        2: Var("Warning track W1 (low)", REAL32, "rw", "-2.8"),
        3: Var("Warning track W2 (high)", REAL32, "rw", "2.8"),
        4: Var("Limit L2 (high)", REAL32, "rw", "3.0"),
    }))
    add(group(0x2600, "Brake", "record", {
        1: Var("Release delay (ms)", U16, "rw", "40"),
        2: Var("Engage delay (ms)", U16, "rw", "30"),
        3: Var("Brake status (0 engaged, 1 releasing, 2 released, 3 engaging)", U8, "ro",
               "0", pdo=True),
    }))
    add(var(0x2700, "Simulated fault (error code; 0 = none)", U16, "rw", "0"))
    add(var(0x2610, "Standstill velocity window (counts/s)", U32, "rw", "2000"))
    add(var(0x2611, "Stop timeout (ms)", U16, "rw", "2000"))

    # ---- CiA 402 device profile --------------------------------------------------------------
    add(var(0x603F, "Error code", U16, "ro", "0", pdo=True))
    add(var(0x6007, "Abort connection option code", I16, "rw", "1", low="0", high="3"))
    add(var(0x6040, "Controlword", U16, "rw", "0", pdo=True))
    add(var(0x6041, "Statusword", U16, "ro", "0", pdo=True))
    add(var(0x605A, "Quick stop option code", I16, "rw", "2", low="0", high="8"))
    add(var(0x605B, "Shutdown option code", I16, "rw", "1", low="0", high="1"))
    add(var(0x605C, "Disable operation option code", I16, "rw", "1", low="0", high="1"))
    add(var(0x605D, "Halt option code", I16, "rw", "1", low="1", high="4"))
    add(var(0x605E, "Fault reaction option code", I16, "rw", "2", low="0", high="4"))
    add(var(0x6060, "Modes of operation", I8, "rw", "0", pdo=True))
    add(var(0x6061, "Modes of operation display", I8, "ro", "0", pdo=True))
    add(var(0x6062, "Position demand value", I32, "ro", "0", pdo=True))
    add(var(0x6064, "Position actual value", I32, "ro", "0", pdo=True))
    add(var(0x6065, "Following error window", U32, "rw", "200000", pdo=True))
    add(var(0x6066, "Following error time out", U16, "rw", "50", pdo=True))
    add(var(0x6067, "Position window", U32, "rw", "2000", pdo=True))
    add(var(0x6068, "Position window time", U16, "rw", "10", pdo=True))
    add(var(0x606C, "Velocity actual value", I32, "ro", "0", pdo=True))
    add(var(0x6071, "Target torque", I16, "rw", "0", pdo=True))
    add(var(0x6072, "Max torque", U16, "rw", "3000", pdo=True))
    add(var(0x6076, "Motor rated torque (mNm)", U32, "rw", "10000", low="1"))
    add(var(0x6077, "Torque actual value", I16, "ro", "0", pdo=True))
    add(var(0x607A, "Target position", I32, "rw", "0", pdo=True))
    add(group(0x607D, "Software position limit", "array", {
        1: Var("Min position limit", I32, "rw", "-2147483648"),
        2: Var("Max position limit", I32, "rw", "2147483647"),
    }))
    add(var(0x6081, "Profile velocity", U32, "rw", "1000000", pdo=True))
    add(var(0x6083, "Profile acceleration", U32, "rw", "2000000", pdo=True))
    add(var(0x6084, "Profile deceleration", U32, "rw", "2000000", pdo=True))
    add(var(0x6085, "Quick stop deceleration", U32, "rw", "8000000", pdo=True))
    add(group(0x608F, "Position encoder resolution", "array", {
        1: Var("Encoder increments", U32, "rw", "131072"),
        2: Var("Motor revolutions", U32, "rw", "1"),
    }))
    add(var(0x60B2, "Torque offset", I16, "rw", "0", pdo=True))
    add(group(0x60C2, "Interpolation time period", "record", {
        1: Var("Interpolation time period value", U8, "rw", "10"),
        2: Var("Interpolation time index", I8, "rw", "-3", low="-6", high="0"),
    }))
    add(var(0x60F4, "Following error actual value", I32, "ro", "0", pdo=True))
    add(group(0x60FE, "Digital outputs", "array", {
        1: Var("Physical outputs (bit 0 = set brake)", U32, "ro", "1", pdo=True),
        2: Var("Bit mask", U32, "ro", "0x00000001"),
    }))
    add(var(0x6502, "Supported drive modes", U32, "ro", f"0x{variant.supported_modes:08X}"))
    if variant.standard_only:
        objs = [o for o in objs
                if not 0x2000 <= o.index < 0x6000 and o.index not in NOT_STANDARD_ONLY]
    return sorted(objs, key=lambda o: o.index)


def _var_lines(v: Var, object_type: str = "0x7") -> list[str]:
    lines = [f"ParameterName={v.name}", f"ObjectType={object_type}",
             f"DataType=0x{v.dtype:04X}", f"AccessType={v.access}"]
    if v.default is not None:
        lines.append(f"DefaultValue={v.default}")
    if v.low is not None:
        lines.append(f"LowLimit={v.low}")
    if v.high is not None:
        lines.append(f"HighLimit={v.high}")
    lines.append(f"PDOMapping={1 if v.pdo else 0}")
    return lines


def render(variant: Variant = FULL) -> str:
    objs = objects(variant)
    out = [
        "[FileInfo]",
        f"FileName={variant.file_name}",
        "FileVersion=1",
        "FileRevision=1",
        "EDSVersion=4.0",
        f"Description={variant.description}",
        "CreatedBy=tools/make_eds.py",
        "",
        "[DeviceInfo]",
        f"VendorName={variant.vendor_name}",
        f"VendorNumber=0x{variant.vendor_id:08X}",
        f"ProductName={variant.product_name}",
        f"ProductNumber=0x{variant.product_code:08X}",
        "RevisionNumber=0x00010000",
        "BaudRate_125=1",
        "BaudRate_250=1",
        "BaudRate_500=1",
        "BaudRate_1000=1",
        "SimpleBootUpMaster=0",
        "SimpleBootUpSlave=1",
        "Granularity=8",
        "DynamicChannelsSupported=0",
        "GroupMessaging=0",
        "NrOfRXPDO=4",
        "NrOfTXPDO=4",
        "LSS_Supported=0",
        "",
        "[DummyUsage]",
        "Dummy0001=0",
        "Dummy0002=1",
        "Dummy0003=1",
        "Dummy0004=1",
        "Dummy0005=1",
        "Dummy0006=1",
        "Dummy0007=1",
        "",
    ]
    sections = {
        "MandatoryObjects": [o for o in objs if o.index in (0x1000, 0x1001, 0x1018)],
        "OptionalObjects": [o for o in objs if o.index < 0x2000
                            and o.index not in (0x1000, 0x1001, 0x1018)]
        + [o for o in objs if o.index >= 0x6000],
        "ManufacturerObjects": [o for o in objs if 0x2000 <= o.index < 0x6000],
    }
    for name, members in sections.items():
        out.append(f"[{name}]")
        out.append(f"SupportedObjects={len(members)}")
        for i, o in enumerate(members, 1):
            out.append(f"{i}=0x{o.index:04X}")
        out.append("")
    for o in objs:
        out.append(f"[{o.index:04X}]")
        if o.kind == "var":
            assert o.var is not None
            out.extend(_var_lines(o.var))
        else:
            out.append(f"ParameterName={o.name}")
            out.append("ObjectType=0x8" if o.kind == "array" else "ObjectType=0x9")
            out.append(f"SubNumber={len(o.subs)}")
        out.append("")
        for s, v in sorted(o.subs.items()):
            out.append(f"[{o.index:04X}sub{s:X}]")
            out.extend(_var_lines(v))
            out.append("")
    return "\n".join(out)


def main() -> int:
    configs = Path(__file__).resolve().parent.parent / "configs"
    for variant in VARIANTS:
        target = configs / variant.file_name
        target.write_text(render(variant))
        print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
