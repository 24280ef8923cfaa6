"""CiA 301 network management on the node: states, commands, heartbeat timing. Pure logic.

States and what each allows (CiA 301 table 71): SDO in pre-operational and operational; PDO
only in operational; EMCY and SYNC in pre-operational and operational; heartbeat (NMT error
control) and NMT commands in every state but initialising. A reset node or reset communication
passes through initialising, sends the boot-up message and lands in pre-operational.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Final

NMT_START: Final = 0x01
NMT_STOP: Final = 0x02
NMT_PRE_OPERATIONAL: Final = 0x80
NMT_RESET_NODE: Final = 0x81
NMT_RESET_COMMUNICATION: Final = 0x82


class NmtState(IntEnum):
    """The value is the heartbeat byte for the state."""

    INITIALISING = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


SDO_STATES = frozenset({NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL})
EMCY_STATES = SDO_STATES
SYNC_STATES = SDO_STATES


class NmtSlaveState:
    """The NMT state of one node and the reset a command asks for."""

    def __init__(self) -> None:
        self.state = NmtState.INITIALISING

    def command(self, cs: int) -> int | None:
        """Apply an NMT command; return NMT_RESET_* when the node must reset, else None."""
        if cs in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self.state = NmtState.INITIALISING
            return cs
        if self.state == NmtState.INITIALISING:
            return None
        if cs == NMT_START:
            self.state = NmtState.OPERATIONAL
        elif cs == NMT_STOP:
            self.state = NmtState.STOPPED
        elif cs == NMT_PRE_OPERATIONAL:
            self.state = NmtState.PRE_OPERATIONAL
        return None

    def booted(self) -> None:
        """Initialisation finished and the boot-up message went out."""
        self.state = NmtState.PRE_OPERATIONAL


NEVER = 1 << 62  # a time no run reaches (us)


class HeartbeatConsumer:
    """Watches other nodes' heartbeats per 0x1016 (node id in bits 16-23, time ms in 0-15).

    Monitoring of a producer starts with its first heartbeat (CiA 301); a producer that then
    misses its time is reported once, and watched again from its next heartbeat.
    """

    def __init__(self) -> None:
        self.times_us: dict[int, int] = {}
        self.last_seen_us: dict[int, int] = {}
        self.lost: set[int] = set()
        self.next_due_us = NEVER  # the earliest time :meth:`expired` can report a producer

    def configure(self, entries: list[int]) -> None:
        self.times_us = {}
        for e in entries:
            node, ms = (e >> 16) & 0x7F, e & 0xFFFF
            if node and ms:
                self.times_us[node] = ms * 1000
        self.last_seen_us = {n: t for n, t in self.last_seen_us.items() if n in self.times_us}
        self._plan()

    def heard(self, node: int, now_us: int) -> bool:
        """A heartbeat from ``node``; True when it had been reported lost."""
        if node not in self.times_us:
            return False
        self.last_seen_us[node] = now_us
        self._plan()
        if node in self.lost:
            self.lost.discard(node)
            self._plan()
            return True
        return False

    def expired(self, now_us: int) -> list[int]:
        """Producers whose heartbeat has just timed out (nothing before :attr:`next_due_us`,
        so a caller may skip the call until then)."""
        out = []
        for node, seen in self.last_seen_us.items():
            if node not in self.lost and now_us - seen > self.times_us[node]:
                self.lost.add(node)
                out.append(node)
        if out:
            self._plan()
        return out

    def _plan(self) -> None:
        self.next_due_us = min((seen + self.times_us[node] + 1
                                for node, seen in self.last_seen_us.items()
                                if node not in self.lost), default=NEVER)
