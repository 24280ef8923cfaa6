"""The drive's PDO engine frame by frame (firmware_model/pdo.py): entries with a sub-index,
dummy entries and offsets, an empty entry in the count, RPDO length errors, synchronous RPDOs
held to the SYNC, acyclic TPDOs (type 0), and event TPDOs each on their own inhibit time (a
mutation run found these paths reached only by tests that could not tell right from wrong)."""

from __future__ import annotations

import struct

from tests.conftest import NODE_ID, sent

RPDO1, TPDO1, TPDO2, EMCY = 0x200 + NODE_ID, 0x180 + NODE_ID, 0x280 + NODE_ID, 0x80 + NODE_ID
DISABLED = 0x80000000


def remap(rig, comm: int, mapping: int, entries: list[int], trans_type: int | None = None,
          inhibit: int | None = None) -> None:
    """CiA 301's order: PDO invalid, count 0, entries, count, parameters, valid again."""
    sdo = rig.master.sdo
    cob = sdo[comm][1].raw & 0x7FF
    sdo[comm][1].raw = DISABLED | cob
    sdo[mapping][0].raw = 0
    for i, e in enumerate(entries, 1):
        sdo[mapping][i].raw = e
    sdo[mapping][0].raw = len(entries)
    if trans_type is not None:
        sdo[comm][2].raw = trans_type
    if inhibit is not None:
        sdo[comm][3].raw = inhibit
    sdo[comm][1].raw = cob


def operational(rig) -> None:
    rig.link.deliver(0x000, bytes([0x01, NODE_ID]))
    rig.run(ticks=1)


def test_a_tpdo_entry_with_a_sub_index_maps_that_sub_index(rig):
    remap(rig, 0x1800, 0x1A00, [0x60FE0120, 0x60410010])  # physical outputs mask, statusword
    operational(rig)
    k = len(rig.link.frames)
    rig.link.sync()
    (frame,) = sent(rig, TPDO1, k)
    mask, status = struct.unpack("<IH", frame)
    assert mask == rig.master.sdo[0x60FE][1].raw == 1
    assert status == rig.master.sdo[0x6041].raw


def test_an_empty_entry_inside_the_count_is_not_mappable(rig):
    sdo = rig.master.sdo
    sdo[0x1400][1].raw = DISABLED | RPDO1
    sdo[0x1600][0].raw = 0
    sdo[0x1600][1].raw = 0x60400010
    sdo[0x1600][2].raw = 0
    assert rig.abort_code(0x1600, 0, 2) == 0x06040041
    assert sdo[0x1600][0].raw == 0


def test_dummy_entries_take_their_room_write_nothing_and_later_entries_land_at_their_offset(rig):
    remap(rig, 0x1400, 0x1600, [0x00050008, 0x60400010, 0x60810020], trans_type=255)
    operational(rig)
    k = len(rig.link.frames)
    rig.link.deliver(RPDO1, struct.pack("<BHI", 0xAA, 0x0006, 123_456))
    rig.run(ticks=1)
    assert rig.master.sdo[0x6081].raw == 123_456
    assert rig.master.sdo[0x6040].raw == 0x0006
    assert rig.master.sdo[0x6041].raw & 0x6F == 0x21  # shutdown: Ready to switch on
    assert sent(rig, EMCY, k) == []  # nothing refused: the dummies wrote nowhere


def test_an_rpdo_longer_or_shorter_than_its_mapping_raises_its_emcy_and_changes_nothing(rig):
    remap(rig, 0x1400, 0x1600, [0x60810020], trans_type=255)
    operational(rig)
    before = rig.master.sdo[0x6081].raw
    k = len(rig.link.frames)
    rig.link.deliver(RPDO1, struct.pack("<IB", 999, 0))
    rig.run(ticks=1)
    assert [struct.unpack_from("<H", f)[0] for f in sent(rig, EMCY, k)] == [0x8220]
    k = len(rig.link.frames)
    rig.link.deliver(RPDO1, struct.pack("<H", 999))
    rig.run(ticks=1)
    assert [struct.unpack_from("<H", f)[0] for f in sent(rig, EMCY, k)] == [0x8210]
    assert rig.master.sdo[0x6081].raw == before


def test_a_synchronous_rpdo_of_type_240_waits_for_the_sync(rig):
    remap(rig, 0x1400, 0x1600, [0x60810020], trans_type=240)
    operational(rig)
    before = rig.master.sdo[0x6081].raw
    rig.link.deliver(RPDO1, struct.pack("<I", 4242))
    rig.run(ticks=3)
    assert rig.master.sdo[0x6081].raw == before
    rig.link.sync()
    assert rig.master.sdo[0x6081].raw == 4242


def test_an_acyclic_tpdo_goes_at_a_sync_only_when_changed_and_others_still_go(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=0)
    remap(rig, 0x1801, 0x1A01, [0x60410010], trans_type=1)
    operational(rig)
    counts = []
    for cw in (None, None, 0x06, None):
        if cw is not None:
            rig.master.sdo[0x6040].raw = cw
            rig.run(ticks=1)
        k = len(rig.link.frames)
        rig.link.sync()
        counts.append((len(sent(rig, TPDO1, k)), len(sent(rig, TPDO2, k))))
    assert counts == [(1, 1), (0, 1), (1, 1), (0, 1)]


