"""CiA 301 objects of the node whose rules a mutation run showed untested: the error history
0x1003 (order, depth, clearing), RPDO mapping of read-only objects, dummy entries of the wrong
size, one node watched twice in 0x1016 (docs/protocol.md sections 2 and 3)."""

from __future__ import annotations

import struct

import pytest

from firmware_model.cia402 import State
from tests.conftest import NODE_ID, make_rig


def a(rig, index: int, sub: int, value: int) -> int:
    return rig.abort_code(index, sub, value)


# ---- 0x1003 pre-defined error field -----------------------------------------------------------
def history(rig) -> list[int]:
    count = rig.master.sdo[0x1003][0].raw
    return [rig.master.sdo[0x1003][i].raw & 0xFFFF for i in range(1, count + 1)]


def test_error_history_newest_first_bounded_by_its_sub_indices_and_cleared_by_0():
    rig = make_rig()
    depth = max(rig.master.object_dictionary[0x1003].subindices)
    assert depth == 8  # subs 1..8 in the EDS
    codes = [0x5001 + k for k in range(depth + 3)]
    for k, code in enumerate(codes):  # simulated faults: each recorded, newest at sub 1
        rig.master.sdo[0x2700].raw = code
        rig.run(ticks=1)
        newest_first = codes[k::-1][:depth]
        assert history(rig) == newest_first, k
    assert rig.master.sdo[0x1003][0].raw == depth  # the oldest three were shifted out
    # a warning (SYNC with 2 data bytes: 0x8240) is recorded too and shifts the rest down
    rig.link.deliver(0x080, b"\x00\x00")
    assert history(rig) == [0x8240, *codes[::-1][:depth - 1]]
    # only 0 may be written to sub 0, and it clears the history; the entries are read-only
    before = history(rig)
    for bad in (1, 7, 8, 9, 0xFF):
        assert a(rig, 0x1003, 0, bad) == 0x06090030
        assert history(rig) == before
    assert a(rig, 0x1003, 1, 0) == 0x06010002
    assert history(rig) == before
    rig.master.sdo[0x1003][0].raw = 0
    assert rig.master.sdo[0x1003][0].raw == 0 and history(rig) == []
    assert all(rig.master.sdo[0x1003][i].raw == 0 for i in range(1, depth + 1))
    # the fault is still there (clearing the history is not a fault reset): the next error
    # is the only entry
    assert rig.drive.sm.state == State.FAULT
    rig.link.deliver(0x080, b"\x00\x00")
    assert history(rig) == [0x8240]


# ---- RPDO mapping: read-only objects cannot be mapped ------------------------------------------
def open_mapping(rig, comm: int, mapping: int) -> None:
    cob = rig.master.sdo[comm][1].raw
    rig.master.sdo[comm][1].raw = cob | 0x80000000
    rig.master.sdo[mapping][0].raw = 0


@pytest.mark.parametrize("entry", [0x60410010,  # statusword (ro, PDO-mappable)
                                   0x60640020,  # position actual value (ro)
                                   0x60610008,  # modes of operation display (ro)
                                   0x23100008],  # joint status (ro, manufacturer)
                         ids=hex)
def test_a_read_only_object_cannot_be_mapped_into_an_rpdo(entry):
    rig = make_rig()
    open_mapping(rig, 0x1400, 0x1600)
    old = rig.master.sdo[0x1600][1].raw
    assert a(rig, 0x1600, 1, entry) == 0x06040041
    assert rig.master.sdo[0x1600][1].raw == old
    # the same object is fine in a TPDO (it can be read), and a writable one in the RPDO
    open_mapping(rig, 0x1800, 0x1A00)
    rig.master.sdo[0x1A00][1].raw = entry
    rig.master.sdo[0x1600][1].raw = 0x60400010
    rig.master.sdo[0x1600][0].raw = 1


# ---- dummy entries --------------------------------------------------------------------------
DUMMY_BITS = {0x0002: 8, 0x0003: 16, 0x0004: 32, 0x0005: 8, 0x0006: 16, 0x0007: 32}


