"""The table-driven ``frame_bits`` (16 bits per step, issue 11) against the bit-by-bit
definition, for every kind of frame, and the tables themselves against their definition."""

from __future__ import annotations

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal_hil import can_timing as ct
from hal_hil.can_timing import frame_bits, frame_bits_reference
from sim_bridge.inproc_bus import VirtualCanChannel

ids = st.one_of(st.integers(0, 0x7FF).map(lambda i: (i, False)),
                st.integers(0, 0x1FFFFFFF).map(lambda i: (i, True)))
payloads = st.binary(max_size=8)
STATES = [(rb, rl) for rb in (0, 1) for rl in range(1, 5)]


@settings(max_examples=2000)
@given(ids, payloads, st.booleans(), st.booleans())
def test_every_kind_of_frame_equals_the_definition(ident, data, remote, as_bytearray):
    can_id, extended = ident
    payload = bytearray(data) if as_bytearray else data  # python-can's Message.data
    assert frame_bits(can_id, payload, extended, remote) == frame_bits_reference(
        can_id, data, extended, remote)


@given(ids, st.binary(min_size=9, max_size=20))
def test_a_payload_longer_than_classic_cans_still_equals_the_definition(ident, data):
    can_id, extended = ident
    assert frame_bits(can_id, data, extended) == frame_bits_reference(can_id, data, extended)


@pytest.mark.parametrize("fill", [0x00, 0xFF, 0x55, 0xAA, 0x0F, 0xF0, 0x1F, 0xE0])
@pytest.mark.parametrize("n", range(9))
def test_the_stuffing_extremes_equal_the_definition(fill, n):
    for can_id in (0x000, 0x7FF, 0x080, 0x181, 0x600, 0x70F):
        data = bytes([fill] * n)
        for remote in (False, True):
            assert frame_bits(can_id, data, False, remote) == frame_bits_reference(
                can_id, data, False, remote)


def test_the_8_and_7_bit_stuffing_tables_are_their_definition():
    for width, table in ((8, ct._STUFF8), (7, ct._STUFF7)):
        for rb, rl in STATES:
            for v in range(1 << width):
                stuffed, (nrb, nrl) = ct._stuff_bits((rb, rl), ct._bits(v, width))
                assert table[ct._state(rb, rl) << width | v] == stuffed << 3 | ct._state(nrb,
                                                                                      nrl)


@given(st.sampled_from(STATES), st.integers(0, 0xFFFF))
def test_the_16_bit_stuffing_table_is_its_definition(state, word):
    stuffed, after = ct._stuff_bits(state, ct._bits(word, 16))
    assert ct._STUFF16[ct._state(*state) << 16 | word] == stuffed << 3 | ct._state(*after)


@given(st.sampled_from(STATES), st.integers(0, 0x7FFF))
def test_the_crc_stuffing_table_counts_the_crcs_stuff_bits(state, crc):
    stuffed, _ = ct._stuff_bits(state, ct._bits(crc, 15))
    assert ct._STUFF15[ct._state(*state) << 15 | crc] >> 3 == stuffed


@given(st.integers(0, 0x7FFF), st.integers(0, 0xFFFF))
def test_the_16_bit_crc_step_is_16_single_bit_steps(crc, word):
    assert ct._CRC16[(crc << 1) ^ word] == ct._crc15_bits(crc, ct._bits(word, 16))


@given(ids, payloads, st.booleans(),
       st.sampled_from([10_000, 125_000, 333_333, 500_000, 800_000, 1_000_000]))
def test_the_wire_times_a_frame_by_its_exact_length(ident, data, remote, bitrate):
    can_id, extended = ident
    wire = VirtualCanChannel("t-frame-ns", bitrate)
    msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=extended,
                      is_remote_frame=remote)
    bits = frame_bits_reference(can_id, bytes(msg.data), extended, remote)
    assert wire.frame_ns(msg) == bits * 1_000_000_000 // bitrate
