"""The embedded default: the rack on an in-process bus, in virtual time, in this process.

``EmbeddedArm`` is what a host (or a test, or a benchmark) uses when it wants the simulated arm
without any other process: a fresh in-process CAN channel, the rack attached to it with its own
bus connection, and a second bus connection for the host. Time moves when the host sends (the
frames' own durations) or calls :meth:`run_for`.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import can

from hal_hil.candump import CandumpWriter
from sim_bridge.config import load_rack_config
from sim_bridge.inproc_bus import InProcessBus, remove_channel
from sim_bridge.rack import Rack

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "configs" / "stanford_arm.yaml"
_ids = itertools.count()


class EmbeddedArm:
    def __init__(self, config: str | Path = DEFAULT_CONFIG, channel: str | None = None,
                 candump: str | Path | None = None, power_on: bool = True) -> None:
        self.config = load_rack_config(config)
        self.channel_name = channel or f"embedded-{next(_ids)}"
        self.rack_bus = InProcessBus(self.channel_name, bitrate=self.config.bitrate)
        self.wire = self.rack_bus.wire
        self.candump = CandumpWriter(candump) if candump else None
        if self.candump is not None:
            self.wire.monitors.append(self.candump)
        self.rack = Rack(self.config, self.rack_bus, lambda: self.wire.now_ns // 1000)
        self.rack_bus.add_listener(self.rack.on_message)
        self.rack.attach_virtual(self.wire)
        self.host_bus: can.BusABC = InProcessBus(self.channel_name,
                                                 bitrate=self.config.bitrate)
        if power_on:
            self.rack.power_on()
            self.wire.run_for(0.002)  # the drives finish their self-test (NRTSO -> SOD)

    @property
    def plant(self):
        return self.rack.plant

    @property
    def nodes(self):
        return self.rack.nodes

    def run_for(self, seconds: float) -> None:
        self.wire.run_for(seconds)

    def close(self) -> None:
        if self.candump is not None:
            self.candump.close()
        self.host_bus.shutdown()
        self.rack_bus.shutdown()
        remove_channel(self.channel_name)

    def __enter__(self) -> EmbeddedArm:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
