"""Single-threaded virtual-time link between a canopen master and simulated drive nodes.

A canopen ``Network`` whose ``send_message`` (documented by canopen as the method to override
for a custom backend) hands each frame straight to the nodes, and whose nodes answer straight
into ``Network.notify``. Because delivery is synchronous, canopen's blocking SDO client works
without threads and without waiting: an SDO request's reply is queued before the client starts
waiting for it. Time moves only when :meth:`VirtualLink.run` ticks the nodes and the plant, so
a test or benchmark is deterministic and runs as fast as the code does.

Every frame, both ways, is recorded with its virtual timestamp; :meth:`VirtualLink.write_candump`
writes them in can-utils' ``candump -L`` format. (The timed in-process python-can bus with
arbitration and bus load is the rack's, see sim_bridge issue 3; this link models no bus timing.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import canopen

from firmware_model.node import DEFAULT_EDS, ServoNode
from hal_hil.candump import candump_text


class _DirectNetwork(canopen.Network):
    def __init__(self, link: VirtualLink) -> None:
        super().__init__()
        self._link = link
        self.bus = True  # "connected": canopen only checks truthiness before sending

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._link.deliver(can_id, bytes(data), remote)

    def check(self) -> None:
        return None


class VirtualLink:
    """Nodes + plant + a canopen master network, in one thread and one virtual clock."""

    def __init__(self, nodes: Sequence[ServoNode], plant_step: Callable[[float], None],
                 servo_period_us: int = 1000) -> None:
        self.nodes = list(nodes)
        self.plant_step = plant_step
        self.period_us = servo_period_us
        self.now_us = 0
        self.frames: list[tuple[int, int, bytes]] = []  # (t_us, can_id, data)
        self.network = _DirectNetwork(self)
        for node in self.nodes:
            node.transmit = self._transmitter(node)

    def add_master(self, node_id: int, eds: str | Path = DEFAULT_EDS) -> canopen.RemoteNode:
        """A canopen master-side node (SDO client, PDO maps) for ``node_id`` on this link."""
        remote = canopen.RemoteNode(node_id, str(eds))
        self.network.add_node(remote)
        return remote

    def power_on(self) -> None:
        for node in self.nodes:
            node.power_on()

    def deliver(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """A frame from the master side (or a test) onto the bus."""
        self.frames.append((self.now_us, can_id, data))
        for node in self.nodes:
            node.on_frame(can_id, data, remote)

    def _transmitter(self, sender: ServoNode) -> Callable[[int, bytes], None]:
        def transmit(can_id: int, data: bytes) -> None:
            self.frames.append((self.now_us, can_id, data))
            self.network.notify(can_id, bytearray(data), self.now_us * 1e-6)
            for node in self.nodes:  # the other nodes hear it too (heartbeats, for instance)
                if node is not sender:
                    node.on_frame(can_id, data)
        return transmit

    def sync(self) -> None:
        self.deliver(0x080, b"")

    def run(self, seconds: float = 0.0, *, ticks: int | None = None,
            sync_period_us: int | None = None) -> None:
        """Advance virtual time; optionally send SYNC every ``sync_period_us``."""
        n = ticks if ticks is not None else round(seconds * 1e6 / self.period_us)
        for _ in range(n):
            self.now_us += self.period_us
            if sync_period_us and self.now_us % sync_period_us == 0:
                self.sync()
            for node in self.nodes:
                node.tick()
            self.plant_step(self.period_us * 1e-6)

    def frames_with_id(self, can_id: int) -> list[bytes]:
        return [d for _, c, d in self.frames if c == can_id]

    def candump_lines(self, channel: str = "vcan0") -> list[str]:
        """The recorded frames as ``candump -L`` lines (absolute-format timestamps)."""
        return [candump_text(t, c, d, channel) for t, c, d in self.frames]

    def write_candump(self, path: str | Path, channel: str = "vcan0") -> None:
        Path(path).write_text("".join(line + "\n" for line in self.candump_lines(channel)))
