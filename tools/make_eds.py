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
from firmware_model import eds_render
from firmware_model.object_map import FULL, PLAIN, VARIANTS, Variant, objects


def render(variant: Variant = FULL) -> str:
    return eds_render.render(objects(variant), eds_render.DeviceInfo(
        variant.file_name, variant.description, "tools/make_eds.py", variant.vendor_name,
        variant.vendor_id, variant.product_name, variant.product_code, rpdos=4, tpdos=4))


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
