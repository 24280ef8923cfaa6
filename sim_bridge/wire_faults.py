"""Faults on the in-process wire: the rules that drop, delay, corrupt or hit frames with
errors, the CAN controllers, and what a detected error does.

``VirtualCanChannel`` (``inproc_bus.py``) runs the frames; :class:`ErrorStates` is its error
half, a mixin kept apart so that each module has one job (the per-controller counters are
``can_errors``: pure ISO 11898-1 fault confinement).

**Error states** (ISO 11898-1 fault confinement, counted by ``can_errors.FaultConfinement``).
Every bus connection is one CAN controller, or several (:meth:`InProcessBus.use_controllers`:
the rack's one connection stands for its six drives' controllers, and sends each frame with
:meth:`InProcessBus.send_from` naming the node's). A ``FaultRule("error")`` hits a frame with
an error every node detects: by default a CRC error (the frame runs to its ACK slot, then 7
bits of error flags, 8 of delimiter, 3 of intermission, ``can_errors.errored_frame_bits``). The
transmitter's TEC goes up by 8, every other controller on the wire that is not bus-off counts
REC + 1, and the transmitter retransmits (the frame stays pending and arbitrates again) until it
gets through or goes bus-off; a frame that gets through takes TEC - 1 and REC - 1 (above 127:
back to 119). An error-passive transmitter waits 8 more bit times (suspend transmission) after
each of its transmissions, successful or not, before it may start the next.

Bus-off: the frames the controller had pending are aborted (as Linux drops the frames in the
controller on bus-off and restart); frames sent while it is bus-off wait in its queue (a full
queue refuses with ``can.CanOperationError``, as SocketCAN's ENOBUFS) and arbitrate once it is
back. It sends nothing and receives nothing: a connection whose controllers are all bus-off
gets no frames. It recovers after 128 occurrences of 11 consecutive recessive bits, counted as
the wire has them: each frame's or error frame's end (ACK delimiter, EOF, intermission; error
delimiter, intermission) is one, and each 11 bit times of idle bus one more (the bus is idle
while no frame is on it; a frame's SOF ends a run). On an idle bus that is 128 x 11 bit times.

Error frames are delivered to listeners as python-can's socketcan interface gives them with
error reporting on: ``is_error_frame=True``, ``arbitration_id`` the error class bits of
``linux/can/error.h`` (CAN_ERR_FLAG masked off), 8 data bytes, one per controller of the
connection (``can_errors``: data[1] controller state, data[2]/[3] protocol error type and
location, data[6]/[7] TEC/REC), stamped at the end of the error frame. Monitors (loggers) get one
per error, the transmitter's, with ``arbitration_id`` the whole can_id (CAN_ERR_FLAG set), so
that a ``candump -L`` line of it reads ``200002A8#...`` (CAN_ERR_BUSOFF / CAN_ERR_CRTL folded
in when the error changed the transmitter's state). State frames without a bus error (back to
error active, CAN_ERR_RESTARTED) go to the controller's own connection only: python-can's log
reader takes an error frame without CAN_ERR_BUSERROR for a 29-bit data frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any

import can

from sim_bridge import can_errors as ce
from sim_bridge.wire_queue import Pending as _Pending
from sim_bridge.wire_queue import PendingFrames
from sim_bridge.wire_timers import VirtualTimers

if TYPE_CHECKING:
    from sim_bridge.inproc_bus import InProcessBus


@dataclass
class FaultRule:
    """Applies to the next ``count`` frames matching ``can_id`` (None: any) / ``predicate``.

    ``action``: "drop" (lost, never delivered), "delay" (held back ``delay_ns`` before it may
    arbitrate), "corrupt" (delivered with data XOR ``xor``, as an undetected error would), or
    "error" (a detected error: an error frame, counters, retransmission; module docstring):
    the next ``count`` transmissions that match, retransmissions included, or with
    ``start_ns`` every matching frame on the wire from then until ``end_ns`` (None: for good;
    ``count`` ignored; :meth:`burst`). ``sender``: only frames of that controller (a key
    given to ``use_controllers``, e.g. a rack node's id, or the controller object).
    ``after_bits``: the error is detected by every node after that many bits of the frame
    (a bit / stuff error) instead of as a CRC error at its end.
    """

    action: str
    can_id: int | None = None
    count: int = 1
    delay_ns: int = 0
    xor: bytes = b"\xff"
    predicate: Callable[[can.Message], bool] | None = None
    start_ns: int | None = None
    end_ns: int | None = None
    sender: Any = None
    after_bits: int | None = None

    @classmethod
    def burst(cls, start_ns: int, duration_ns: int, **kw: Any) -> FaultRule:
        """A burst of bus errors: every frame on the wire from ``start_ns`` for
        ``duration_ns`` is hit (a frame in flight at ``start_ns`` too)."""
        return cls("error", start_ns=start_ns, end_ns=start_ns + duration_ns, **kw)

    def matches(self, msg: can.Message) -> bool:
        if self.count <= 0:
            return False
        if self.can_id is not None and msg.arbitration_id != self.can_id:
            return False
        return self.predicate is None or self.predicate(msg)

    def hits(self, msg: can.Message, ctl: CanController | None, start: int, end: int) -> bool:
        """An "error" rule: does it hit this transmission, on the wire from start to end?"""
        if self.start_ns is not None:
            if end <= self.start_ns or (self.end_ns is not None and start >= self.end_ns):
                return False
        elif self.count <= 0:
            return False
        if self.sender is not None and (ctl is None or (
                self.sender is not ctl and self.sender != ctl.key)):
            return False
        if self.can_id is not None and msg.arbitration_id != self.can_id:
            return False
        return self.predicate is None or self.predicate(msg)


class CanController(ce.FaultConfinement):
    """One CAN controller on the wire: its counters, its connection, and the frames it holds
    while bus-off."""

    __slots__ = ("bus", "epoch", "held", "key", "suspend_ns")

    def __init__(self, bus: InProcessBus, key: Any) -> None:
        super().__init__()
        self.bus = bus
        self.key = key
        self.held: list[tuple[can.Message, int]] = []  # sent while bus-off: (msg, duration)
        self.suspend_ns = 0  # error passive: may not start a transmission before this
        self.epoch = 0  # bumped for each new recovery timer: a stale one does nothing



Hit = tuple[FaultRule, int]  # an error rule that hits a frame, ns the errored frame holds the wire
Arbitration = tuple[_Pending, int, int, Hit | None]  # winner, start ns, end ns, its hit


class ErrorStates(VirtualTimers):
    """The error-state half of :class:`sim_bridge.wire.VirtualCanChannel` (its base: it works
    on the wire state the channel sets up, declared here)."""

    name: str
    bitrate: int
    buses: list[InProcessBus]
    monitors: list[Callable[[can.Message], None]]
    faults: list[FaultRule]
    _pending: PendingFrames
    _bus_free_ns: int
    _busy_ns: int
    _run_ns: int
    _delivering: bool
    _next: Arbitration | None
    _controllers: list[CanController]
    _dirty: dict[CanController, None]
    _bus_off: dict[CanController, None]
    _suspended: dict[CanController, None]
    _deaf: set[InProcessBus]
    frames_errored: int
    frames_aborted: int

    def _arbitrate(self) -> Arbitration:
        raise NotImplementedError  # the channel's

    def _arbitrate_suspended(self, free: int) -> tuple[_Pending, int]:
        """Arbitration while error-passive transmitters sit out their suspend transmission
        (rare: every pending frame is looked at)."""
        susp = self._suspended
        for c in [c for c in susp if c.suspend_ns <= free]:
            del susp[c]

        def ready(p: _Pending) -> int:
            c = p[6]
            return c.suspend_ns if c in susp and c.suspend_ns > p[0] else p[0]

        start = max(free, min(ready(p) for p in self._pending))
        return min((p for p in self._pending if ready(p) <= start),
                   key=lambda p: (p[1], p[2])), start

    def _hit(self, p: _Pending, start: int, end: int) -> Hit | None:
        """The "error" rule that hits this transmission, and how long the errored frame
        holds the wire (ns)."""
        for rule in self.faults:
            if rule.action == "error" and rule.hits(p[4], p[6], start, end):
                bits = round(p[3] * self.bitrate / 1e9)
                after = rule.after_bits
                if after is not None:
                    after = max(1, min(after, bits - 11))
                return rule, ce.errored_frame_bits(bits, after) * 1_000_000_000 // self.bitrate
        return None

    def _recessive_before(self, start: int) -> list[tuple[CanController, int]]:
        """Runs of 11 recessive bits each bus-off controller sees up to the end of the
        transmission starting at ``start``: the idle bus before it, and its own end."""
        idle = (start - self._bus_free_ns) // self._run_ns if start > self._bus_free_ns else 0
        return [(c, idle + 1) for c in self._bus_off]

    def _recessive_after(self, runs: list[tuple[CanController, int]], t: int) -> None:
        for c, n in runs:
            if c in self._bus_off:
                if c.recessive_runs(n) is not None:
                    self._recover(c, t)
                else:
                    self._watch_recovery(c)

    def _watch_recovery(self, ctl: CanController) -> None:
        """A timer for when ``ctl`` recovers if the bus stays idle from its last frame on
        (a frame delivered before then sets a new one)."""
        ctl.epoch += 1
        self.call_at(self._bus_free_ns + ctl.runs_to_recovery() * self._run_ns,
                     partial(self._recovery_due, ctl, ctl.epoch))

    def _bus_error(self, winner: _Pending, start: int, end: int, rule: FaultRule,
                   runs: list[tuple[CanController, int]] | None) -> None:
        """A transmission hit by a detected error: counters, error frames, retransmission."""
        if rule.start_ns is None:
            rule.count -= 1
        self.frames_errored += 1
        self._busy_ns += end - start
        self._bus_free_ns = end
        self.now_ns = max(self.now_ns, end)
        ctl = winner[6]
        crc = rule.after_bits is None
        reports: list[tuple[CanController, bool, can.BusState | None]] = []
        if ctl is not None:
            reports.append((ctl, True, ctl.transmit_error()))
        for c in self._controllers:
            if c is not ctl and not c.bus_off:
                reports.append((c, False, c.receive_error()))
        for c, _, _ in reports:
            self._dirty[c] = None
        if ctl is not None:
            if ctl.bus_off:
                self._enter_bus_off(ctl, end)
            elif ctl.tec > ce.PASSIVE_ABOVE or ctl.rec > ce.PASSIVE_ABOVE:
                self._suspend(ctl, end)
        t = end * 1e-9
        was = self._delivering
        self._delivering = True
        try:
            if self.monitors:  # the transmitter's report (a sender without one: zeros)
                own, changed = (ctl, reports[0][2]) if ctl is not None else \
                    (ce.FaultConfinement(), None)
                cls, data = ce.bus_error_frame(own, True, crc, changed)
                raw = self._error_message(ce.CAN_ERR_FLAG | cls, data, t)
                for mon in self.monitors:
                    mon(raw)
            for c, tx, changed in reports:
                c.bus._deliver_error(self._error_message(
                    *ce.bus_error_frame(c, tx, crc, changed), t))
            if runs is not None:
                self._recessive_after(runs, end)
            self._announce([(c, s) for c, _, s in reports if s is not None], end, framed=True)
        finally:
            self._delivering = was

    def _error_message(self, can_id: int, data: bytes, t: float) -> can.Message:
        return can.Message(timestamp=t, arbitration_id=can_id, is_extended_id=False,
                           is_error_frame=True, dlc=ce.CAN_ERR_DLC, data=data,
                           channel=self.name, is_rx=True)

    def _suspend(self, ctl: CanController, end: int) -> None:
        ctl.suspend_ns = end + ce.SUSPEND_TRANSMISSION_BITS * 1_000_000_000 // self.bitrate
        self._suspended[ctl] = None

    def _enter_bus_off(self, ctl: CanController, end: int) -> None:
        """Bus-off: the controller's pending frames are aborted, it hears nothing, and a timer
        watches for its recovery on an idle bus."""
        self._bus_off[ctl] = None
        self._suspended.pop(ctl, None)
        ctl.epoch += 1
        ctl.recessive_runs(1)  # the error delimiter and intermission of this error frame
        aborted = self._pending.remove_if(lambda p: p[6] is ctl)
        if aborted:
            ctl.bus.tx_pending -= aborted
            self.frames_aborted += aborted
        self._next = None
        self._update_deaf(ctl.bus)
        self._watch_recovery(ctl)

    def _recovery_due(self, ctl: CanController, epoch: int) -> None:
        """Timer: ``ctl`` recovers now if the bus has been idle since its last frame."""
        if ctl.epoch != epoch or ctl not in self._bus_off:
            return
        need = ctl.runs_to_recovery()
        due = self._bus_free_ns + need * self._run_ns
        if self._pending and self._arbitrate()[1] < due:
            return  # a frame starts first: its delivery counts it and sets a new timer
        if self.now_ns < due:
            self.call_at(due, partial(self._recovery_due, ctl, epoch))
            return
        ctl.recessive_runs(need)
        was = self._delivering
        self._delivering = True
        try:
            self._recover(ctl, due)
        finally:
            self._delivering = was

    def _recover(self, ctl: CanController, t: int) -> None:
        """Out of bus-off (counters already 0): its held frames arbitrate again."""
        del self._bus_off[ctl]
        self._dirty.pop(ctl, None)
        for msg, duration in ctl.held:
            self._pending.push((t, msg.arbitration_id, next(self._seq), duration, msg, ctl.bus,
                                ctl), self._bus_free_ns)
        ctl.held.clear()
        self._next = None
        self._update_deaf(ctl.bus)
        ctl.bus._deliver_error(self._error_message(*ce.state_frame(ctl, restarted=True),
                                                   t * 1e-9))
        if ctl.bus.on_controller_state is not None:
            ctl.bus.on_controller_state(ctl.key, can.BusState.ACTIVE)

    def _frame_ok(self, ctl: CanController | None,
                  end: int) -> list[tuple[CanController, can.BusState]]:
        """A frame got through: TEC - 1 for its transmitter, REC - 1 for the others."""
        changes = []
        for c in list(self._dirty):
            if c.bus_off:
                continue
            changed = c.transmit_ok() if c is ctl else c.receive_ok()
            if changed is not None:
                changes.append((c, changed))
            if not (c.tec or c.rec):
                del self._dirty[c]
        if ctl is not None and (ctl.tec > ce.PASSIVE_ABOVE or ctl.rec > ce.PASSIVE_ABOVE):
            self._suspend(ctl, end)
        return changes

    def _announce(self, changes: list, t: int, framed: bool = False) -> None:
        """State changes to the controllers' connections (a state frame where no error frame
        carried it already) and their state listeners."""
        for c, state in changes:
            if not framed:
                c.bus._deliver_error(self._error_message(*ce.state_frame(c), t * 1e-9))
            if c.bus.on_controller_state is not None:
                c.bus.on_controller_state(c.key, state)

    def _update_deaf(self, bus: InProcessBus) -> None:
        if bus.controllers and all(c.bus_off for c in bus.controllers.values()):
            self._deaf.add(bus)
        else:
            self._deaf.discard(bus)

    def _rewire(self) -> None:
        """The set of controllers on the wire changed (a connection opened or closed)."""
        self._controllers = [c for b in self.buses for c in b.controllers.values()]
        alive = set(self._controllers)
        for d in (self._dirty, self._bus_off, self._suspended):
            for c in [c for c in d if c not in alive]:
                del d[c]
        self._deaf &= set(self.buses)

