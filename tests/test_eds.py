"""The EDS is the contract: generated from one table, loadable by canopen on both sides."""

import importlib.util
import sys
from pathlib import Path

import canopen

from firmware_model import DEFAULT_EDS
from firmware_model.drive_profile import PLAIN_EDS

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


def test_committed_plain_eds_is_what_the_generator_writes():
    gen = _generator()
    assert PLAIN_EDS.read_text() == gen.render(gen.PLAIN)


def test_plain_eds_has_standard_objects_only_and_its_own_identity():
    od = canopen.import_od(str(PLAIN_EDS), 9)
    vendor = [hex(i) for i in od if 0x2000 <= i <= 0x5FFF]
    assert not vendor  # no manufacturer objects
    assert 0x60B2 not in od and 0x60B1 not in od and 0x6071 not in od
    required = [*range(0x1000, 0x1002), 0x1003, 0x1005, 0x1006, 0x1007, 0x1008, 0x1009,
                0x100A, 0x1014, 0x1015, 0x1016, 0x1017, 0x1018,
                *range(0x1400, 0x1404), *range(0x1600, 0x1604), *range(0x1800, 0x1804),
                *range(0x1A00, 0x1A04), 0x603F, 0x6040, 0x6041, 0x605A, 0x605B, 0x605C,
                0x605D, 0x605E, 0x6060, 0x6061, 0x6062, 0x6064, 0x6065, 0x6066, 0x6067,
                0x6068, 0x606C, 0x6072, 0x6076, 0x6077, 0x607A, 0x607D, 0x6081, 0x6083,
                0x6084, 0x6085, 0x608F, 0x60C2, 0x60F4, 0x60FE, 0x6502]
    assert not [hex(i) for i in required if i not in od]
    assert od[0x6502].default == 0x00000081  # profile position + CSP, nothing else
    assert od[0x1000].default == 0x00020192
    assert od[0x1018][1].default == 0x00000ABC and od[0x1018][2].default == 0x00005020
    full = canopen.import_od(str(DEFAULT_EDS), 9)
    assert (od[0x1018][1].default, od[0x1018][2].default) != \
        (full[0x1018][1].default, full[0x1018][2].default)
    assert od[0x1008].default == "plain CiA 402 drive"
    assert od[0x6060].default == 0
    # default RPDO2: the target position alone; TPDO3 disabled and empty
    assert od[0x1601][0].default == 1 and od[0x1601][1].default == 0x607A0020
    assert od[0x1401][1].default == 0x300 + 9
    assert od[0x1802][1].default & 0x80000000 and od[0x1A02][0].default == 0
    assert od[0x1A00][0].default == 3  # TPDO1: statusword, position actual, mode display
