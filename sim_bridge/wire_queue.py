"""The frames waiting for the in-process wire, and which of them wins the bus next.

CAN arbitration as ``VirtualCanChannel`` models it: the next transmission starts when the bus is
free and a frame is ready (``start = max(bus free, earliest ready)``), and of the frames ready by
then the lowest identifier wins (equal identifiers, which CAN forbids between two transmitters
but a test may make, go in the order they were submitted).

The channel asks for the winner once per frame on the wire, so no question here looks at every
pending frame. Two heaps:

* ``ready``: the frames that were ready by the time the bus was last free, keyed by (id, seq).
  The bus only becomes free later, so each of them is in every arbitration from then on: the
  winner is the top of this heap, and the transmission starts when the bus is free;
* ``later``: the others (submitted while a frame is on the wire, or held back by a delay rule),
  keyed by (ready time, id, seq). When ``ready`` is empty the bus waits for the earliest of them,
  and of the frames ready at that very moment the lowest id wins: this heap's top.

A pending frame is a plain tuple ``(ready_ns, arbitration id, seq, duration_ns, msg, sender bus,
controller)``; ``seq`` is unique, so the heaps compare tuples in C and never a message.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterator

Pending = tuple  # (ready_ns, arbitration id, seq, duration_ns, msg, sender bus, controller)

_push = heapq.heappush
_pop = heapq.heappop


class PendingFrames:
    """The frames submitted to a wire and not yet through (retransmissions stay here)."""

    __slots__ = ("_later", "_ready")

    def __init__(self) -> None:
        self._ready: list[tuple[int, int, Pending]] = []  # (id, seq, frame)
        self._later: list[Pending] = []

    def __len__(self) -> int:
        return len(self._ready) + len(self._later)

    def __bool__(self) -> bool:
        return bool(self._ready or self._later)

    def __iter__(self) -> Iterator[Pending]:
        """Every pending frame, in no particular order."""
        for entry in self._ready:
            yield entry[2]
        yield from self._later

    def push(self, p: Pending, free_ns: int) -> None:
        """A frame that may arbitrate from ``p[0]`` on, the bus being free since ``free_ns``
        (a frame sent while the wire delivers the last one is ready at once)."""
        if p[0] <= free_ns:
            _push(self._ready, (p[1], p[2], p))
        else:
            _push(self._later, p)

    def winner(self, free_ns: int) -> tuple[Pending, int]:
        """The frame that wins the bus once it is free at ``free_ns``, and when it starts.
        ``free_ns`` never decreases from one call to the next (the wire's time moves on)."""
        later, ready = self._later, self._ready
        while later and later[0][0] <= free_ns:
            p = _pop(later)
            _push(ready, (p[1], p[2], p))
        if ready:
            return ready[0][2], free_ns
        p = later[0]
        return p, p[0]

    def take(self, p: Pending) -> None:
        """Remove ``p`` (the winner of the last arbitration, usually the top of a heap)."""
        ready, later = self._ready, self._later
        if ready and ready[0][2] is p:
            _pop(ready)
        elif later and later[0] is p:
            _pop(later)
        else:
            self.remove_if(lambda q: q is p)

    def remove_if(self, doomed: Callable[[Pending], bool]) -> int:
        """Remove every frame ``doomed(frame)`` says; how many went."""
        n = len(self)
        self._ready = [e for e in self._ready if not doomed(e[2])]
        self._later = [p for p in self._later if not doomed(p)]
        heapq.heapify(self._ready)
        heapq.heapify(self._later)
        return n - len(self)
