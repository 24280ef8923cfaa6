"""Exact length on the wire of a classic CAN frame, with bit stuffing.

A data frame is SOF, identifier, RTR/IDE/r0 (or SRR/IDE/.../RTR/r1/r0 for 29-bit ids), DLC,
data, CRC-15; those bits are stuffed (a complementary bit after five equal ones). Then come the
CRC delimiter, ACK slot and delimiter, seven EOF bits and three bits of interframe space, which
are not stuffed. Knowing the real stuffed length lets the bus model time frames and report load
honestly instead of assuming a fixed worst case.
"""

from __future__ import annotations


def _crc15(bits: list[int]) -> int:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def frame_bits(can_id: int, data: bytes, extended: bool = False, remote: bool = False) -> int:
    """Bits a frame occupies on the bus, including stuffing and the 3-bit interframe space."""
    dlc = len(data)
    if extended:
        head = [0, *_bits(can_id >> 18, 11), 1, 1, *_bits(can_id & 0x3FFFF, 18),
                int(remote), 0, 0]
    else:
        head = [0, *_bits(can_id, 11), int(remote), 0, 0]
    payload: list[int] = [] if remote else [b for byte in data for b in _bits(byte, 8)]
    body = head + _bits(dlc, 4) + payload
    body += _bits(_crc15(body), 15)
    stuffed = 0
    run_bit, run = -1, 0
    for b in body:
        if b == run_bit:
            run += 1
        else:
            run_bit, run = b, 1
        if run == 5:
            stuffed += 1
            run_bit, run = 1 - b, 1
    return len(body) + stuffed + 1 + 2 + 7 + 3


def payload_minimum_frames(n_bytes: int) -> int:
    """Fewest classic CAN frames that could carry ``n_bytes`` of payload (8 per frame)."""
    return -(-n_bytes // 8)
