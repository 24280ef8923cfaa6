"""After every kind of SDO exchange the drive's server is idle again (firmware_model/
object_store.py ``DriveSdoServer.on_request``): a transfer it still thought open would be
aborted by its time-out a second later, with a frame the client never asked for. Each
exchange here is followed by 1.5 s of silence, which must stay silent, and by an upload that
must be answered (a mutation run found the server's bookkeeping after each exchange unchecked).
Also the segmented download's size limit at exactly 65,536 bytes."""

from __future__ import annotations

import struct

import pytest

from firmware_model.object_store import ABORT_OUT_OF_MEMORY, MAX_TRANSFER, SDO_TIMEOUT_S
from tests.sdo_frames import SDO_TX, abort_frame, exchange

VELOCITY, NAME = 0x6081, 0x1008  # UNSIGNED32 rw; device name, a segmented upload


def stays_idle(rig) -> None:
    k = len(rig.link.frames)
    rig.run(SDO_TIMEOUT_S * 1.5)
    assert [d for _, c, d in rig.link.frames[k:] if c == SDO_TX] == []
    got = exchange(rig, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    assert len(got) == 1 and got[0][:4] == bytes([0x43, 0x00, 0x10, 0x00])


def test_after_an_expedited_download(rig):
    assert exchange(rig, struct.pack("<BHBI", 0x23, VELOCITY, 0, 77))[0][0] == 0x60
    stays_idle(rig)


def test_after_an_expedited_upload(rig):
    assert exchange(rig, struct.pack("<BHB4x", 0x40, VELOCITY, 0))[0][0] & 0xE3 == 0x43
    stays_idle(rig)


@pytest.mark.parametrize("n_bytes", [4, 5, 6, 7])
def test_after_a_segmented_download_of_any_last_segment_length(rig, n_bytes):
    """(n, the unused bytes of the last segment, sets bit 1 of its command for some lengths:
    only bit 0 says "last")."""
    target = 0x2100 if n_bytes != 4 else VELOCITY
    initiate = struct.pack("<BHBI", 0x21, target, 0, n_bytes)
    assert exchange(rig, initiate)[0][0] == 0x60
    unused = 7 - n_bytes
    got = exchange(rig, bytes([0x01 | unused << 1]) + bytes(range(1, n_bytes + 1))
                   + bytes(unused))
    assert len(got) == 1  # done (or refused by the object itself): either way, over
    stays_idle(rig)


def test_after_a_segmented_upload(rig):
    first = exchange(rig, struct.pack("<BHB4x", 0x40, NAME, 0))[0]
    assert first[0] & 0xE3 == 0x41
    toggle, done = 0, False
    while not done:
        seg = exchange(rig, bytes([0x60 | toggle]) + bytes(7))[0]
        done, toggle = bool(seg[0] & 0x01), toggle ^ 0x10
    stays_idle(rig)


def test_after_a_refused_segmented_initiate(rig):
    got = exchange(rig, struct.pack("<BHBI", 0x21, 0x6041, 0, 4))  # read-only
    assert got == [abort_frame(0x6041, 0, 0x06010002)]
    stays_idle(rig)


def test_after_the_clients_abort_of_a_segmented_upload(rig):
    exchange(rig, struct.pack("<BHB4x", 0x40, NAME, 0))
    assert exchange(rig, abort_frame(NAME, 0, 0x05040000)) == []
    stays_idle(rig)


def test_a_segmented_download_of_exactly_the_limit_is_buffered_and_one_byte_more_is_not(rig):
    def download(n: int) -> list[bytes]:
        assert exchange(rig, struct.pack("<BHB4x", 0x20, 0x2100, 0))[0][0] == 0x60
        sent, toggle = 0, 0
        while True:
            chunk = min(7, n - sent)
            last = sent + chunk >= n
            got = exchange(rig, bytes([toggle | (7 - chunk) << 1 | (0x01 if last else 0)])
                           + bytes(chunk) + bytes(7 - chunk))
            sent += chunk
            toggle ^= 0x10
            if last or got[0][0] == 0x80:
                return got

    got = download(MAX_TRANSFER + 1)
    assert got == [abort_frame(0x2100, 0, ABORT_OUT_OF_MEMORY)]
    got = download(MAX_TRANSFER)  # buffered: the table itself refuses it (too many records)
    assert got == [abort_frame(0x2100, 0, 0x06070012)]


def segmented(rig, index: int, payload: bytes, toggle_error_at: int | None = None):
    """A segmented download with size; every answer to its last request."""
    assert exchange(rig, struct.pack("<BHBI", 0x21, index, 0, len(payload)))[0][0] == 0x60
    toggle = 0
    for k in range(0, len(payload), 7):
        chunk = payload[k:k + 7]
        last = k + 7 >= len(payload)
        t = toggle ^ 0x10 if k // 7 == toggle_error_at else toggle
        got = exchange(rig, bytes([t | (7 - len(chunk)) << 1 | (0x01 if last else 0)])
                       + chunk + bytes(7 - len(chunk)))
        if got and got[0][0] == 0x80:
            return got
        toggle ^= 0x10
    return got


def test_after_a_valid_table_whose_last_segment_carries_one_byte(rig):
    from firmware_model.segments import LocationSegment, encode_location_table

    table = encode_location_table([LocationSegment.rest_to_rest(0.0, 0.1, 100),
                                   LocationSegment.rest_to_rest(0.1, 0.0, 100)])
    assert len(table) == 64  # 9 segments of 7, the last with 1 byte (n = 6: bit 1 clear)
    assert segmented(rig, 0x2100, table) == [bytes([0x30]) + bytes(7)]
    stays_idle(rig)


def test_after_a_toggle_error_the_transfer_is_over(rig):
    got = segmented(rig, 0x2100, bytes(64), toggle_error_at=2)
    assert got == [abort_frame(0x2100, 0, 0x05030000)]
    stays_idle(rig)


def test_a_segmented_download_shorter_than_announced_is_refused_whatever_its_last_length(rig):
    """96 bytes (three valid table records) under an announced 128: the last segment carries 5
    bytes (n = 2, bit 1 of its command clear); only bit 0 marks it last, and the size check
    must still see the shortfall (the table alone would take three records)."""
    from firmware_model.segments import LocationSegment, encode_location_table

    table = encode_location_table([LocationSegment.rest_to_rest(0.0, 0.1, 100)] * 3)
    assert len(table) == 96
    assert exchange(rig, struct.pack("<BHBI", 0x21, 0x2100, 0, 128))[0][0] == 0x60
    toggle, got = 0, []
    for k in range(0, 96, 7):
        chunk = table[k:k + 7]
        last = k + 7 >= 96
        got = exchange(rig, bytes([toggle | (7 - len(chunk)) << 1 | (0x01 if last else 0)])
                       + chunk + bytes(7 - len(chunk)))
        toggle ^= 0x10
    assert got == [abort_frame(0x2100, 0, 0x06070010)]
    assert rig.drive.segments.location_table == ()
