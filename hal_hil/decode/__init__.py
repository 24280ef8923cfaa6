"""``hal-hil decode``: a CANopen-aware reading of candump logs (docs/decode.md).

    from hal_hil.decode import decode_file
    for ev in decode_file("run.log", eds={4: "configs/plain_drive.eds"}):
        print(ev.line, ev.kind, ev.text)

Lines are read by python-can's ``CanutilsLogReader`` (:mod:`.log`), frames decoded by
:class:`Decoder` (:mod:`.canopen_events`) with canopen's object dictionaries (:mod:`.values`,
:mod:`.eds`), SDO transfers reassembled by :mod:`.sdo`, PDOs through the mapping the log itself
configured (:mod:`.pdo`). No I/O but the log and the EDS files.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from hal_hil.decode.canopen_events import KINDS, Decoder, Event, decode_frames
from hal_hil.decode.eds import DEFAULT_EDS, PROFILE_EDS, EdsError, eds_map
from hal_hil.decode.log import BadLine, iter_log, open_log, read_log


def bad_line_event(bad: BadLine) -> Event:
    return Event(bad.line, None, None, None, "bad", f"{bad.reason}: {bad.text}",
                 {"line_text": bad.text})


def decode_lines(lines: Iterable[str], decoder: Decoder | None = None,
                 **kw: Any) -> Iterator[Event]:
    """Events of candump -L lines, in order (decoded as the lines are read); a line that is
    not candump format is an event of kind ``bad`` (and decoding goes on). ``kw``:
    :class:`Decoder`'s (``eds``, ``default_eds``)."""
    dec = decoder or Decoder(**kw)
    return iter_log(lines, dec.decode, lambda bad: (bad_line_event(bad),))


def decode_file(path: str | Path, decoder: Decoder | None = None,
                **kw: Any) -> Iterator[Event]:
    """Events of a candump -L log (``-``: standard input, ``*.gz``: gzip). The file is opened
    now: OSError here, not at the first event; EdsError for an unusable EDS."""
    dec = decoder or Decoder(**kw)
    f = open_log(path)

    def events() -> Iterator[Event]:
        with f:
            yield from decode_lines(f, dec)

    return events()


__all__ = ["DEFAULT_EDS", "KINDS", "PROFILE_EDS", "BadLine", "Decoder", "EdsError", "Event",
           "decode_file", "decode_frames", "decode_lines", "eds_map", "read_log"]
