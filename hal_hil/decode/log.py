"""candump -L lines to python-can messages, one line at a time, each with its line number.

python-can's :class:`can.CanutilsLogReader` does the parsing (timestamp, channel, 11/29-bit id,
data, remote frames ``R``, CAN FD ``##``, error frames, the trailing ``R``/``T`` of ``-x``). Its
iterator stops at the first line it cannot parse, so the lines are shared
(:func:`itertools.tee`) between the reader and a loop that follows it line by line: a line the
reader raises on is reported as a :class:`BadLine` with its number and the reader is started
again on the lines after it. The
reader skips empty lines; what it accepts but candump never writes is refused here too: a line
that does not begin with ``(timestamp)`` (canplayer ignores those), an odd number of data hex
digits, more than 8 data bytes in a classic frame or a length CAN FD does not have, an 11-bit
identifier above 0x7FF.
"""

from __future__ import annotations

import gzip
import io
import itertools
import sys
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO, TypeVar

import can

FD_LENGTHS = frozenset({*range(9), 12, 16, 20, 24, 32, 48, 64})
T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class BadLine:
    """A line that is not candump format: its number (from 1) and its text."""

    line: int
    text: str
    reason: str = "not candump format"


def open_log(path: str | Path) -> TextIO:
    """The log as text; ``-`` is standard input, ``*.gz`` is read through gzip. Raises OSError
    when it cannot be opened. Undecodable bytes become U+FFFD (and the line is then bad)."""
    if str(path) == "-":
        return io.TextIOWrapper(sys.stdin.buffer, encoding="utf-8", errors="replace")
    if str(path).endswith(".gz"):
        return gzip.open(path, "rt", encoding="utf-8", errors="replace")  # type: ignore[return-value]
    return open(path, encoding="utf-8", errors="replace")  # the caller closes it


def _plausible(text: str, msg: can.Message) -> bool:
    """What python-can accepts but candump never writes."""
    if text[:1] != "(" and text.lstrip()[:1] != "(":
        return False
    if msg.is_error_frame or msg.is_remote_frame:
        return True
    n = len(msg.data)
    if n != msg.dlc:  # an odd number of hex digits: the last one became a byte of its own
        return False
    return n in FD_LENGTHS if msg.is_fd else n <= 8


def iter_log(lines: Iterable[str], on_frame: Callable[[can.Message, int], Iterable[T]],
             on_bad: Callable[[BadLine], Iterable[T]]) -> Iterator[T]:
    """What ``on_frame(message, line number)`` and ``on_bad(BadLine)`` return, in file order
    (one generator for reading and decoding: the decoder runs at the reader's pace). OSError
    while reading propagates.

    The reader takes the lines from one branch of :func:`itertools.tee`; this loop follows on
    the other, one line per message (skipping blank lines as the reader does), so it knows
    each message's line number and text without a Python-level step per line."""
    fed, seen = itertools.tee(lines)
    reader = can.CanutilsLogReader(fed)
    reader.stop = lambda: None  # type: ignore[method-assign] (the caller owns the file)
    number = 0
    messages = iter(reader)
    while True:
        try:
            msg = next(messages)
        except StopIteration:
            return
        except OSError:
            raise
        except Exception:  # whatever the reader raised on, the line is bad
            msg = None
            messages = iter(reader)  # a new iteration goes on with the next line
        text = next(seen)
        number += 1
        if text[:1] != "(":
            while not text.strip():  # the reader skips blank lines
                text = next(seen)
                number += 1
        # (three hex digits past 7FF: python-can reads a standard frame no 11-bit id can be)
        if msg is not None and (msg.arbitration_id <= 0x7FF or msg.is_extended_id
                                or msg.is_error_frame):
            n = msg.dlc
            if (text[0] == "(" and len(msg.data) == n and n <= 8) or _plausible(text, msg):
                yield from on_frame(msg, number)
                continue
        yield from on_bad(BadLine(number, text.rstrip("\r\n")))


def read_log(lines: Iterable[str]) -> Iterator[tuple[int, can.Message | BadLine]]:
    """``(line number, message)`` for each frame, ``(line number, BadLine)`` for each line that
    is not candump format, in file order. OSError while reading propagates."""
    return iter_log(lines, lambda msg, number: ((number, msg),), lambda bad: ((bad.line, bad),))
