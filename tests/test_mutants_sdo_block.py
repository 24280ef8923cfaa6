"""SDO block download and the block-upload refusal, frame by frame against CiA 301 7.2.4.3.9
and 7.2.4.3.10 (a mutation run found the server's block answers, its aborts and its size
checks unchecked: canopen's client only ever took the happy path)."""

from __future__ import annotations

import struct

from canopen.sdo.base import CrcXmodem

from firmware_model.object_store import (
    ABORT_COMMAND,
    ABORT_CRC,
    ABORT_LENGTH,
    ABORT_NOT_IN_OD,
    ABORT_OUT_OF_MEMORY,
    MAX_TRANSFER,
    SDO_TIMEOUT_S,
)
from tests.sdo_frames import SDO_TX, abort_frame, exchange

WINDOW = 0x6065  # following error window, UNSIGNED32 rw
INITIATE_SIZE_CRC = 0xC6  # ccs 6, cc (client CRC) 0x04, s (size given) 0x02, cs 0 initiate


def crc(data: bytes) -> int:
    c = CrcXmodem()
    c.process(data)
    return c.final()


def initiate(command: int, index: int, sub: int, size: int = 0) -> bytes:
    return struct.pack("<BHBI", command, index, sub, size)


def end(data: bytes, n_unused: int, with_crc: bool = True) -> bytes:
    return struct.pack("<BH5x", 0xC1 | n_unused << 2, crc(data) if with_crc else 0xBEEF)


def upload_answers(rig) -> bool:
    """The server is free: an expedited upload of the device type is answered."""
    got = exchange(rig, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]))
    return len(got) == 1 and got[0][:4] == bytes([0x43, 0x00, 0x10, 0x00])


def test_a_block_download_with_size_and_crc_frame_by_frame(rig):
    value = struct.pack("<I", 0x01020304)
    assert exchange(rig, initiate(INITIATE_SIZE_CRC, WINDOW, 0, 4)) == [
        bytes([0xA4, 0x65, 0x60, 0x00, 0x7F, 0, 0, 0])]  # CRC supported, block size 127
    assert exchange(rig, bytes([0x81]) + value + bytes(3)) == [
        bytes([0xA2, 0x01, 0x7F, 0, 0, 0, 0, 0])]  # last segment: acked with its number
    assert exchange(rig, end(value, 3)) == [bytes([0xA1, 0, 0, 0, 0, 0, 0, 0])]
    k = len(rig.link.frames)
    rig.run(SDO_TIMEOUT_S * 1.5)  # the transfer is over: nothing times out (before any other
    assert [d for _, c, d in rig.link.frames[k:] if c == SDO_TX] == []  # request resets it)
    assert rig.master.sdo[WINDOW].raw == 0x01020304
    assert upload_answers(rig)


def test_without_a_size_any_length_is_taken_and_without_crc_the_crc_field_is_ignored(rig):
    value = struct.pack("<I", 777)
    assert exchange(rig, initiate(0xC0, WINDOW, 0, 0))[0][0] == 0xA4
    assert exchange(rig, bytes([0x81]) + value + bytes(3))[0][:2] == bytes([0xA2, 0x01])
    assert exchange(rig, end(value, 3, with_crc=False)) == [bytes([0xA1]) + bytes(7)]
    assert rig.master.sdo[WINDOW].raw == 777


def test_a_wrong_crc_is_aborted_with_crc_error_and_nothing_is_written(rig):
    before = rig.master.sdo[WINDOW].raw
    exchange(rig, initiate(INITIATE_SIZE_CRC, WINDOW, 0, 4))
    exchange(rig, bytes([0x81, 1, 2, 3, 4, 0, 0, 0]))
    assert exchange(rig, end(bytes([9, 9, 9, 9]), 3)) == [abort_frame(WINDOW, 0, ABORT_CRC)]
    assert rig.master.sdo[WINDOW].raw == before
    assert upload_answers(rig)


def test_fewer_bytes_than_announced_is_a_length_error(rig):
    exchange(rig, initiate(INITIATE_SIZE_CRC, WINDOW, 0, 4))
    exchange(rig, bytes([0x81, 1, 2, 3, 0, 0, 0, 0]))
    assert exchange(rig, end(bytes([1, 2, 3]), 4)) == [abort_frame(WINDOW, 0, ABORT_LENGTH)]


def test_a_wrong_end_command_is_refused(rig):
    exchange(rig, initiate(INITIATE_SIZE_CRC, WINDOW, 0, 4))
    exchange(rig, bytes([0x81, 1, 2, 3, 4, 0, 0, 0]))
    assert exchange(rig, bytes([0xA1]) + bytes(7)) == [abort_frame(WINDOW, 0, ABORT_COMMAND)]
    assert upload_answers(rig)


def test_an_end_request_as_initiate_is_refused(rig):
    assert exchange(rig, initiate(0xC1, WINDOW, 0)) == [abort_frame(WINDOW, 0, ABORT_COMMAND)]


