"""The in-process CAN wire: a virtual clock, one frame at a time for its exact stuffed length,
arbitration by identifier, bus load (``sim_bridge/inproc_bus.py`` says what the wire does and
how python-can reaches it; this module is the wire itself, compiled where built).

Faults and error states: ``wire_faults.py`` (the base :class:`ErrorStates`, on the timers of
``wire_timers.py``); arbitration's queue: ``wire_queue.py``; the connections (python-can buses)
that send and receive: ``inproc_bus.py``.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import can

from hal_hil.can_timing import frame_bits
from sim_bridge import can_errors as ce
from sim_bridge.wire_faults import Arbitration, CanController, ErrorStates
from sim_bridge.wire_queue import PendingFrames

if TYPE_CHECKING:
    from sim_bridge.inproc_bus import InProcessBus

Listener = Callable[[can.Message], None]

_CHANNELS: dict[str, VirtualCanChannel] = {}


def get_channel(name: str, bitrate: int = 1_000_000) -> VirtualCanChannel:
    """The shared wire called ``name`` (created on first use)."""
    ch = _CHANNELS.get(name)
    if ch is None:
        ch = _CHANNELS[name] = VirtualCanChannel(name, bitrate)
    return ch


def remove_channel(name: str) -> None:
    _CHANNELS.pop(name, None)




class VirtualCanChannel(ErrorStates):
    """One CAN wire with a virtual clock."""

    def __init__(self, name: str, bitrate: int = 1_000_000) -> None:
        if bitrate <= 0:
            raise ValueError(f"bitrate must be positive, got {bitrate}")
        super().__init__()
        self.name = name
        self.bitrate = bitrate
        self.now_ns = 0
        self.buses = []
        self.monitors = []  # see every frame (loggers, bus-load meters)
        self.faults = []
        self._pending = PendingFrames()
        self._bus_free_ns = 0
        self._busy_ns = 0
        self._load_since_ns = 0
        self._delivering = False
        self._flushing = False
        self._background = False  # a connection made with background=True is on (see flush)
        self._ns_of_bits: dict[int, int] = {}  # frame bits -> ns at this bitrate
        self._next = None  # arbitration result, until it changes
        self._nfaults = 0  # len(faults) when _next was computed: a new rule invalidates it
        self._controllers = []
        # insertion-ordered (deterministic): counters not zero / bus-off / suspended
        self._dirty = {}
        self._bus_off = {}
        self._suspended = {}
        self._deaf = set()  # every controller of the connection bus-off
        self._run_ns = ce.RECESSIVE_RUN_BITS * 1_000_000_000 // bitrate
        self.frames_delivered = 0
        self.frames_dropped = 0
        self.frames_refused = 0  # a sender's transmit queue was full (the bus is saturated)
        self.frames_errored = 0  # transmissions hit by an error (each retransmission counts)
        self.frames_aborted = 0  # pending in a controller when it went bus-off
        self.offered_bits = 0

    # ---- time -------------------------------------------------------------------------------
    @property
    def now(self) -> float:
        return self.now_ns * 1e-9

    def run_until(self, t_ns: int) -> None:
        """Let virtual time pass until ``t_ns``: timers and frames in time order. Frames sent
        meanwhile (by timers or listeners) queue for the wire; none ends after ``t_ns``."""
        was = self._flushing
        self._flushing = True
        timers, pending = self._timers, self._pending
        try:
            while True:
                t_frame = self._arbitrate()[2] if pending else None
                if timers:
                    t_timer = timers[0][0]
                    if t_timer <= t_ns and (t_frame is None or t_timer < t_frame):
                        fn = heapq.heappop(timers)[2]
                        if t_timer > self.now_ns:
                            self.now_ns = t_timer
                        fn()
                        continue
                if t_frame is not None and t_frame <= t_ns:
                    self._deliver_next()
                    continue
                break
        finally:
            self._flushing = was
        self.now_ns = max(self.now_ns, t_ns)

    def run_for(self, seconds: float) -> None:
        self.run_until(self.now_ns + round(seconds * 1e9))

    # ---- the wire ---------------------------------------------------------------------------
    def frame_ns(self, msg: can.Message) -> int:
        """How long ``msg`` holds the wire: its exact stuffed length at the bitrate."""
        bits = frame_bits(msg.arbitration_id, msg.data, msg.is_extended_id, msg.is_remote_frame)
        ns = self._ns_of_bits.get(bits)
        if ns is None:
            ns = self._ns_of_bits[bits] = bits * 1_000_000_000 // self.bitrate
        return ns

    def submit(self, msg: can.Message, sender: InProcessBus | None,
               ctl: CanController | None = None) -> None:
        duration = self.frame_ns(msg)
        self.offered_bits += duration * self.bitrate // 1_000_000_000  # refused ones too
        if sender is not None and sender.tx_pending >= sender.tx_queue_len:
            self.frames_refused += 1
            raise can.CanOperationError(
                f"transmit buffer full ({sender.tx_queue_len} frames waiting for the bus)")
        ready = self.now_ns
        for rule in self.faults:
            if rule.action != "error" and rule.matches(msg):
                rule.count -= 1
                if rule.action == "drop":
                    self.frames_dropped += 1
                    return
                if rule.action == "delay":
                    ready += rule.delay_ns
                elif rule.action == "corrupt":
                    data = bytes(b ^ rule.xor[i % len(rule.xor)] for i, b in enumerate(msg.data))
                    msg = _copy(msg, data)
                break
        if sender is not None:
            sender.tx_pending += 1
        if self._bus_off and ctl in self._bus_off:
            ctl.held.append((msg, duration))  # bus-off: it waits for the recovery
            return
        self._pending.push((ready, msg.arbitration_id, next(self._seq), duration, msg, sender,
                            ctl), self._bus_free_ns)
        self._next = None
        if not (self._delivering or self._flushing):
            self.flush()

    def flush(self) -> None:
        """Deliver everything pending (and timers due meanwhile), advancing the clock, until
        nothing but background connections' frames waits.

        Not re-entered: a frame sent by a timer or a listener while this runs just joins the
        queue, so the wire keeps one timeline."""
        if self._flushing:
            return
        self._flushing = True
        timers, pending = self._timers, self._pending
        try:
            while pending and not self._only_background_waits():
                t_frame = self._arbitrate()[2]
                if timers and timers[0][0] < t_frame:
                    t_timer, _, fn = heapq.heappop(timers)
                    if t_timer > self.now_ns:
                        self.now_ns = t_timer
                    fn()
                    continue
                self._deliver_next()
        finally:
            self._flushing = False

    def _rewire(self) -> None:
        super()._rewire()
        self._background = any(b.background for b in self.buses)

    def _only_background_waits(self) -> bool:
        """Every pending frame is a background connection's (``background=True``: a traffic
        generator that may keep its queue full for good). A send from outside the wire's
        callbacks then returns: its frame, and whatever answered it, is through."""
        if not self._background:
            return False
        return all(p[5] is not None and p[5].background for p in self._pending)

    def _arbitrate(self) -> Arbitration:
        """The frame that wins the bus next, when it starts and ends, and the error rule that
        hits it (cached until the pending set or the list of fault rules changes)."""
        nxt = self._next
        if nxt is not None and self._nfaults == len(self.faults):
            return nxt
        if self._suspended:
            winner, start = self._arbitrate_suspended(self._bus_free_ns)
        else:
            winner, start = self._pending.winner(self._bus_free_ns)
        end = start + winner[3]
        hit = None
        self._nfaults = len(self.faults)
        if self._nfaults:
            hit = self._hit(winner, start, end)
            if hit is not None:
                end = start + hit[1]
        self._next = nxt = (winner, start, end, hit)
        return nxt

    def _deliver_next(self) -> None:
        winner, start, end, hit = self._arbitrate()
        self._next = None
        runs = self._recessive_before(start) if self._bus_off else None
        if hit is not None:
            self._bus_error(winner, start, end, hit[0], runs)
            return
        self._pending.take(winner)
        sender = winner[5]
        if sender is not None:
            sender.tx_pending -= 1
        self._busy_ns += end - start
        self._bus_free_ns = end
        if end > self.now_ns:
            self.now_ns = end
        changes = self._frame_ok(winner[6], end) if self._dirty else None
        # The receivers get the sent Message itself, stamped (no copy: this is the hot path;
        # a corrupted frame was copied at submit, so no sender's object is altered there).
        msg = winner[4]
        msg.timestamp = end * 1e-9
        msg.channel = self.name
        msg.is_rx = True
        self.frames_delivered += 1
        was = self._delivering
        self._delivering = True
        try:
            for mon in self.monitors:
                mon(msg)
            for bus in self.buses if not self._deaf else \
                    [b for b in self.buses if b not in self._deaf]:
                if bus is not sender or bus.receive_own_messages:
                    bus._deliver(msg)
            if runs is not None:
                self._recessive_after(runs, end)
            if changes:
                self._announce(changes, end)
        finally:
            self._delivering = was

    # ---- bus load ---------------------------------------------------------------------------
    def bus_load(self) -> float:
        """Fraction of the time since the last reset that the wire carried frames."""
        elapsed = self.now_ns - self._load_since_ns
        return self._busy_ns / elapsed if elapsed > 0 else 0.0

    def offered_load(self) -> float:
        """Bits senders tried to send since the last reset (including frames refused for a
        full transmit queue) over the bits the wire could carry: above 1, the bus is short."""
        elapsed = self.now_ns - self._load_since_ns
        return self.offered_bits * 1e9 / self.bitrate / elapsed if elapsed > 0 else 0.0

    def reset_load(self) -> None:
        self._busy_ns = 0
        self.offered_bits = 0
        self._load_since_ns = self.now_ns


def _copy(msg: can.Message, data: bytes, **kw: Any) -> can.Message:
    return can.Message(
        timestamp=kw.get("timestamp", msg.timestamp), arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame, dlc=msg.dlc if msg.is_remote_frame else len(data),
        data=data, channel=kw.get("channel", msg.channel), is_rx=True)
