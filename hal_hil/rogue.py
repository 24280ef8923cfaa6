"""Rogue traffic: what the master can tell from the frames although CAN carries no sender.

Two rules, pure logic (the master feeds them; no I/O here):

* **Two nodes with one node id** (:class:`DuplicateWatch`). One node's heartbeats come one
  producer period apart and change state only by NMT commands; two nodes sharing an id give
  themselves away by (a) heartbeats closer together than half the period that disagree on the
  NMT state, (b) five heartbeats within three periods even if they agree (one node's five take
  four: two nodes beat about twice as often, whatever their phase), or (c) a
  heartbeat in a state other than pre-operational after a boot-up and before the master has
  commanded that node again (a node that booted is pre-operational until told otherwise, CiA
  301 7.3.2.2.2), while a second node keeps its old state.
* **Frames on the master's own COB-IDs** (:class:`ForeignWatch`): NMT (0x000), SYNC (0x080,
  unless the kernel's broadcast manager sends it and the master's socket sees it come back),
  the master's heartbeat, the drives' RPDOs and SDO requests. A socket does not receive its own
  frames, so any such frame received was sent by somebody else: counted and logged, once per
  COB-ID; the master cannot know which frame a drive acted on, so it only reports.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

BOOT_UP, PRE_OPERATIONAL = 0x00, 0x7F
BEATS, IN_PERIODS = 5, 3  # rule (b): this many heartbeats in fewer periods than this


@dataclass
class _Seen:
    t: float | None = None
    state: int | None = None
    times: deque[float] = field(default_factory=lambda: deque(maxlen=BEATS))
    booted_unanswered: bool = False  # boot-up seen, no NMT command to the node since


@dataclass
class DuplicateWatch:
    """Per node id: is more than one node answering to it? ``heartbeat`` returns the reason
    the first time it can tell, else None."""

    period_s: float  # the drives' heartbeat producer time (0x1017)
    nodes: dict[int, _Seen] = field(default_factory=dict)
    found: dict[int, str] = field(default_factory=dict)

    def commanded(self, node_id: int) -> None:
        """The master sent an NMT command to ``node_id`` (0: to all)."""
        for n, seen in self.nodes.items():
            if node_id in (0, n):
                seen.booted_unanswered = False
                seen.state = None  # its next heartbeat may well say another state

    def heartbeat(self, node_id: int, state: int, t: float) -> str | None:
        """``t``: the frame's receive time (its timestamp, not when it was handled: frames a
        stalled receiver handles in a burst came at their own times)."""
        seen = self.nodes.setdefault(node_id, _Seen())
        why = None
        if state == BOOT_UP:
            seen.booted_unanswered = True
        elif seen.booted_unanswered and state != PRE_OPERATIONAL:
            why = (f"heartbeat state 0x{state:02X} after a boot-up with no NMT command since "
                   "(a node that booted is pre-operational)")
        elif seen.t is not None and self.period_s > 0 and t - seen.t < self.period_s / 2 \
                and seen.state not in (None, BOOT_UP) and state != seen.state:
            why = (f"heartbeats {1000 * (t - seen.t):.0f} ms apart disagree (state "
                   f"0x{seen.state:02X}, then 0x{state:02X})")
        seen.times.append(t)
        if why is None and self.period_s > 0 and len(seen.times) == BEATS \
                and t - seen.times[0] < IN_PERIODS * self.period_s:
            why = (f"{BEATS} heartbeats in {1000 * (t - seen.times[0]):.0f} ms, "
                   f"{BEATS - 1} periods of {1000 * self.period_s:.0f} ms are one node's")
        seen.t, seen.state = t, state
        if why is not None and node_id not in self.found:
            self.found[node_id] = f"two nodes answer as node {node_id}: {why}"
            return self.found[node_id]
        return None


@dataclass
class ForeignWatch:
    """Frames received on COB-IDs only the master sends."""

    own: frozenset[int]
    counts: dict[int, int] = field(default_factory=dict)

    def heard(self, can_id: int) -> bool:
        """True the first time a foreign frame comes on ``can_id`` (to say it once)."""
        if can_id not in self.own:
            return False
        n = self.counts.get(can_id, 0)
        self.counts[can_id] = n + 1
        return n == 0
