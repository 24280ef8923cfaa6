"""The EMCY producer exactly (CiA 301 7.2.7): the error register bits per error-code class, the
frame's bytes, 0x1003's order and depth with the manufacturer info, the inhibit time, the NMT
gate, warnings and the error reset. Written against the survivors of a mutation run over
firmware_model/emcy.py (bench/mutation.py)."""

from __future__ import annotations

import pytest

from firmware_model.emcy import (
    ERR_COMMUNICATION,
    ERR_CURRENT,
    ERR_DEVICE_PROFILE,
    ERR_GENERIC,
    ERR_MANUFACTURER,
    ERR_TEMPERATURE,
    ERR_VOLTAGE,
    HISTORY_DEPTH,
    EmcyProducer,
    register_bits_for,
)


@pytest.mark.parametrize(("code", "bits"), [
    (0x1000, 0x01), (0x1FFF, 0x01),  # generic
    (0x2000, 0x03), (0x2310, 0x03), (0x2FFF, 0x03),  # current
    (0x3000, 0x05), (0x3210, 0x05), (0x3FFF, 0x05),  # voltage
    (0x4000, 0x09), (0x4310, 0x09), (0x4FFF, 0x09),  # temperature
    (0x5000, 0x01), (0x5530, 0x01), (0x6320, 0x01), (0x7000, 0x01),  # hardware, software
    (0x8100, 0x11), (0x8120, 0x11), (0x8130, 0x11), (0x8140, 0x11), (0x81FF, 0x11),
    (0x8200, 0x11), (0x8240, 0x11), (0x82FF, 0x11),  # communication, protocol error
    (0x8000, 0x21), (0x80FF, 0x21), (0x8300, 0x21), (0x8611, 0x21), (0x8FFF, 0x21),
    (0x9000, 0x01), (0xF000, 0x01), (0xFEFF, 0x01),  # external, additional functions
    (0xFF00, 0x81), (0xFF10, 0x81), (0xFFFF, 0x81),  # manufacturer-specific
])
def test_error_register_bits_per_code_class(code, bits):
    assert register_bits_for(code) == bits
    assert (ERR_GENERIC, ERR_CURRENT, ERR_VOLTAGE, ERR_TEMPERATURE, ERR_COMMUNICATION,
            ERR_DEVICE_PROFILE, ERR_MANUFACTURER) == (1, 2, 4, 8, 16, 32, 128)


def producer() -> tuple[EmcyProducer, list[tuple[int, bytes]]]:
    sent: list[tuple[int, bytes]] = []
    p = EmcyProducer(lambda cob, data: sent.append((cob, data)))
    return p, sent


def test_a_new_producer_sends_nothing_until_its_nmt_state_allows_and_keeps_history():
    p, sent = producer()
    assert (p.cob_id, p.enabled, p.inhibit_us, p.can_send, p.register, p.history) == \
        (0x80, True, 0, False, 0, [])
    p.emit(0x2310, 0)
    assert sent == [] and p.history == [0x2310] and p.register == 0x03
    p.can_send = True
    p.emit(0x3210, 10, info=b"\x12\x34\x56")
    assert sent == [(0x80, bytes([0x10, 0x32, 0x07, 0x12, 0x34, 0x56, 0, 0]))]
    assert p.history == [0x3210 | 0x3412 << 16, 0x2310]  # newest first, info's 2 bytes high


def test_the_frame_is_code_register_and_five_bytes_of_info_padded():
    p, sent = producer()
    p.can_send, p.cob_id = True, 0x85
    p.emit(0xFF10, 0, register_bits=0x91, info=b"\x01\x02\x03\x04\x05\x06\x07")
    assert sent == [(0x85, bytes([0x10, 0xFF, 0x91, 1, 2, 3, 4, 5]))]
    assert p.register == 0x91 and p.history == [0xFF10 | 0x0201 << 16]
    p.emit(0x1000, 1, info=b"\x12")  # one byte of info: the low byte of 0x1003's high word
    assert p.history[0] == 0x1000 | 0x0012 << 16
    assert sent[-1][1] == bytes([0x00, 0x10, 0x91, 0x12, 0, 0, 0, 0])


def test_history_keeps_the_newest_eight():
    p, _ = producer()
    for i in range(HISTORY_DEPTH + 3):
        p.emit(0x1000 + i, i)
    assert HISTORY_DEPTH == 8
    assert p.history == [0x1000 + i for i in range(HISTORY_DEPTH + 2, 2, -1)]
    for i in range(3):
        p.warn(0x2000 + i, 100 + i)
    assert p.history[:3] == [0x2002, 0x2001, 0x2000] and len(p.history) == HISTORY_DEPTH


def test_inhibit_time_drops_what_comes_too_soon_but_never_the_error_reset():
    p, sent = producer()
    p.can_send, p.inhibit_us = True, 1000
    p.emit(0x1000, 0)  # the first one goes out at once, whatever the time
    p.emit(0x2000, 999)  # too soon: recorded, not sent
    p.emit(0x3000, 1000)  # exactly the inhibit time later: sent
    p.clear(1001)  # the reset goes out even inside the inhibit time
    p.emit(0x4000, 1500)  # 500 us after the reset: too soon (the reset counts)
    p.emit(0x4310, 2001)
    codes = [d[0] | d[1] << 8 for _, d in sent]
    assert codes == [0x1000, 0x3000, 0x0000, 0x4310]
    assert p.history[:2] == [0x4310, 0x4000]


def test_a_warning_leaves_the_register_and_a_reset_clears_it():
    p, sent = producer()
    p.can_send = True
    p.emit(0x8130, 0)
    p.warn(0xFF10, 10)
    assert p.register == 0x11  # the warning added no bit
    assert sent[-1][1] == bytes([0x10, 0xFF, 0x11, 0, 0, 0, 0, 0])
    p.clear(20)
    assert p.register == 0 and sent[-1][1] == bytes(8)
    assert p.history[:2] == [0xFF10, 0x8130]  # the reset is no entry of 0x1003


def test_a_disabled_producer_sends_nothing_not_even_the_reset():
    p, sent = producer()
    p.can_send, p.enabled = True, False  # 0x1014 bit 31: EMCY not valid
    p.emit(0x1000, 0)
    p.clear(1)
    assert sent == [] and p.history == [0x1000] and p.register == 0
