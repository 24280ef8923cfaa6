"""A timed, deterministic in-process CAN bus for python-can (interface name ``inproc``).

python-can's ``virtual`` interface copies every frame to every other bus at once and ignores
bitrate. This one models the wire: a shared :class:`VirtualCanChannel` owns a virtual clock
(integer nanoseconds), transmits one frame at a time for its exact stuffed length at the
configured bitrate, arbitrates pending frames by identifier (lowest wins, as on CAN), stamps each
received frame with the virtual time its last bit left the wire, and accounts bus load. It can
drop, delay or corrupt frames on request, and hit them with detected errors, for fault tests.

Time moves only when someone moves it, which makes runs deterministic:

* ``bus.send()`` puts the frame in the channel and, unless the channel is already delivering,
  runs the wire until nothing is pending. So a request and its answer complete inside one
  ``send()`` (canopen's blocking SDO client works without threads), and the clock advances by
  the frames' real durations.
* ``channel.run_until(t)`` / ``run_for(dt)`` let time pass, firing timers (``call_at``,
  ``call_every``: a SYNC producer, a rack's servo ticks) and frames in time order.

Receivers either register a listener (``bus.add_listener(fn)``, called synchronously with each
delivered message: the virtual-time way) or read with ``bus.recv()``, which returns what has
been delivered and never waits (there is no wall time to wait for).

Faults and error states (``FaultRule``; a controller's counters, error frames, bus-off and
recovery): ``sim_bridge/wire_faults.py``. Arbitration's queue: ``sim_bridge/wire_queue.py``;
timers: ``sim_bridge/wire_timers.py``.

Not modelled: errors on an idle bus or on error frames, overload frames, and ACK errors: a frame
always has an acknowledging receiver, as with python-can's virtual bus.

Usage from python-can: ``can.Bus(interface="inproc", channel="arm", bitrate=1_000_000)``; buses
with the same channel name share one wire. ``get_channel(name)`` returns the wire itself.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import can

from hal_hil.can_timing import frame_bits
from sim_bridge import can_errors as ce
from sim_bridge.wire_faults import CanController, ErrorStates, FaultRule
from sim_bridge.wire_queue import Pending, PendingFrames
from sim_bridge.wire_timers import VirtualTimers

Listener = Callable[[can.Message], None]
StateListener = Callable[[Any, can.BusState], None]

_CHANNELS: dict[str, VirtualCanChannel] = {}


def get_channel(name: str, bitrate: int = 1_000_000) -> VirtualCanChannel:
    """The shared wire called ``name`` (created on first use)."""
    ch = _CHANNELS.get(name)
    if ch is None:
        ch = _CHANNELS[name] = VirtualCanChannel(name, bitrate)
    return ch


def remove_channel(name: str) -> None:
    _CHANNELS.pop(name, None)


_Hit = tuple  # (rule, ns the errored frame holds the wire)


class VirtualCanChannel(ErrorStates, VirtualTimers):
    """One CAN wire with a virtual clock."""

    def __init__(self, name: str, bitrate: int = 1_000_000) -> None:
        if bitrate <= 0:
            raise ValueError(f"bitrate must be positive, got {bitrate}")
        VirtualTimers.__init__(self)
        self.name = name
        self.bitrate = bitrate
        self.now_ns = 0
        self.buses: list[InProcessBus] = []
        self.monitors: list[Listener] = []  # see every frame (loggers, bus-load meters)
        self.faults: list[FaultRule] = []
        self._pending = PendingFrames()
        self._bus_free_ns = 0
        self._busy_ns = 0
        self._load_since_ns = 0
        self._delivering = False
        self._flushing = False
        self._background = False  # a connection made with background=True is on (see flush)
        self._ns_of_bits: dict[int, int] = {}  # frame bits -> ns at this bitrate
        self._next: tuple | None = None  # arbitration result, until it changes
        self._nfaults = 0  # len(faults) when _next was computed: a new rule invalidates it
        self._controllers: list[CanController] = []
        # insertion-ordered (deterministic): counters not zero / bus-off / suspended
        self._dirty: dict[CanController, None] = {}
        self._bus_off: dict[CanController, None] = {}
        self._suspended: dict[CanController, None] = {}
        self._deaf: set[InProcessBus] = set()  # every controller of the connection bus-off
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

    def _arbitrate(self) -> tuple[Pending, int, int, _Hit | None]:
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


class InProcessBus(can.BusABC):
    """A python-can bus on a :class:`VirtualCanChannel`: one CAN controller, or one per key
    after :meth:`use_controllers`."""

    def __init__(self, channel: Any = "inproc0", bitrate: int = 1_000_000,
                 receive_own_messages: bool = False, tx_queue_len: int = 64,
                 receive_error_frames: bool = True, background: bool = False,
                 **kwargs: Any) -> None:
        self.tx_queue_len = tx_queue_len  # frames that may wait for the bus, as a controller's
        # A background connection (a traffic generator, cangen's part) is not waited for: a
        # send from outside the wire's callbacks returns once only background frames are
        # pending, not when the wire is idle (which a saturating generator never lets it be).
        self.background = background
        self.tx_pending = 0
        self.channel_info = f"in-process CAN channel {channel!r}"
        self.wire = get_channel(str(channel), bitrate)
        self.receive_own_messages = receive_own_messages
        self.receive_error_frames = receive_error_frames
        self._queue: deque[can.Message] = deque()
        self._listeners: list[Listener] = []
        self.controllers: dict[Any, CanController] = {None: CanController(self, None)}
        self._default: CanController | None = self.controllers[None]
        self.on_controller_state: StateListener | None = None
        self.wire.buses.append(self)
        self.wire._rewire()
        super().__init__(channel=channel, **kwargs)

    def use_controllers(self, keys: Iterable[Any],
                        on_state: StateListener | None = None) -> None:
        """This connection stands for one CAN controller per key from now on (each counts its
        own errors; send with :meth:`send_from`); ``on_state(key, state)`` is called when one's
        error state changes. Only before it has sent anything."""
        if self.tx_pending or any(c.tec or c.rec for c in self.controllers.values()):
            raise ValueError("use_controllers: the connection has already been on the bus")
        self.controllers = {k: CanController(self, k) for k in keys}
        self._default = None
        self.on_controller_state = on_state
        self.wire._rewire()

    def add_listener(self, fn: Listener) -> None:
        """Call ``fn(msg)`` synchronously for each frame delivered to this bus."""
        self._listeners.append(fn)

    def _deliver(self, msg: can.Message) -> None:
        if self._filters is None or self._matches_filters(msg):  # None: no filters set
            self._hand(msg)

    def _deliver_error(self, msg: can.Message) -> None:
        """An error frame of one of its controllers (SocketCAN: not subject to the filters)."""
        if self.receive_error_frames:
            self._hand(msg)

    def _hand(self, msg: can.Message) -> None:
        """To the listeners, else to the receive queue."""
        if self._listeners:
            for fn in self._listeners:
                fn(msg)
        else:
            self._queue.append(msg)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._default is None:
            raise can.CanOperationError(
                "this connection sends through its controllers: send_from(key, msg)")
        self.wire.submit(msg, self, self._default)

    def send_from(self, key: Any, msg: can.Message) -> None:
        """Send ``msg`` through the controller called ``key`` (:meth:`use_controllers`)."""
        self.wire.submit(msg, self, self.controllers[key])

    @property
    def state(self) -> can.BusState:
        """The controller's error state: ACTIVE, PASSIVE or ERROR (bus-off); with several
        controllers, the worst of them."""
        return max((c.state for c in self.controllers.values()), key=lambda s: s.value)

    def controller_state(self, key: Any = None) -> can.BusState:
        return self.controllers[key].state

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._queue:
            return self._queue.popleft(), True
        return None, True

    def shutdown(self) -> None:
        if self in self.wire.buses:
            self.wire.buses.remove(self)
            self.wire._rewire()
        super().shutdown()

    @staticmethod
    def _detect_available_configs() -> list[dict[str, Any]]:
        return [{"interface": "inproc", "channel": name} for name in _CHANNELS]
