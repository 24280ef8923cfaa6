"""The drive's SDO server and object store at their edges, frame by frame (firmware_model/
object_store.py): internal objects hidden only where an initiate names them, segmented
downloads with and without a size, sizes at the limit, indices and sub-indices with the high
bit set, an internal error answered as CiA 301's general error, and the store's own write
path refusing a read-only object (a mutation run found each of these unchecked)."""

from __future__ import annotations

import struct

import pytest
from canopen.sdo import SdoAbortedError

from firmware_model import PLAIN_PROFILE, ServoNode
from firmware_model.object_store import (
    ABORT_COMMAND,
    ABORT_NOT_IN_OD,
    ABORT_OUT_OF_MEMORY,
    ABORT_WRITE_READ_ONLY,
    MAX_TRANSFER,
)
from sim_bridge.rigid_joint import RigidJoint
from tests.conftest import NODE_ID, make_rig
from tests.sdo_frames import abort_frame, exchange

VELOCITY = 0x6081  # profile velocity, UNSIGNED32 rw, public in both profiles
TABLE = 0x2100  # location table: internal (hidden) in the plain profile


@pytest.fixture
def plain():
    return make_rig(profile=PLAIN_PROFILE)


def segmented_download(rig, initiate: bytes, value: bytes) -> list[bytes]:
    """Initiate, then one last segment carrying ``value``: every answer."""
    got = exchange(rig, initiate)
    assert got == [bytes([0x60]) + initiate[1:4] + bytes(4)], got
    n_unused = 7 - len(value)
    return exchange(rig, bytes([0x00 | n_unused << 1 | 0x01]) + value + bytes(n_unused))


def test_a_segment_whose_data_looks_like_an_internal_index_is_data(plain):
    """Only an initiate names an object: segment bytes 1-3 that spell 0x2100 are a value."""
    value = struct.pack("<I", TABLE)  # 00 21 00 00
    initiate = struct.pack("<BHBI", 0x21, VELOCITY, 0, 4)  # segmented, size indicated
    assert segmented_download(plain, initiate, value) == [bytes([0x20]) + bytes(7)]
    assert plain.master.sdo[VELOCITY].raw == TABLE


def test_a_block_end_outside_a_transfer_is_refused_as_a_command_not_as_an_index(plain):
    got = exchange(plain, bytes([0xC1, 0x00, 0x21, 0x00, 0, 0, 0, 0]))
    assert [struct.unpack_from("<I", f, 4)[0] for f in got] == [ABORT_COMMAND]


def test_an_internal_object_is_named_with_its_sub_index_even_above_0x7f(plain):
    got = exchange(plain, struct.pack("<BHB4x", 0x40, TABLE, 0x81))
    assert got == [abort_frame(TABLE, 0x81, ABORT_NOT_IN_OD)]


def test_a_download_to_an_index_above_0x7fff_is_refused_naming_it(rig):
    got = exchange(rig, struct.pack("<BHBI", 0x23, 0xA000, 0x81, 5))
    assert got == [abort_frame(0xA000, 0x81, ABORT_NOT_IN_OD)]


def test_a_segmented_download_without_a_size_takes_what_comes(rig):
    initiate = struct.pack("<BHB4x", 0x20, VELOCITY, 0)  # segmented, no size indicated
    got = segmented_download(rig, initiate, struct.pack("<I", 31_337))
    assert got == [bytes([0x20]) + bytes(7)]
    assert rig.master.sdo[VELOCITY].raw == 31_337


def test_a_segmented_download_announcing_too_much_is_out_of_memory_but_the_limit_is_not(rig):
    for size in (0xFFFFFFFF, MAX_TRANSFER + 1):
        got = exchange(rig, struct.pack("<BHBI", 0x21, TABLE, 0, size))
        assert got == [abort_frame(TABLE, 0, ABORT_OUT_OF_MEMORY)], hex(size)
    got = exchange(rig, struct.pack("<BHBI", 0x21, TABLE, 0, MAX_TRANSFER))
    assert got == [bytes([0x60, 0x00, 0x21, 0x00, 0, 0, 0, 0])]


def test_an_internal_error_in_a_handler_is_answered_as_general_error(rig, monkeypatch):
    def broken(sub, value):
        raise RuntimeError("a bug in the firmware")

    monkeypatch.setitem(rig.node.store._handlers, VELOCITY, broken)
    got = exchange(rig, struct.pack("<BHBI", 0x23, VELOCITY, 0, 5))
    assert got == [abort_frame(VELOCITY, 0, 0x08000000)]
    assert exchange(rig, struct.pack("<BHB4x", 0x40, 0x1000, 0))[0][0] == 0x43  # free again


def test_the_stores_write_path_refuses_a_read_only_object(rig):
    with pytest.raises(SdoAbortedError) as e:
        rig.node.store.write(0x6041, 0, 0x27)
    assert e.value.code == ABORT_WRITE_READ_ONLY
    with pytest.raises(ValueError, match=r"stored parameter 0x6041:00 = 39 refused"):
        ServoNode(NODE_ID, RigidJoint(), stored={(0x6041, 0): 0x27})
