"""Generate the object dictionaries of the simulated CiA 402 drive, one per drive profile.

* ``configs/servo_drive.eds``: the full profile (hal-hil's own drive): CiA 301 / CiA 402 objects
  plus the manufacturer objects (segment tables, gains, warning tracks, brake, 0x2000-0x2FFF).
* ``configs/plain_drive.eds``: the plain profile, a standard-only CiA 402 drive as another
  vendor would build it: no manufacturer objects, no torque offset, PP and CSP only, its own
  identity and default PDOs.

The EDS is the single contract between the drive and any master: the node loads it for its own
object dictionary, the host loads it for its SDO/PDO client. It is rendered from the object map
(``firmware_model/object_map.py``), the same table the node binds its reads and writes from,
which keeps the hundreds of EDS lines consistent (sub-index counts, data types, defaults) and
the node in agreement with them; a test checks that the committed files are what this script
writes, so edit the table and run::

    python tools/make_eds.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from firmware_model.object_map import FULL, PLAIN, VARIANTS, Var, Variant, objects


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


__all__ = ["FULL", "PLAIN", "VARIANTS", "Variant", "main", "objects", "render"]

if __name__ == "__main__":
    sys.exit(main())
