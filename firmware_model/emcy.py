"""EMCY producer with the error register (0x1001) and the pre-defined error field (0x1003).

Frame on COB-ID 0x1014 (default 0x80 + node id), 8 bytes: error code (LE u16), error register,
five manufacturer bytes. An error is recorded in 0x1003 (newest at sub-index 1, at most eight)
whether or not it can be sent; it is sent only in pre-operational and operational, and not
within the EMCY inhibit time 0x1015 of the previous one (CiA 301 says such an EMCY is delayed;
here it is dropped from the bus but stays in the history).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Final

ERR_GENERIC: Final = 0x01
ERR_CURRENT: Final = 0x02
ERR_VOLTAGE: Final = 0x04
ERR_TEMPERATURE: Final = 0x08
ERR_COMMUNICATION: Final = 0x10
ERR_DEVICE_PROFILE: Final = 0x20
ERR_MANUFACTURER: Final = 0x80

HISTORY_DEPTH: Final = 8


def register_bits_for(code: int) -> int:
    """Error register bits that an error code implies (CiA 301 error code classes)."""
    bits = ERR_GENERIC
    top = code >> 12
    if top == 0x2:
        bits |= ERR_CURRENT
    elif top == 0x3:
        bits |= ERR_VOLTAGE
    elif top == 0x4:
        bits |= ERR_TEMPERATURE
    elif code & 0xFF00 in (0x8100, 0x8200):
        bits |= ERR_COMMUNICATION
    elif top == 0x8:
        bits |= ERR_DEVICE_PROFILE
    elif code >> 8 == 0xFF:
        bits |= ERR_MANUFACTURER
    return bits


class EmcyProducer:
    def __init__(self, send: Callable[[int, bytes], None]) -> None:
        self.send = send
        self.cob_id = 0x80
        self.enabled = True
        self.inhibit_us = 0
        self.can_send = False  # NMT state allows EMCY
        self.register = 0
        self.history: list[int] = []
        self._last_sent_us = -(1 << 62)

    def emit(self, code: int, now_us: int, register_bits: int | None = None,
             info: bytes = b"") -> None:
        """Record and (if allowed) send an error. ``register_bits`` stay set until cleared."""
        self.register |= register_bits_for(code) if register_bits is None else register_bits
        self.history.insert(0, code | (int.from_bytes(info[:2].ljust(2, b"\0"), "little") << 16))
        del self.history[HISTORY_DEPTH:]
        self._send(code, info, now_us)

    def warn(self, code: int, now_us: int, info: bytes = b"") -> None:
        """An error that does not latch: sent (with ``info``, up to 5 manufacturer-specific
        bytes) and recorded, the register is unchanged."""
        self.history.insert(0, code)
        del self.history[HISTORY_DEPTH:]
        self._send(code, info, now_us)

    def clear(self, now_us: int, remaining: int = 0) -> None:
        """An error gone: 'error reset / no error' (0x0000) sent with the register of the
        errors that ``remaining`` still are (CiA 301: 0 once all are gone)."""
        self.register = remaining
        self._send(0x0000, b"", now_us, force=True)

    def _send(self, code: int, info: bytes, now_us: int, force: bool = False) -> None:
        if not (self.can_send and self.enabled):
            return
        if not force and now_us - self._last_sent_us < self.inhibit_us:
            return
        self._last_sent_us = now_us
        self.send(self.cob_id, struct.pack("<HB5s", code, self.register, info[:5].ljust(5, b"\0")))
