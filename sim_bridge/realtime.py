"""Run drive nodes and their plant against a python-can bus in wall-clock time.

This is the real-time side of the time model: the nodes see frames as they arrive on a real
(or python-can virtual) bus and their servo ticks are paced to the wall clock, as a real drive's
are. A thread receives with a timeout up to the next tick, hands each frame to every node (a
node ignores what is not addressed to it) and catches up on ticks it is late for; if it falls
more than ``max_lag_s`` behind (a stalled machine) it drops the backlog instead of racing.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence

import can

from firmware_model.node import ServoNode

logger = logging.getLogger(__name__)


def bus_transmit(bus: can.BusABC) -> Callable[[int, bytes], None]:
    """A node ``transmit`` callable that sends standard-id data frames on ``bus``."""

    def transmit(can_id: int, data: bytes) -> None:
        try:
            bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except can.CanError as exc:  # a full queue or a bus-off is a lost frame, not a crash
            logger.warning("send 0x%03X failed: %s", can_id, exc)

    return transmit


class RealTimeRunner:
    """Owns a thread that runs ``nodes`` and ``plant_step(dt)`` at the servo period."""

    def __init__(self, bus: can.BusABC, nodes: Sequence[ServoNode],
                 plant_step: Callable[[float], None], servo_period_us: int = 1000,
                 max_lag_s: float = 0.1) -> None:
        self.bus = bus
        self.nodes = list(nodes)
        self.plant_step = plant_step
        self.period_s = servo_period_us * 1e-6
        self.max_lag_s = max_lag_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.ticks = 0
        self.dropped_ticks = 0
        self.error: BaseException | None = None
        self.lock = threading.Lock()  # held while nodes run: take it to inspect them

    def start(self) -> RealTimeRunner:
        for node in self.nodes:
            node.transmit = bus_transmit(self.bus)
        self._thread = threading.Thread(target=self._run, name="hal-sim-rt", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self.error is not None:
            raise RuntimeError("real-time runner failed") from self.error

    def __enter__(self) -> RealTimeRunner:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        try:
            with self.lock:
                for node in self.nodes:
                    if not node.powered:
                        node.power_on()
            next_tick = time.monotonic() + self.period_s
            while not self._stop.is_set():
                timeout = next_tick - time.monotonic()
                msg = self.bus.recv(timeout=max(0.0, timeout))
                with self.lock:
                    if msg is not None and not msg.is_error_frame:
                        data = bytes(msg.data)
                        for node in self.nodes:
                            node.on_frame(msg.arbitration_id, data, msg.is_remote_frame)
                    now = time.monotonic()
                    if now - next_tick > self.max_lag_s:
                        skipped = int((now - next_tick) / self.period_s)
                        self.dropped_ticks += skipped
                        next_tick += skipped * self.period_s
                    while now >= next_tick:
                        for node in self.nodes:
                            node.tick()
                        self.plant_step(self.period_s)
                        self.ticks += 1
                        next_tick += self.period_s
        except BaseException as exc:  # surfaced by stop()
            logger.exception("real-time runner died")
            self.error = exc
