"""can-utils' ``candump -L`` log format, written: one formatter for every log this project
writes (the in-process bus's, the virtual link's, a real-bus run's), so they cannot differ.

``(SSSSSSSSSS.UUUUUU) channel ID#DATA``: ten digits of seconds, six of microseconds, the channel
name, a 3-digit (or 8-digit extended) hex identifier, the data in upper-case hex (``R`` and an
optional length for a remote frame). No ``R``/``T`` direction suffix: candump -L writes none
(python-can's ``CanutilsLogWriter`` does), and readers of either accept it.
"""

from __future__ import annotations

import threading
from pathlib import Path

import can


class CandumpWriter:
    """Writes frames in ``candump -L`` format (absolute stamps). Safe to call from several
    threads at once (a real bus's receive thread and the threads that send), one whole line
    at a time."""

    def __init__(self, path: str | Path, channel_name: str = "vcan0") -> None:
        self._f = Path(path).open("w")  # noqa: SIM115 - closed by close()
        self.name = channel_name
        self._lock = threading.Lock()

    def __call__(self, msg: can.Message) -> None:
        line = candump_line(msg, self.name) + "\n"
        with self._lock:
            self._f.write(line)

    def flush(self) -> None:
        with self._lock:
            self._f.flush()

    def close(self) -> None:
        with self._lock:
            self._f.close()


CAN_ERR_FLAG = 0x20000000  # linux/can.h: an error frame's can_id, as candump prints it


def candump_line(msg: can.Message, channel: str = "vcan0") -> str:
    """One ``candump -L`` line for a received message. An error frame is written as candump
    writes one, ``200000XX#`` + 8 bytes: its class bits with CAN_ERR_FLAG (python-can's
    socketcan gives the class bits alone, the in-process bus the flag too)."""
    can_id, extended = msg.arbitration_id, msg.is_extended_id
    if msg.is_error_frame:
        can_id, extended = CAN_ERR_FLAG | (can_id & 0x1FFFFFFF), True
    return candump_text(round(msg.timestamp * 1e6), can_id, msg.data, channel,
                        extended, msg.is_remote_frame, msg.dlc)


def candump_text(t_us: int, can_id: int, data: bytes | bytearray, channel: str = "vcan0",
                 extended: bool = False, remote: bool = False, dlc: int = 0) -> str:
    """``(SSSSSSSSSS.UUUUUU) chan ID#DATA``, exactly as can-utils' ``candump -L`` writes it.
    (Called for every frame of every run's log: one format, one divmod.)"""
    ident = f"{can_id:08X}" if extended else f"{can_id:03X}"
    body = f"R{dlc if dlc else ''}" if remote else data.hex().upper()
    s, us = divmod(t_us, 1_000_000)
    return f"({s:010d}.{us:06d}) {channel} {ident}#{body}"
