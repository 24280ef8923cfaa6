"""A timed, deterministic in-process CAN bus for python-can (interface name ``inproc``).

python-can's ``virtual`` interface copies every frame to every other bus at once and ignores
bitrate. This one models the wire: a shared :class:`VirtualCanChannel` (``wire.py``) owns a
virtual clock (integer nanoseconds), transmits one frame at a time for its exact stuffed length
at the configured bitrate, arbitrates pending frames by identifier (lowest wins, as on CAN),
stamps each received frame with the virtual time its last bit left the wire, and accounts bus
load. It can drop, delay or corrupt frames on request, and hit them with detected errors, for
fault tests.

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

from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import can

from sim_bridge.wire import _CHANNELS, Listener, VirtualCanChannel, get_channel, remove_channel
from sim_bridge.wire_faults import CanController, FaultRule

StateListener = Callable[[Any, can.BusState], None]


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


__all__ = ["FaultRule", "InProcessBus", "Listener", "StateListener", "VirtualCanChannel",
           "get_channel", "remove_channel"]
