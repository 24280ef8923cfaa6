"""Exact length on the wire of a classic CAN frame, with bit stuffing.

A data frame is SOF, identifier, RTR/IDE/r0 (or SRR/IDE/.../RTR/r1/r0 for 29-bit ids), DLC,
data, CRC-15; those bits are stuffed (a complementary bit after five equal ones). Then come the
CRC delimiter, ACK slot and delimiter, seven EOF bits and three bits of interframe space, which
are not stuffed. Knowing the real stuffed length lets the bus model time frames and report load
honestly instead of assuming a fixed worst case.

The bus model asks this for every frame, so the data and the CRC go through precomputed tables
(CRC per 16 bits; stuff bits and the stuffing state per 16 data bits and per CRC);
:func:`frame_bits_reference` is the plain bit-by-bit definition the tables are tested against.
"""

from __future__ import annotations

from typing import Final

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
_CRC_TABLE: Final[list[int]] = []
for _i in range(256):
    _crc = _i << 7
    for _ in range(8):
        _crc = ((_crc << 1) ^ _POLY) if _crc & 0x4000 else (_crc << 1)
        _crc &= 0x7FFF
    _CRC_TABLE.append(_crc)
# ... and 16 bits at a time: crc' = T16[(crc << 1) ^ chunk] (the register, 15 bits, is XORed
# into the chunk's top). From a zero register the CRC is linear in the bits, so the 2^16 table
# is the XOR of one for the high byte and one for the low byte.
_CRC_HI = [_crc15_bits(0, _bits(_i << 8, 16)) for _i in range(256)]
_CRC_LO = [_crc15_bits(0, _bits(_i, 16)) for _i in range(256)]
_CRC16: Final[list[int]] = [_h ^ _lo for _h in _CRC_HI for _lo in _CRC_LO]


# A stuffing state (the last bit, how many equal bits end the stream: 1..4 once a bit is in) is
# one small int, 4 * run bit + run - 1, so that a table entry can carry it: entry = stuff bits
# << 3 | next state. Tables per state over 7 and 8 bits are made bit by bit; those over 15 bits
# (the CRC) and 16 (two data bytes) from them: for each state and high part, the 8-bit row of
# the state it leaves, with the high part's stuff bits added to every entry.
def _state(run_bit: int, run: int) -> int:
    return 4 * run_bit + run - 1


def _stuff_table(width: int) -> bytes:
    table = bytearray(8 << width)
    for rb in (0, 1):
        for rl in range(1, 5):
            for v in range(1 << width):
                s, (nrb, nrl) = _stuff_bits((rb, rl), _bits(v, width))
                table[_state(rb, rl) << width | v] = s << 3 | _state(nrb, nrl)
    return bytes(table)


_STUFF8: Final[bytes] = _stuff_table(8)
_STUFF7 = _stuff_table(7)
_PLUS = [bytes((e + (k << 3)) & 0xFF for e in range(256)) for k in range(32)]


def _stuff_wide(high: bytes, high_width: int) -> bytes:
    rows = [_STUFF8[s << 8:(s + 1) << 8] for s in range(8)]
    return b"".join(rows[e & 7].translate(_PLUS[e >> 3])
                    for e in (high[s << high_width | v]
                              for s in range(8) for v in range(1 << high_width)))


_STUFF16: Final[bytes] = _stuff_wide(_STUFF8, 8)  # two data bytes
_STUFF15: Final[bytes] = _stuff_wide(_STUFF7, 7)  # the CRC
_FIXED_BITS = 15 + 1 + 2 + 7 + 3  # CRC, its delimiter, ACK slot and delimiter, EOF, intermission


def _header(can_id: int, dlc: int, extended: bool, remote: bool) -> tuple[int, int, int]:
    """(the frame's bits but the stuff bits after its header, CRC after the header, stuffing
    state after it): everything a frame's identifier, DLC and kind fix."""
    if extended:
        head = [0, *_bits(can_id >> 18, 11), 1, 1, *_bits(can_id & 0x3FFFF, 18),
                int(remote), 0, 0]
    else:
        head = [0, *_bits(can_id, 11), int(remote), 0, 0]
    head += _bits(dlc, 4)
    stuffed, (run_bit, run) = _stuff_bits((-1, 0), head)
    payload = 0 if remote else 8 * dlc
    return (len(head) + payload + _FIXED_BITS + stuffed, _crc15_bits(0, head),
            _state(run_bit, run))


_HEADERS: Final[dict[int, tuple[int, int, int]]] = {}  # _header's, by identifier, length and kind


def frame_bits(can_id: int, data: bytes | bytearray, extended: bool = False,
               remote: bool = False) -> int:
    """Bits a frame occupies on the bus, including stuffing and the 3-bit interframe space.

    The bus asks this once per frame it carries, so the data go two bytes at a time (one CRC
    and one stuffing look-up each; an odd last byte on its own), the CRC's stuffing is one
    look-up, and what the identifier, length and kind fix is computed once per such frame.
    Written for the compiled build (typed indexing of the payload's bytes, no calls)."""
    payload = bytes(data)
    k = len(payload)
    key = can_id << 7 | k << 2 | extended << 1 | remote
    fixed = _HEADERS.get(key)
    if fixed is None:
        if len(_HEADERS) >= 8192:  # (a fuzzer's identifiers: bounded)
            _HEADERS.clear()
        fixed = _HEADERS[key] = _header(can_id, k, extended, remote)
    n, crc, s = fixed
    if not remote and k:
        crc16, stuff16 = _CRC16, _STUFF16
        i = 0
        while i + 1 < k:
            c = payload[i] << 8 | payload[i + 1]
            crc = crc16[(crc << 1) ^ c]
            e = stuff16[s << 16 | c]
            n += e >> 3
            s = e & 7
            i += 2
        if k & 1:
            byte = payload[k - 1]
            crc = ((crc << 8) & 0x7FFF) ^ _CRC_TABLE[((crc >> 7) ^ byte) & 0xFF]
            e = _STUFF8[s << 8 | byte]
            n += e >> 3
            s = e & 7
    return n + (_STUFF15[s << 15 | crc] >> 3)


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
