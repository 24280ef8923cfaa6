"""The drive's SDO server after the fuzz campaign's findings (issue 10): a transfer ends with a
reset, a stalled transfer times out, and block upload is refused unless the client allows a
switch to a plain upload (CiA 301 7.2.4.3.10)."""

from __future__ import annotations

import struct

import pytest

from firmware_model.object_store import ABORT_COMMAND, ABORT_TIMED_OUT, SDO_TIMEOUT_S
from tests.conftest import NODE_ID

SDO_RX, SDO_TX = 0x600 + NODE_ID, 0x580 + NODE_ID
UPLOAD_DEVICE_TYPE = bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0])


def answers(rig, since: int) -> list[bytes]:
    return [d for _, c, d in rig.link.frames[since:] if c == SDO_TX]


def abort_code(frame: bytes) -> int | None:
    return struct.unpack_from("<I", frame, 4)[0] if frame[0] == 0x80 else None


def open_block_download(rig) -> None:
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, bytes.fromhex("C200210020000000"))  # 0x2100, 32 bytes, CRC
    assert answers(rig, k)[0][0] == 0xA4  # the server's block size: the transfer is open


@pytest.mark.parametrize("nmt", [0x81, 0x82], ids=["reset node", "reset communication"])
def test_an_open_transfer_ends_with_a_reset(rig, nmt):
    """Reproducer: block download initiate, NMT reset, then an upload must be answered."""
    open_block_download(rig)
    rig.link.deliver(0x000, bytes([nmt, NODE_ID]))
    rig.run(0.01)
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, UPLOAD_DEVICE_TYPE)
    got = answers(rig, k)
    assert len(got) == 1 and got[0][:4] == bytes([0x43, 0x00, 0x10, 0x00]), got


def test_a_stalled_transfer_is_aborted_with_sdo_timed_out_and_the_server_is_free(rig):
    open_block_download(rig)
    k = len(rig.link.frames)
    rig.run(SDO_TIMEOUT_S * 0.8)
    assert answers(rig, k) == []  # not yet
    rig.run(SDO_TIMEOUT_S * 0.4)
    got = answers(rig, k)
    assert len(got) == 1 and abort_code(got[0]) == ABORT_TIMED_OUT, got
    assert got[0][1:4] == bytes([0x00, 0x21, 0x00])  # it names the transfer's object
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, UPLOAD_DEVICE_TYPE)
    assert answers(rig, k)[0][0] == 0x43


def test_a_transfer_in_progress_is_not_timed_out(rig):
    """A segmented upload whose client keeps asking within the time-out completes."""
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, bytes([0x40, 0x08, 0x10, 0, 0, 0, 0, 0]))  # 0x1008 device name
    first = answers(rig, k)[0]
    assert first[0] & 0xE3 == 0x41  # segmented upload, size indicated
    toggle, done = 0, False
    while not done:
        rig.run(SDO_TIMEOUT_S * 0.6)
        k = len(rig.link.frames)
        rig.link.deliver(SDO_RX, bytes([0x60 | toggle, 0, 0, 0, 0, 0, 0, 0]))
        seg = answers(rig, k)[0]
        assert abort_code(seg) is None, hex(abort_code(seg))
        done, toggle = bool(seg[0] & 0x01), toggle ^ 0x10


def test_block_upload_without_a_protocol_switch_is_refused(rig):
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, bytes([0xA4, 0x00, 0x10, 0x00, 0x7F, 0x00, 0, 0]))  # pst 0
    got = answers(rig, k)
    assert len(got) == 1 and abort_code(got[0]) == ABORT_COMMAND, got


def test_block_upload_may_switch_to_an_upload_when_the_client_allows_it(rig):
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, bytes([0xA4, 0x00, 0x10, 0x00, 0x7F, 0x04, 0, 0]))  # pst 4 bytes
    got = answers(rig, k)
    assert len(got) == 1 and got[0][:4] == bytes([0x43, 0x00, 0x10, 0x00]), got
    k = len(rig.link.frames)
    rig.link.deliver(SDO_RX, bytes([0xA4, 0x08, 0x10, 0x00, 0x7F, 0x04, 0, 0]))  # name > pst
    assert abort_code(answers(rig, k)[0]) == ABORT_COMMAND
