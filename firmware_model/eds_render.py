"""Rendering an object table as an EDS file (CiA 306): one writer for every node's EDS.

The drive's EDS files (``tools/make_eds.py`` from ``object_map.py``) and the wrist sensor's
(``ft_sensor_objects.py``) are rendered here from their object tables, so an EDS cannot disagree
with the firmware that binds the same table, and the two files share one format: [FileInfo],
[DeviceInfo], [DummyUsage], the three object lists, then each object and its sub-indices.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from firmware_model.object_map import Obj, Var

MANDATORY = (0x1000, 0x1001, 0x1018)


@dataclass(frozen=True)
class DeviceInfo:
    """What the [FileInfo] and [DeviceInfo] sections say of the device."""

    file_name: str
    description: str
    created_by: str
    vendor_name: str
    vendor_id: int
    product_name: str
    product_code: int
    rpdos: int
    tpdos: int
    dummies: tuple[int, ...] = (0, 1, 1, 1, 1, 1, 1)  # Dummy0001..0007 usable for mapping


def var_lines(v: Var, object_type: str = "0x7") -> list[str]:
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


def render(objs: Sequence[Obj], info: DeviceInfo) -> str:
    """The EDS text of ``objs`` (sorted by index) for the device ``info`` describes."""
    out = [
        "[FileInfo]", f"FileName={info.file_name}", "FileVersion=1", "FileRevision=1",
        "EDSVersion=4.0", f"Description={info.description}", f"CreatedBy={info.created_by}",
        "",
        "[DeviceInfo]", f"VendorName={info.vendor_name}", f"VendorNumber=0x{info.vendor_id:08X}",
        f"ProductName={info.product_name}", f"ProductNumber=0x{info.product_code:08X}",
        "RevisionNumber=0x00010000", "BaudRate_125=1", "BaudRate_250=1", "BaudRate_500=1",
        "BaudRate_1000=1", "SimpleBootUpMaster=0", "SimpleBootUpSlave=1", "Granularity=8",
        "DynamicChannelsSupported=0", "GroupMessaging=0", f"NrOfRXPDO={info.rpdos}",
        f"NrOfTXPDO={info.tpdos}", "LSS_Supported=0", "",
        "[DummyUsage]", *[f"Dummy000{i}={u}" for i, u in enumerate(info.dummies, 1)], "",
    ]
    sections = {
        "MandatoryObjects": [o for o in objs if o.index in MANDATORY],
        "OptionalObjects": [o for o in objs if o.index < 0x2000 and o.index not in MANDATORY]
        + [o for o in objs if o.index >= 0x6000],
        "ManufacturerObjects": [o for o in objs if 0x2000 <= o.index < 0x6000],
    }
    for name, members in sections.items():
        out += [f"[{name}]", f"SupportedObjects={len(members)}"]
        out += [f"{i}=0x{o.index:04X}" for i, o in enumerate(members, 1)]
        out.append("")
    for o in objs:
        out.append(f"[{o.index:04X}]")
        if o.kind == "var":
            assert o.var is not None
            out.extend(var_lines(o.var))
        else:
            out += [f"ParameterName={o.name}",
                    "ObjectType=0x8" if o.kind == "array" else "ObjectType=0x9",
                    f"SubNumber={len(o.subs)}"]
        out.append("")
        for s, v in sorted(o.subs.items()):
            out.append(f"[{o.index:04X}sub{s:X}]")
            out.extend(var_lines(v))
            out.append("")
    return "\n".join(out)