@pytest.mark.parametrize(("index", "bits"), list(DUMMY_BITS.items()))
def test_a_dummy_entry_has_the_size_of_its_data_type(index, bits):
    rig = make_rig()
    open_mapping(rig, 0x1403, 0x1603)
    rig.master.sdo[0x1603][1].raw = index << 16 | bits  # the right size: taken
    for wrong in sorted({0, 1, 8, 16, 24, 32, 64, 0xFF} - {bits}):
        assert a(rig, 0x1603, 1, index << 16 | wrong) == 0x06040041, wrong
        assert rig.master.sdo[0x1603][1].raw == index << 16 | bits  # the old entry stays
    open_mapping(rig, 0x1803, 0x1A03)
    assert a(rig, 0x1A03, 1, index << 16 | bits) == 0x06040041  # no dummies in a TPDO


def test_dummy_boolean_does_not_exist():
    rig = make_rig()
    open_mapping(rig, 0x1403, 0x1603)
    assert a(rig, 0x1603, 1, 0x00010001) == 0x06020000


def test_a_dummy_skips_exactly_its_bytes_in_a_received_rpdo():
    rig = make_rig()
    open_mapping(rig, 0x1403, 0x1603)
    for i, entry in enumerate([0x00060010, 0x60400010, 0x00020008], 1):  # U16 pad, cw, I8 pad
        rig.master.sdo[0x1603][i].raw = entry
    rig.master.sdo[0x1603][0].raw = 3
    rig.master.sdo[0x1403][1].raw = 0x500 + NODE_ID  # enable, event-driven (type 255)
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.link.deliver(0x500 + NODE_ID, struct.pack("<HHb", 0xFFFF, 0x0006, -1))
    rig.run(ticks=1)
    assert rig.master.sdo[0x6040].raw == 0x0006
    assert rig.drive.sm.state == State.READY_TO_SWITCH_ON
    marks = len(rig.link.frames)
    rig.link.deliver(0x500 + NODE_ID, struct.pack("<HH", 0, 0x0007))  # one byte short
    emcy = [d for _, c, d in rig.link.frames[marks:] if c == 0x80 + NODE_ID]
    assert [struct.unpack_from("<H", d)[0] for d in emcy] == [0x8210]


# ---- 0x1016 consumer heartbeat time ----------------------------------------------------------
def entry(node: int, ms: int) -> int:
    return node << 16 | ms


def test_a_node_watched_twice_is_refused_with_0x06040043():
    rig = make_rig()
    rig.master.sdo[0x1016][1].raw = entry(5, 100)
    assert a(rig, 0x1016, 2, entry(5, 200)) == 0x06040043
    assert a(rig, 0x1016, 2, entry(5, 100)) == 0x06040043  # the same time too
    assert rig.master.sdo[0x1016][2].raw == 0  # the refused write left no trace
    assert rig.node.hb_consumer.times_us == {5: 100_000}
    # not a duplicate: an unused entry (time 0 or node 0), another node, the same entry again
    rig.master.sdo[0x1016][2].raw = entry(5, 0)
    rig.master.sdo[0x1016][2].raw = entry(0, 300)
    rig.master.sdo[0x1016][2].raw = entry(6, 300)
    rig.master.sdo[0x1016][1].raw = entry(5, 150)
    assert rig.node.hb_consumer.times_us == {5: 150_000, 6: 300_000}
    # sub 1 may not take node 6 while sub 2 watches it
    assert a(rig, 0x1016, 1, entry(6, 100)) == 0x06040043
    assert rig.master.sdo[0x1016][1].raw == entry(5, 150)
    assert rig.node.hb_consumer.times_us == {5: 150_000, 6: 300_000}
    # an unused entry that names the node may become active only once the other is freed
    rig.master.sdo[0x1016][1].raw = entry(6, 0)
    assert a(rig, 0x1016, 1, entry(6, 100)) == 0x06040043
    rig.master.sdo[0x1016][2].raw = 0
    rig.master.sdo[0x1016][1].raw = entry(6, 100)
    assert rig.node.hb_consumer.times_us == {6: 100_000}
