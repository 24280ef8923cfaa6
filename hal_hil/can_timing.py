"""Exact length on the wire of a classic CAN frame, with bit stuffing.

A data frame is SOF, identifier, RTR/IDE/r0 (or SRR/IDE/.../RTR/r1/r0 for 29-bit ids), DLC,
data, CRC-15; those bits are stuffed (a complementary bit after five equal ones). Then come the
CRC delimiter, ACK slot and delimiter, seven EOF bits and three bits of interframe space, which
are not stuffed. Knowing the real stuffed length lets the bus model time frames and report load
honestly instead of assuming a fixed worst case.

The bus model asks this for every frame, so the data bytes go through precomputed tables (CRC
and stuffing state per byte); :func:`frame_bits_reference` is the plain bit-by-bit definition
the tables are tested against.
"""

from __future__ import annotations

from functools import lru_cache

_POLY = 0x4599


def _crc15_bits(crc: int, bits: list[int]) -> int:
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= _POLY
    return crc


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def _stuff_bits(state: tuple[int, int], bits: list[int]) -> tuple[int, tuple[int, int]]:
    """Stuff bits counted over ``bits`` from (run bit, run length); returns (count, state)."""
    run_bit, run = state
    stuffed = 0
    for b in bits:
        if b == run_bit:
            run += 1
        else:
            run_bit, run = b, 1
        if run == 5:
            stuffed += 1
            run_bit, run = 1 - b, 1
    return stuffed, (run_bit, run)


# CRC-15 one byte at a time: crc' = (crc << 8) ^ T[(crc >> 7) ^ byte]
_CRC_TABLE: list[int] = []
for _i in range(256):
    _crc = _i << 7
    for _ in range(8):
        _crc = ((_crc << 1) ^ _POLY) if _crc & 0x4000 else (_crc << 1)
        _crc &= 0x7FFF
    _CRC_TABLE.append(_crc)
# stuffing per byte from each state (run bit 0/1, run length 1..4): (stuffed, new state)
_STUFF_TABLE = {(rb, rl): [_stuff_bits((rb, rl), _bits(byte, 8)) for byte in range(256)]
                for rb in (0, 1) for rl in range(1, 5)}


def _crc_byte(crc: int, byte: int) -> int:
    return ((crc << 8) & 0x7FFF) ^ _CRC_TABLE[((crc >> 7) ^ byte) & 0xFF]


@lru_cache(maxsize=8192)
def _header(can_id: int, dlc: int, extended: bool, remote: bool
            ) -> tuple[int, int, int, tuple[int, int]]:
    """(header bit count, CRC after the header, stuff bits in it, stuffing state)."""
    if extended:
        head = [0, *_bits(can_id >> 18, 11), 1, 1, *_bits(can_id & 0x3FFFF, 18),
                int(remote), 0, 0]
    else:
        head = [0, *_bits(can_id, 11), int(remote), 0, 0]
    head += _bits(dlc, 4)
    stuffed, state = _stuff_bits((-1, 0), head)
    return len(head), _crc15_bits(0, head), stuffed, state


def frame_bits(can_id: int, data: bytes, extended: bool = False, remote: bool = False) -> int:
    """Bits a frame occupies on the bus, including stuffing and the 3-bit interframe space."""
    n_head, crc, stuffed, state = _header(can_id, len(data), extended, remote)
    n = n_head
    if not remote:
        table = _STUFF_TABLE
        for byte in data:
            crc = _crc_byte(crc, byte)
            s, state = table[state][byte]
            stuffed += s
        n += 8 * len(data)
    s, _ = _stuff_bits(state, _bits(crc, 15))
    return n + 15 + stuffed + s + 1 + 2 + 7 + 3


def frame_bits_reference(can_id: int, data: bytes, extended: bool = False,
                         remote: bool = False) -> int:
    """The definition, bit by bit (slow; for tests)."""
    dlc = len(data)
    if extended:
        head = [0, *_bits(can_id >> 18, 11), 1, 1, *_bits(can_id & 0x3FFFF, 18),
                int(remote), 0, 0]
    else:
        head = [0, *_bits(can_id, 11), int(remote), 0, 0]
    payload: list[int] = [] if remote else [b for byte in data for b in _bits(byte, 8)]
    body = head + _bits(dlc, 4) + payload
    body += _bits(_crc15_bits(0, body), 15)
    stuffed, _ = _stuff_bits((-1, 0), body)
    return len(body) + stuffed + 1 + 2 + 7 + 3


def payload_minimum_frames(n_bytes: int) -> int:
    """Fewest classic CAN frames that could carry ``n_bytes`` of payload (8 per frame)."""
    return -(-n_bytes // 8)