def test_an_announced_size_above_the_limit_is_out_of_memory_and_the_limit_itself_is_not(rig):
    got = exchange(rig, initiate(INITIATE_SIZE_CRC, 0x2100, 0, 0xFFFFFFFF))
    assert got == [abort_frame(0x2100, 0, ABORT_OUT_OF_MEMORY)]  # (unsigned: not negative)
    got = exchange(rig, initiate(INITIATE_SIZE_CRC, 0x2100, 0, MAX_TRANSFER + 1))
    assert got == [abort_frame(0x2100, 0, ABORT_OUT_OF_MEMORY)]
    assert exchange(rig, initiate(INITIATE_SIZE_CRC, 0x2100, 0, MAX_TRANSFER))[0][0] == 0xA4


def send_unsized(rig, n_bytes: int) -> list[bytes]:
    """A block download of ``n_bytes`` with no size given; returns the answer to its end (or
    the abort that came first)."""
    assert exchange(rig, initiate(0xC0, 0x2100, 0))[0][0] == 0xA4
    payload = bytes(range(7)) * 10
    sent, seq = 0, 0
    while sent < n_bytes:
        seq += 1
        last = sent + 7 >= n_bytes
        got = exchange(rig, bytes([seq | (0x80 if last else 0)]) + payload[:7])
        sent += 7
        if got and got[0][0] == 0x80:
            return got
        if seq == 127 or last:
            assert got[0][:2] == bytes([0xA2, seq]), got
            seq = 0
    unused = sent - n_bytes
    return exchange(rig, struct.pack("<BH5x", 0xC1 | unused << 2, 0))


def test_an_unsized_transfer_is_cut_off_past_the_limit_but_the_limit_is_buffered(rig):
    got = send_unsized(rig, MAX_TRANSFER + 8)
    assert got == [abort_frame(0x2100, 0, ABORT_OUT_OF_MEMORY)]
    got = send_unsized(rig, MAX_TRANSFER + 1)  # buffered (padding), refused at the end
    assert got == [abort_frame(0x2100, 0, ABORT_OUT_OF_MEMORY)]
    got = send_unsized(rig, MAX_TRANSFER)  # taken: the table's own check answers
    assert got and got[0][:4] == abort_frame(0x2100, 0, 0)[:4]
    assert struct.unpack_from("<I", got[0], 4)[0] != ABORT_OUT_OF_MEMORY


def test_a_block_download_to_a_missing_object_names_it(rig):
    got = exchange(rig, initiate(INITIATE_SIZE_CRC, 0xA000, 0x81, 4))  # (index >= 0x8000)
    assert got == [abort_frame(0xA000, 0x81, ABORT_NOT_IN_OD)]


def test_the_clients_abort_mid_block_ends_the_transfer_silently(rig):
    exchange(rig, initiate(INITIATE_SIZE_CRC, WINDOW, 0, 4))
    assert exchange(rig, abort_frame(WINDOW, 0, 0x05040000)) == []
    k = len(rig.link.frames)
    rig.run(SDO_TIMEOUT_S * 1.5)  # no transfer left to time out
    assert [d for _, c, d in rig.link.frames[k:] if c == SDO_TX] == []
    assert upload_answers(rig)


def test_an_out_of_sequence_segment_is_not_kept_and_the_ack_names_the_last_good_one(rig):
    exchange(rig, initiate(INITIATE_SIZE_CRC, WINDOW, 0, 4))
    assert exchange(rig, bytes([0x02, 9, 9, 9, 9, 9, 9, 9])) == []  # 2 before 1: ignored
    assert exchange(rig, bytes([0x83, 1, 2, 3, 4, 0, 0, 0])) == [
        bytes([0xA2, 0x00, 0x7F, 0, 0, 0, 0, 0])]  # last, but none in sequence: resend all
    assert exchange(rig, bytes([0x81, 1, 2, 3, 4, 0, 0, 0]))[0][:2] == bytes([0xA2, 0x01])
    assert exchange(rig, end(bytes([1, 2, 3, 4]), 3)) == [bytes([0xA1]) + bytes(7)]
    assert rig.master.sdo[WINDOW].raw == 0x04030201


def test_block_upload_checks_its_block_size_and_names_a_missing_object(rig):
    def upload(blksize: int, index: int = 0x1000, sub: int = 0) -> list[bytes]:
        return exchange(rig, struct.pack("<BHBBB2x", 0xA4, index, sub, blksize, 4))

    assert upload(0) == [abort_frame(0x1000, 0, ABORT_COMMAND)]
    assert upload(128) == [abort_frame(0x1000, 0, ABORT_COMMAND)]
    assert upload(1)[0][:4] == bytes([0x43, 0x00, 0x10, 0x00])  # 1..127 allowed: switched
    assert upload(127)[0][:4] == bytes([0x43, 0x00, 0x10, 0x00])
    assert upload(0x7F, 0xA000, 0x81) == [abort_frame(0xA000, 0x81, ABORT_NOT_IN_OD)]
    assert exchange(rig, struct.pack("<BHBBB2x", 0xA5, 0x1000, 0, 0x7F, 4)) == [
        abort_frame(0x1000, 0, ABORT_COMMAND)]  # a sub-command of a transfer not open
