"""Timers in an in-process wire's virtual time (``call_at``, ``call_every``).

``VirtualCanChannel`` (``wire.py``) runs these and its frames in one time order; this is
the timer half, kept apart so that each module has one job. A timer is ``(t_ns, seq, fn)`` on a
heap: equal times fire in the order they were set (``seq``, a counter the channel also numbers
its frames with). A periodic timer is one object that sets itself again before it calls its
function, so a SYNC producer or a rack's servo clock costs one heap entry per period and no
closure per firing.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable

Timer = tuple[int, int, Callable[[], None]]


class _Periodic:
    """``fn`` every ``period_ns`` from ``t_ns`` on, until cancelled."""

    __slots__ = ("alive", "fn", "period_ns", "t_ns", "timers")

    def __init__(self, timers: VirtualTimers, period_ns: int, fn: Callable[[], None],
                 first_ns: int) -> None:
        self.timers = timers
        self.period_ns = period_ns
        self.fn = fn
        self.t_ns = first_ns
        self.alive = True

    def __call__(self) -> None:
        if not self.alive:
            return
        self.t_ns += self.period_ns
        self.timers.call_at(self.t_ns, self)  # the next one first: fn may cancel it
        self.fn()

    def cancel(self) -> None:
        self.alive = False


class VirtualTimers:
    """The timer heap of a virtual clock whose time is ``now_ns`` (set by its owner)."""

    now_ns: int

    def __init__(self) -> None:
        self._timers: list[Timer] = []
        self._seq = itertools.count()

    def call_at(self, t_ns: int, fn: Callable[[], None]) -> None:
        heapq.heappush(self._timers, (t_ns, next(self._seq), fn))

    def call_every(self, period_ns: int, fn: Callable[[], None],
                   start_ns: int | None = None) -> Callable[[], None]:
        """Call ``fn`` every ``period_ns`` (first at ``start_ns``, default one period from
        now); returns a function that cancels it."""
        first = self.now_ns + period_ns if start_ns is None else start_ns
        timer = _Periodic(self, period_ns, fn, first)
        self.call_at(first, timer)
        return timer.cancel
