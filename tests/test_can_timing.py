from hypothesis import given
from hypothesis import strategies as st

from hal_hil.can_timing import frame_bits, frame_bits_reference


def test_known_frame_lengths():
    # Unstuffed a standard frame with n data bytes is 47 + 8n bits (with 3 bits interframe).
    assert frame_bits(0x7FF, b"") >= 47
    # All-zero payload forces the most stuffing in the data field.
    assert frame_bits(0x000, bytes(8)) > frame_bits(0x555, bytes([0x55] * 8))


@given(st.integers(0, 0x7FF), st.binary(max_size=8), st.booleans())
def test_fast_path_equals_the_bit_by_bit_definition(can_id, data, remote):
    assert frame_bits(can_id, data, False, remote) == frame_bits_reference(can_id, data, False,
                                                                           remote)


@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8))
def test_extended_frames_too(can_id, data):
    assert frame_bits(can_id, data, True) == frame_bits_reference(can_id, data, True)


@given(st.integers(0, 0x7FF), st.binary(max_size=8))
def test_length_bounds(can_id, data):
    n = len(data)
    bits = frame_bits(can_id, data)
    unstuffed = 47 + 8 * n
    stuffable = 34 + 8 * n  # SOF..CRC
    assert unstuffed <= bits <= unstuffed + (stuffable - 1) // 4
