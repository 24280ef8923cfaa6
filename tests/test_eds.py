"""The EDS is the contract: generated from one table, loadable by canopen on both sides."""

import importlib.util
import sys
from pathlib import Path

import canopen

from firmware_model import DEFAULT_EDS

ROOT = Path(__file__).resolve().parent.parent


def _generator():
    spec = importlib.util.spec_from_file_location("make_eds", ROOT / "tools" / "make_eds.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_eds"] = mod  # dataclasses look their module up while it loads
    spec.loader.exec_module(mod)
    return mod


def test_committed_eds_is_what_the_generator_writes():
    assert DEFAULT_EDS.read_text() == _generator().render()


def test_eds_has_the_objects_the_drive_needs():
    od = canopen.import_od(str(DEFAULT_EDS), 7)
    required = [0x1000, 0x1001, 0x1003, 0x1005, 0x1006, 0x1007, 0x1014, 0x1016, 0x1017, 0x1018,
                *range(0x1400, 0x1404), *range(0x1600, 0x1604), *range(0x1800, 0x1804),
                *range(0x1A00, 0x1A04), 0x603F, 0x6040, 0x6041, 0x605A, 0x605B, 0x605C,
                0x605D, 0x605E, 0x6060, 0x6061, 0x6062, 0x6064, 0x6065, 0x6066, 0x606C, 0x6071,
                0x6077, 0x607A, 0x607D, 0x6085, 0x608F, 0x60B2, 0x60C2, 0x60FE, 0x6502,
                0x2100, 0x2200, 0x2300, 0x2310, 0x2400, 0x2500, 0x2600]
    missing = [hex(i) for i in required if i not in od]
    assert not missing
    assert od[0x1000].default & 0xFFFF == 402
    assert od[0x1014].default == 0x80 + 7  # $NODEID resolved
    assert od[0x1800][1].default == 0x180 + 7
    assert od[0x6502].default & 0x81 == 0x81  # PP and CSP
    for index in (0x6040, 0x6041, 0x6064, 0x607A, 0x60B2, 0x2310):
        assert od[index].pdo_mappable