def test_event_tpdos_each_keep_their_own_inhibit_time(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=255, inhibit=1000)  # 100 ms
    remap(rig, 0x1801, 0x1A01, [0x60410010], trans_type=255, inhibit=0)
    operational(rig)
    rig.run(0.2)
    k = len(rig.link.frames)
    rig.master.sdo[0x6040].raw = 0x06  # statusword changes: both go
    rig.run(ticks=2)
    assert (len(sent(rig, TPDO1, k)), len(sent(rig, TPDO2, k))) == (1, 1)
    k = len(rig.link.frames)
    rig.master.sdo[0x6040].raw = 0x07  # changes again at once: TPDO1 is inhibited, TPDO2 not
    rig.run(ticks=2)
    assert (len(sent(rig, TPDO1, k)), len(sent(rig, TPDO2, k))) == (0, 1)
    rig.run(0.11)  # TPDO1's inhibit time is over: its changed value goes out
    assert len(sent(rig, TPDO1, k)) == 1


def test_a_tpdo_switched_from_sync_to_events_then_sends_on_change(rig):
    operational(rig)
    for _ in range(3):
        rig.link.sync()
    remap(rig, 0x1800, 0x1A00, [0x60410010, 0x60640020], trans_type=255, inhibit=10)
    operational(rig)
    k = len(rig.link.frames)
    rig.master.sdo[0x6040].raw = 0x06
    rig.run(0.01)
    assert len(sent(rig, TPDO1, k)) >= 1


def test_transmission_types_as_cia_301_allows_them(rig):
    sdo = rig.master.sdo
    sdo[0x1800][1].raw = DISABLED | TPDO1
    sdo[0x1400][1].raw = DISABLED | RPDO1
    for comm in (0x1400, 0x1800):
        for ok in (0, 1, 240, 254, 255):
            sdo[comm][2].raw = ok
            assert sdo[comm][2].raw == ok
        for bad in (241, 251, 253):
            assert rig.abort_code(comm, 2, bad) == 0x06090030, (hex(comm), bad)
    assert rig.abort_code(0x1800, 2, 252) == 0x06090030  # RTR-only: this drive has no RTR


def test_eight_mapping_entries_are_allowed_nine_are_not(rig):
    sdo = rig.master.sdo
    sdo[0x1400][1].raw = DISABLED | RPDO1
    sdo[0x1600][0].raw = 0
    for i in range(1, 9):
        sdo[0x1600][i].raw = 0x00050008  # dummy UNSIGNED8: 8 x 8 bits = 64
    sdo[0x1600][0].raw = 8
    assert sdo[0x1600][0].raw == 8
    sdo[0x1600][0].raw = 0
    assert rig.abort_code(0x1600, 0, 9) == 0x06090031


def test_writing_the_same_cob_id_to_a_valid_pdo_is_allowed(rig):
    sdo = rig.master.sdo
    sdo[0x1800][1].raw = TPDO1  # valid, the same id: no change, no refusal
    sdo[0x1400][1].raw = RPDO1
    assert rig.abort_code(0x1800, 1, TPDO1 + 1) == 0x06090030  # another id while valid


def test_a_tpdo_of_type_240_goes_every_240th_sync_and_one_of_254_on_change(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=240)
    remap(rig, 0x1801, 0x1A01, [0x60410010], trans_type=254)
    operational(rig)
    k = len(rig.link.frames)
    for _ in range(480):
        rig.link.sync()
    assert len(sent(rig, TPDO1, k)) == 2
    k = len(rig.link.frames)
    rig.master.sdo[0x6040].raw = 0x06
    rig.run(ticks=2)
    assert len(sent(rig, TPDO2, k)) == 1


def test_a_recompilation_keeps_each_tpdos_inhibit_time(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=255, inhibit=1000)  # 100 ms
    remap(rig, 0x1801, 0x1A01, [0x60410010], trans_type=255, inhibit=1000)
    operational(rig)
    rig.run(0.2)
    rig.master.sdo[0x6040].raw = 0x06  # both go now
    rig.run(ticks=2)
    sdo = rig.master.sdo
    sdo[0x1803][1].raw = DISABLED | 0x480 + NODE_ID  # another PDO's change: all recompile
    sdo[0x1803][1].raw = 0x480 + NODE_ID
    k = len(rig.link.frames)
    rig.master.sdo[0x6040].raw = 0x07  # within both inhibit times: neither goes yet
    rig.run(0.05)
    assert (len(sent(rig, TPDO1, k)), len(sent(rig, TPDO2, k))) == (0, 0)
    rig.run(0.06)
    assert (len(sent(rig, TPDO1, k)), len(sent(rig, TPDO2, k))) == (1, 1)


def test_leaving_operational_drops_latched_rpdos_and_restarts_the_sync_count(rig):
    remap(rig, 0x1400, 0x1600, [0x60810020], trans_type=1)
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=2)
    operational(rig)
    before = rig.master.sdo[0x6081].raw
    k = len(rig.link.frames)
    rig.link.sync()  # TPDO1's count: 1 of 2
    rig.link.deliver(RPDO1, struct.pack("<I", 5150))  # latched for the next SYNC...
    rig.link.deliver(0x000, bytes([0x80, NODE_ID]))  # ...but the node leaves Operational
    operational(rig)
    rig.link.sync()  # count 1 of 2 again: not sent; the dropped RPDO is not applied
    assert sent(rig, TPDO1, k) == []
    assert rig.master.sdo[0x6081].raw == before
    assert sent(rig, EMCY, k) == []
    rig.link.sync()
    assert len(sent(rig, TPDO1, k)) == 1


def test_a_start_command_while_operational_keeps_the_sync_count(rig):
    remap(rig, 0x1800, 0x1A00, [0x60410010], trans_type=2)
    operational(rig)
    k = len(rig.link.frames)
    rig.link.sync()  # 1 of 2
    operational(rig)  # start again: still operational, nothing to reset
    rig.link.sync()  # 2 of 2: sent
    assert len(sent(rig, TPDO1, k)) == 1
