"""The object store across resets (firmware_model/object_store.py): a fresh or reset SDO server
is idle (no abort of a transfer that never was), a segment outside any transfer is aborted
naming no object, a segmented upload cut by a reset starts afresh; reset communication re-applies
the stored communication objects and only those; the store's getter reads live and sub-indexed
objects; a 1 s interpolation period is exactly 1,000,000 µs. A mutation run found each
unchecked."""

from __future__ import annotations

import struct

from firmware_model.object_store import SDO_TIMEOUT_S
from tests.conftest import NODE_ID, make_rig
from tests.sdo_frames import SDO_TX, abort_frame, exchange

NAME = 0x1008  # device name: a segmented upload


def silent_sdo(rig) -> None:
    k = len(rig.link.frames)
    rig.run(SDO_TIMEOUT_S * 1.5)
    assert [d for _, c, d in rig.link.frames[k:] if c == SDO_TX] == []


def test_a_fresh_and_a_reset_sdo_server_abort_nothing(rig):
    silent_sdo(rig)
    rig.link.deliver(0x000, bytes([0x81, NODE_ID]))
    rig.run(ticks=2)
    silent_sdo(rig)


def test_a_segment_outside_any_transfer_is_aborted_naming_no_object(rig):
    assert exchange(rig, bytes(8)) == [abort_frame(0, 0, 0x05040001)]


def test_a_segmented_upload_cut_by_a_reset_node_starts_afresh(rig):
    assert exchange(rig, struct.pack("<BHB4x", 0x40, NAME, 0))[0][0] & 0xE3 == 0x41
    assert exchange(rig, bytes([0x60]) + bytes(7))[0][0] & 0x10 == 0  # toggle 0 taken
    rig.link.deliver(0x000, bytes([0x81, NODE_ID]))  # the next toggle would have been 1
    rig.run(ticks=2)
    assert rig.master.sdo[NAME].raw  # a whole segmented upload, toggles from 0


def test_reset_communication_re_applies_the_stored_communication_objects_only():
    rig = make_rig(stored=[(0x6065, 0, 5000), (0x1017, 0, 20)])  # an application object first
    master = rig.master
    master.sdo[0x6065].raw = 7000
    master.sdo[0x1017].raw = 0
    rig.link.deliver(0x000, bytes([0x82, NODE_ID]))  # reset communication
    rig.run(ticks=2)
    assert master.sdo[0x1017].raw == 20  # stored, re-applied
    assert master.sdo[0x6065].raw == 7000  # application: untouched by reset communication
    k = len(rig.link.frames)
    rig.run(0.1)
    assert len([c for _, c, _ in rig.link.frames[k:] if c == 0x700 + NODE_ID]) >= 4


def test_the_getter_reads_live_and_sub_indexed_objects(rig):
    store = rig.node.store
    rig.enable(mode=1)
    rig.master.sdo[0x607A].raw = rig.counts(0.2)
    rig.cw(0x1F)
    rig.run(0.3)
    assert store.getter(0x6064, 0)() == rig.counts(rig.drive.position) != 0  # live
    rig.master.sdo[0x607D][2].raw = 123_456
    assert store.getter(0x607D, 2)() == 123_456
    assert store.getter(0x607D, 1)() != 123_456


def test_an_interpolation_period_of_1_s_is_exactly_a_million_microseconds(rig):
    rig.master.sdo[0x60C2][1].raw = 1
    rig.master.sdo[0x60C2][2].raw = 0  # 1 x 10^0 s
    rig.run(ticks=1)
    assert rig.drive.params.interpolation_period_us == 1_000_000
