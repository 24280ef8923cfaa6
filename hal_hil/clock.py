"""The host's time: virtual (the in-process bus's clock) or the wall clock.

The master and the drivers never sleep or read a clock themselves; they ask a ``Clock`` to call
them periodically and to wait until a condition holds. In virtual time (the embedded default)
waiting runs the bus's clock forward, so a whole program runs as fast as the code and gives the
same frames every time; in real time the same calls become a timer thread, and a wait sleeps
on a condition that the master signals (``changed``) whenever what it knows has moved on: after
each SYNC and once every drive's TPDOs for it are in, on heartbeats and EMCY. A waiter is woken
by the frame it waits for, not by a poll: on a machine where a system call is dear (User-Mode
Linux, one CPU for host, drives and candump) a 1 ms poll cost a tenth of the CPU.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import can

Listener = Callable[[can.Message], None]


class HostTimeoutError(TimeoutError):
    """A wait ran out; the message says what was awaited."""


class Clock(Protocol):
    def now(self) -> float: ...

    def call_every(self, period_s: float, fn: Callable[[], None],
                   spin_s: float | None = None) -> Callable[[], None]: ...

    def wait_until(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None: ...

    def changed(self) -> None:
        """What a waiter's predicate reads may have changed: look again."""

    def sleep(self, seconds: float) -> None: ...

    def listen(self, bus: can.BusABC, fn: Listener) -> Callable[[], None]: ...

    def kernel_periodic(self, bus: can.BusABC, msg: can.Message,
                        period_s: float) -> Callable[[], None] | None: ...


class VirtualClock:
    """Time of an in-process CAN channel (any object with ``now_ns``, ``call_every``,
    ``run_until``: the host does not import the simulation to use it)."""

    def __init__(self, wire: Any, step_s: float = 0.001) -> None:
        self.wire = wire
        self.step_ns = round(step_s * 1e9)

    def now(self) -> float:
        return self.wire.now_ns * 1e-9

    def call_every(self, period_s: float, fn: Callable[[], None],
                   spin_s: float | None = None) -> Callable[[], None]:
        return self.wire.call_every(round(period_s * 1e9), fn)

    def sleep(self, seconds: float) -> None:
        self.wire.run_until(self.wire.now_ns + round(seconds * 1e9))

    def listen(self, bus: Any, fn: Listener) -> Callable[[], None]:
        """Frames are handed over synchronously as the channel delivers them (one thread:
        that is what makes a run deterministic)."""
        bus.add_listener(fn)
        return lambda: None

    def kernel_periodic(self, bus: can.BusABC, msg: can.Message,
                        period_s: float) -> Callable[[], None] | None:
        return None  # the channel's timers are exact already

    def changed(self) -> None:
        """Nothing to wake: waiting here runs the channel, which evaluates after each step."""

    def wait_until(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = self.wire.now_ns + round(timeout_s * 1e9)
        while not pred():
            if self.wire.now_ns >= deadline:
                raise HostTimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")
            self.wire.run_until(min(deadline, self.wire.now_ns + self.step_ns))


class WallClock:
    """Real time. ``call_every`` runs ``fn`` on its own thread at absolute deadlines (sleeping
    to within ``spin_s`` of each, then spinning), so periods do not drift or accumulate
    jitter the way a plain sleep loop's do."""

    def __init__(self, spin_s: float = 0.0003, recheck_s: float = 0.02) -> None:
        self.spin_s = spin_s
        self.recheck_s = recheck_s  # a waiter looks again this often even if not woken
        self._changed = threading.Condition()

    def changed(self) -> None:
        with self._changed:
            self._changed.notify_all()

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)

    def listen(self, bus: can.BusABC, fn: Listener) -> Callable[[], None]:
        """Frames are received on python-can's notifier thread."""
        notifier = can.Notifier(bus, [fn])
        return notifier.stop

    def kernel_periodic(self, bus: can.BusABC, msg: can.Message,
                        period_s: float) -> Callable[[], None] | None:
        """On SocketCAN the kernel's broadcast manager sends ``msg`` every period with no
        user-space jitter (and the frames come back on the bus's own socket); elsewhere None:
        a timer thread of this clock has to send it."""
        if not getattr(bus, "channel_info", "").startswith("socketcan"):
            return None
        task = bus.send_periodic(msg, period_s)
        return task.stop

    def call_every(self, period_s: float, fn: Callable[[], None],
                   spin_s: float | None = None) -> Callable[[], None]:
        """``spin_s``: spin this long before each deadline (default: the clock's)."""
        spin = self.spin_s if spin_s is None else spin_s
        stop = threading.Event()

        def run() -> None:
            nxt = time.perf_counter() + period_s
            while not stop.is_set():
                while True:
                    left = nxt - time.perf_counter()
                    if left <= 0:
                        break
                    if left > spin:
                        time.sleep(left - spin)
                fn()
                nxt += period_s
                late = time.perf_counter() - nxt
                if late > period_s:  # stalled: skip what was missed, keep the phase
                    nxt += (int(late / period_s) + 1) * period_s

        t = threading.Thread(target=run, name="hal-hil-periodic", daemon=True)
        t.start()

        def cancel() -> None:
            stop.set()
            t.join(timeout=2)

        return cancel

    def wait_until(self, pred: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Sleeps until ``changed`` (or ``recheck_s``, for predicates on time alone)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise HostTimeoutError(f"timed out after {timeout_s:g} s waiting for {what}")
                self._changed.wait(min(left, self.recheck_s))
