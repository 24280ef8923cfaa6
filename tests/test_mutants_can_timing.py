"""Frame lengths pinned to known values and to a bit-exact reference written here (ISO 11898-1
classic CAN), independent of hal_hil.can_timing: both of its paths (the table-driven
``frame_bits`` and ``frame_bits_reference``) and the in-process bus's wire timing."""

from __future__ import annotations

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal_hil.can_timing import frame_bits, frame_bits_reference
from sim_bridge.inproc_bus import remove_channel

CAN_POLY = 0x4599  # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1
IFS = 3  # intermission


def msb_first(value: int, width: int) -> list[int]:
    return [int(c) for c in format(value, f"0{width}b")]


def crc15(bits: list[int]) -> int:
    """ISO 11898-1 10.4.2.6: CRC_RG shifted left, XOR 0x4599 when NXTBIT ^ CRC_RG(14) is 1."""
    reg = 0
    for nxt in bits:
        crcnxt = nxt ^ (reg >> 14 & 1)
        reg = reg << 1 & 0x7FFF
        if crcnxt:
            reg ^= CAN_POLY
    return reg


def with_stuffing(bits: list[int]) -> list[int]:
    """The bit stream as sent: after five equal bits a complement bit is inserted (and counts
    as the first bit of the next run)."""
    out: list[int] = []
    for b in bits:
        out.append(b)
        if len(out) >= 5 and len(set(out[-5:])) == 1:
            out.append(1 - b)
    return out


def wire_bits(can_id: int, data: bytes, extended: bool = False, remote: bool = False,
              dlc: int | None = None) -> tuple[list[int], int]:
    """(the frame's bits from SOF to the end of EOF, stuff bits in it)."""
    dlc = len(data) if dlc is None else dlc
    if extended:  # SOF, base id, SRR, IDE, id extension, RTR, r1, r0
        arbitration = [0, *msb_first(can_id >> 18, 11), 1, 1,
                       *msb_first(can_id & 0x3FFFF, 18), int(remote), 0, 0]
    else:  # SOF, id, RTR, IDE, r0
        arbitration = [0, *msb_first(can_id, 11), int(remote), 0, 0]
    body = arbitration + msb_first(dlc, 4)
    if not remote:
        body += [b for byte in data for b in msb_first(byte, 8)]
    body += msb_first(crc15(body), 15)  # the CRC covers SOF..data
    stuffed = with_stuffing(body)  # stuffing covers SOF..CRC
    tail = [1, 1, 1] + [1] * 7  # CRC delimiter, ACK slot (recessive as sent), ACK delim., EOF
    return stuffed + tail, len(stuffed) - len(body)


def reference_length(*args, **kw) -> int:
    bits, _ = wire_bits(*args, **kw)
    return len(bits) + IFS


# Frames with no stuff bit at all (found by search with the reference above).
NO_STUFF_8 = (0x14D, bytes.fromhex("8F2DE52EAD74C79D"))
NO_STUFF_EXT_8 = (0x1DA0F18A, bytes.fromhex("BDDCCCF552499AD2"))
# The most stuff bits a search over 8-byte standard frames found (19). The textbook bound
# (34 + 8n - 1) // 4 = 24 is not reachable: RTR, IDE, r0 and DLC 8 are the fixed 000 1000.
HEAVY_8 = (0x7C0, bytes.fromhex("3FEFFFE1E1E1E3FF"))


def test_the_reference_itself():
    # CRC-15 of nothing is 0; the register is 15 bits and the polynomial's x^15 term is implied
    assert crc15([]) == 0 and crc15([1]) == CAN_POLY
    assert with_stuffing([0] * 5) == [0] * 5 + [1]
    assert with_stuffing([0] * 5 + [1] * 4) == [0] * 5 + [1] + [1] * 4 + [0]  # stuff bit counts
    assert with_stuffing([1, 0] * 8) == [1, 0] * 8


