"""Inertia-segment records (0x2200) are validated field by field: a malformed record is refused
with its SDO abort code and the stored table stays as it was (docs/protocol.md section 7)."""

from __future__ import annotations

import math

import canopen
import pytest

from firmware_model.segments import (
    INERTIA_RECORD,
    InertiaControl,
    InertiaSegment,
    LocationSegment,
    TableError,
    decode_inertia_table,
    encode_inertia_table,
    encode_location_table,
)
from tests.conftest import make_rig

GOOD = [InertiaSegment(0.25, 0.5, -1.0, 2.0, 300, InertiaControl.DRIVE),
        InertiaSegment(0.0, 0.75, 0.0, 1.0, 200, InertiaControl.NODRIVE)]


def record(j1=0.0, j0=0.5, g1=0.0, g0=0.0, duration=100, control=0x4, reserved=0) -> bytes:
    return INERTIA_RECORD.pack(j1, j0, g1, g0, duration, control, reserved)


OK = record()
# (what, table bytes, abort code): each case breaks one field of one record
MALFORMED = [
    ("length not a multiple of 24", OK + b"\0" * 5, 0x06070010),
    ("one byte short", OK[:-1], 0x06070010),
    ("65 records, capacity 64", OK * 65, 0x06070012),
    *[(f"{name} NaN", record(**{name: math.nan}), 0x06090030)
      for name in ("j1", "j0", "g1", "g0")],
    *[(f"{name} +inf", record(**{name: math.inf}), 0x06090030)
      for name in ("j1", "j0", "g1", "g0")],
    ("g0 -inf", record(g0=-math.inf), 0x06090030),
    ("duration 0", record(duration=0), 0x06090032),
    ("reserved 1", record(reserved=1), 0x06090030),
    ("reserved 0x8000", record(reserved=0x8000), 0x06090030),
    *[(f"control 0x{c:04X}", record(control=c), 0x06090030)
      for c in (0x0000, 0x0003, 0x0005, 0x000C, 0x0010, 0x8004, 0xFFFF)],
    # the bad record second: the first, valid one must not be taken alone
    ("second record NaN", OK + record(j0=math.nan), 0x06090030),
    ("second record duration 0", OK + record(duration=0), 0x06090032),
    ("second record control 0", OK + record(control=0), 0x06090030),
]


@pytest.mark.parametrize(("data", "code"), [(d, c) for _, d, c in MALFORMED],
                         ids=[w for w, _, _ in MALFORMED])
def test_decoder_refuses_each_malformed_inertia_record(data, code):
    with pytest.raises(TableError) as err:
        decode_inertia_table(data, 64)
    assert err.value.abort_code == code


@pytest.mark.parametrize("control", [c.value for c in InertiaControl])
def test_each_single_control_mode_is_accepted(control):
    (seg,) = decode_inertia_table(record(control=control), 64)
    assert seg.control == control


def test_malformed_inertia_tables_are_refused_by_sdo_and_the_old_table_stays():
    rig = make_rig()
    rig.master.sdo[0x2200].raw = encode_inertia_table(GOOD)
    old = rig.master.sdo[0x2200].raw
    assert old == encode_inertia_table(GOOD) and rig.master.sdo[0x2201].raw == 2
    for what, data, code in MALFORMED:
        with pytest.raises(canopen.SdoAbortedError) as err:
            rig.master.sdo[0x2200].raw = data
        assert err.value.code == code, what
        assert rig.master.sdo[0x2200].raw == old, what
        assert rig.master.sdo[0x2201].raw == 2, what
        assert rig.drive.segments.inertia_table == tuple(GOOD), what


def test_inertia_table_refused_while_a_segment_move_runs():
    rig = make_rig()
    rig.master.sdo[0x2100].raw = encode_location_table(
        [LocationSegment.rest_to_rest(0.0, 0.3, 1000)])
    rig.master.sdo[0x2200].raw = encode_inertia_table(GOOD)
    rig.enable(mode=-1)
    rig.master.sdo[0x2300].raw = 1
    rig.link.sync()
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo[0x2200].raw = encode_inertia_table(GOOD[:1])  # well-formed, but busy
    assert err.value.code == 0x08000022
    assert rig.master.sdo[0x2201].raw == 2
