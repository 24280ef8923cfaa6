"""Rogue traffic: what the master can tell from the frames although CAN carries no sender.

Two rules, pure logic (the master feeds them; no I/O here):

* **Two nodes with one node id** (:class:`DuplicateWatch`). One node's NMT state changes only
  by an NMT command (or a boot-up); two nodes sharing an id give themselves away by (a)
  heartbeats that flip back, state A, then B, then A again, within 1.5 producer periods and with
  no NMT command to that node meanwhile (two nodes interleave; one node does not return to a
  state uncommanded), or (b) a heartbeat in a state other than pre-operational after a boot-up
  and before the master has commanded that node again (a node that booted is pre-operational
  until told otherwise, CiA 301 7.3.2.2.2), while a second node keeps its old state. Heartbeats
  merely closer together than the period prove nothing: a node starved and catching up (hal-sim
  in a slow guest) sends them 13 ms apart in the same state.
* **Frames on the master's own COB-IDs** (:class:`ForeignWatch`): NMT (0x000), SYNC (0x080,
  unless the kernel's broadcast manager sends it and the master's socket sees it come back),
  the master's heartbeat, the drives' RPDOs and SDO requests. A socket does not receive its own
  frames, so any such frame received was sent by somebody else: counted and logged, once per
  COB-ID; the master cannot know which frame a drive acted on, so it only reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

BOOT_UP, PRE_OPERATIONAL = 0x00, 0x7F
FLIP_WITHIN_PERIODS = 1.5  # rule (a): back to a state within this many periods (jitter)


@dataclass
class _Seen:
    t: float | None = None
    state: int | None = None
    before: tuple[float, int] | None = None  # the other state, when it was last heard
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
                seen.state = seen.before = None  # its next heartbeat may say another state

    def heartbeat(self, node_id: int, state: int, t: float) -> str | None:
        """``t``: the frame's receive time (its timestamp, not when it was handled: frames a
        stalled receiver handles in a burst came at their own times)."""
        seen = self.nodes.setdefault(node_id, _Seen())
        why = None
        if state == BOOT_UP:
            seen.booted_unanswered = True
            seen.state = None
        elif seen.booted_unanswered and state != PRE_OPERATIONAL:
            why = (f"heartbeat state 0x{state:02X} after a boot-up with no NMT command since "
                   "(a node that booted is pre-operational)")
        elif seen.before is not None and seen.state is not None and self.period_s > 0 \
                and state == seen.before[1] != seen.state \
                and t - seen.before[0] <= FLIP_WITHIN_PERIODS * self.period_s:
            why = (f"heartbeats flip back uncommanded within "
                   f"{1000 * (t - seen.before[0]):.0f} ms (state 0x{state:02X}, then "
                   f"0x{seen.state:02X}, then 0x{state:02X})")
        if state != BOOT_UP:
            if seen.state is not None and state != seen.state:
                seen.before = (seen.t, seen.state)  # the other state, last seen then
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