def test_standard_frame_with_8_bytes_and_no_stuffing_is_108_bits_then_3_of_intermission():
    bits, stuffed = wire_bits(*NO_STUFF_8)
    assert stuffed == 0
    assert len(bits) == 1 + 11 + 3 + 4 + 64 + 15 + 1 + 2 + 7 == 108  # SOF .. EOF
    assert frame_bits(*NO_STUFF_8) == 111
    assert frame_bits_reference(*NO_STUFF_8) == 111


def test_no_data_bytes_is_44_bits_plus_what_stuffing_adds():
    # A data frame with DLC 0 always stuffs: RTR, IDE, r0 and DLC 0000 are seven dominant bits.
    for can_id in (0x000, 0x555, 0x7FF, 0x080):
        _, stuffed = wire_bits(can_id, b"")
        assert stuffed >= 1
        assert frame_bits(can_id, b"") == 44 + stuffed + IFS
        assert frame_bits_reference(can_id, b"") == 44 + stuffed + IFS
    # A remote frame carries no data field; with DLC 8 (RTR 1, IDE 0, r0 0, DLC 1000) and
    # id 0x084 nothing is stuffed: exactly 44 bits to the end of frame, 47 with intermission.
    bits, stuffed = wire_bits(0x084, b"", remote=True, dlc=8)
    assert stuffed == 0 and len(bits) == 44
    assert frame_bits(0x084, bytes(8), remote=True) == 47
    assert frame_bits_reference(0x084, bytes(8), remote=True) == 47


def test_extended_frame_with_8_bytes_and_no_stuffing_is_128_bits_then_3():
    bits, stuffed = wire_bits(*NO_STUFF_EXT_8, extended=True)
    assert stuffed == 0
    assert len(bits) == 1 + 11 + 2 + 18 + 3 + 4 + 64 + 15 + 1 + 2 + 7 == 128
    assert frame_bits(*NO_STUFF_EXT_8, extended=True) == 131
    assert frame_bits_reference(*NO_STUFF_EXT_8, extended=True) == 131


@pytest.mark.parametrize(("can_id", "data", "stuff"), [
    (*HEAVY_8, 19),
    (0x000, bytes(8), 16),  # all dominant: a stuff bit every 4 bits after the first 5
    (0x7FF, b"\xff" * 8, 15),
])
def test_heavily_stuffed_frames_against_the_reference(can_id, data, stuff):
    bits, stuffed = wire_bits(can_id, data)
    assert stuffed == stuff <= (34 + 8 * len(data) - 1) // 4
    assert len(bits) == 108 + stuff
    assert frame_bits(can_id, data) == 111 + stuff
    assert frame_bits_reference(can_id, data) == 111 + stuff


@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.booleans())
def test_both_paths_equal_the_reference_standard(can_id, data, remote):
    expected = reference_length(can_id, data, remote=remote)
    assert frame_bits(can_id, data, False, remote) == expected
    assert frame_bits_reference(can_id, data, False, remote) == expected


@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.booleans())
def test_both_paths_equal_the_reference_extended(can_id, data, remote):
    expected = reference_length(can_id, data, extended=True, remote=remote)
    assert frame_bits(can_id, data, True, remote) == expected
    assert frame_bits_reference(can_id, data, True, remote) == expected


def test_the_in_process_bus_takes_exactly_111_bit_times_for_the_unstuffed_frame():
    name = "t-mutants-111-bits"
    a = can.Bus(interface="inproc", channel=name, bitrate=500_000)
    b = can.Bus(interface="inproc", channel=name)
    try:
        can_id, data = NO_STUFF_8
        a.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        got = b.recv(0)
        assert bytes(got.data) == data
        assert a.wire.now_ns == 111 * 2000  # 500 kbit/s: 2 us a bit
        start = a.wire.now_ns
        a.send(can.Message(arbitration_id=HEAVY_8[0], data=HEAVY_8[1], is_extended_id=False))
        b.recv(0)
        assert a.wire.now_ns - start == (111 + 19) * 2000
    finally:
        a.shutdown()
        b.shutdown()
        remove_channel(name)
