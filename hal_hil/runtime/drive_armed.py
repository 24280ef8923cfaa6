"""On-monitors the drives check themselves: the language's side of hardware monitors (issue 12).

The seed has hardware on-monitors: "to enable a hardware monitor, ... look at the device
enabled bit. If already on, return. If not, turn on", checked by the servo, not by the
interpreter. A program's monitor whose condition is one joint quantity against a constant

    THETA(j) > c    THETA(j) < c    c < THETA(j)    ABS(THETA(j)) > c     (also >=, <=)

with ``THETA``, ``VELOCITY``, ``TORQUE`` or ``ERROR``, is such a monitor when ``j``'s drive has
hardware monitors (its EDS lists 0x2800.., ``Capabilities.hardware_monitors``): the program
runtime defines it on the drive before anything moves (SDO: quantity, comparison, threshold in
the drive's units, action), sets its enabled bit in 0x2810 when the monitor is enabled and
clears it when the monitor is disabled or has fired (SDO at interpreter level, never at servo
level). The drive checks it every servo tick and, when it holds, does the action itself in that
tick (quick stop when the monitor's immediate action is a STOP, else report only) and sends EMCY
0xFF20 + n; the runtime takes that EMCY as the monitor firing (its STOP of the group, then its
conclusion) instead of a drive failure. ``>=`` and ``<=`` are armed as ``>`` and ``<`` (the drive
compares whole counts). ``EVERY`` does not apply: the drive checks every servo tick.

A drive without hardware monitors, or with all of them taken, leaves the monitor to the host at
SYNC rate (software), and the runtime says so once, before the program runs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from hal_hil import drive_monitors
from hal_hil.drive_sdo import MasterError
from hal_hil.joint_link import JointLink
from hal_hil.runtime.code import MonitorSpec

QUANTITIES = {"THETA": "position", "VELOCITY": "velocity", "TORQUE": "torque",
              "ERROR": "following_error"}
_FLIP = {">": "<", "<": ">", ">=": "<=", "<=": ">="}
_STRICT = {">": ">", ">=": ">", "<": "<", "<=": "<"}


@dataclass(frozen=True)
class DriveCondition:
    """A condition a drive can check: joint, quantity (drive_monitors.QUANTITIES), comparison
    (``>``, ``<``, ``abs>``) and threshold (SI)."""

    joint: str
    quantity: str
    comparison: str
    threshold: float


def _quantity(x: tuple) -> tuple[str, str] | None:
    if len(x) == 3 and x[0] == "call" and x[1] in QUANTITIES and len(x[2]) == 1 \
            and x[2][0][0] == "joint":
        return x[2][0][1], QUANTITIES[x[1]]
    return None


def drive_condition(tree: tuple) -> DriveCondition | None:
    """The condition as a drive would check it, or None when it is not of that form."""
    if tree[0] != "bin" or tree[1] not in _FLIP:
        return None
    op, a, b = tree[1], tree[2], tree[3]
    if a[0] == "num":  # c < THETA(j): THETA(j) > c
        op, a, b = _FLIP[op], b, a
    if b[0] != "num":
        return None
    q = _quantity(a)
    if q is not None:
        return DriveCondition(q[0], q[1], _STRICT[op], float(b[1]))
    if a[0] == "call" and a[1] == "ABS" and _STRICT[op] == ">":
        q = _quantity(a[2][0])
        if q is not None:
            return DriveCondition(q[0], q[1], "abs>", float(b[1]))
    return None


@dataclass(frozen=True)
class Slot:
    link: JointLink
    number: int  # the drive's monitor n
    condition: DriveCondition
    action: str


class DriveArmed:
    """Which of a program's monitors the drives check, and on which drive's monitor."""

    def __init__(self, specs: Sequence[MonitorSpec], links: dict[str, JointLink],
                 note: Callable[[str], None],
                 groups: dict[str, tuple[str, ...]] | None = None) -> None:
        self.slots: dict[int, Slot] = {}
        used: dict[int, int] = {}  # node id -> monitors taken
        for k, spec in enumerate(specs):
            cond = drive_condition(spec.condition)
            if cond is None:
                continue
            link = links[cond.joint]
            n = used.get(link.cfg.node_id, 0)
            where = f"monitor {spec.name} (ON {_text(cond)})"
            if n >= link.caps.hardware_monitors:
                why = ("has no hardware monitors" if not link.caps.hardware_monitors
                       else f"has all its {link.caps.hardware_monitors} hardware monitors "
                            "taken")
                note(f"{where}: {cond.joint}'s drive {why}: checked by the host every SYNC")
                continue
            used[link.cfg.node_id] = n + 1
            # the drive stops its own joint only where the monitor's STOP includes it; a STOP
            # of other joints is the host's, on the trip's report
            stops_it = spec.stop is not None and cond.joint in (groups or {}).get(
                spec.stop, (spec.stop,))
            action = "quick_stop" if stops_it else "report"
            self.slots[k] = Slot(link, n, cond, action)
            note(f"{where}: checked by {cond.joint}'s drive, its hardware monitor {n} "
                 f"({action.replace('_', ' ')})")
        self._by_trip = {(s.link.cfg.node_id, s.number): k for k, s in self.slots.items()}

    def define(self) -> None:
        """Before anything moves: each monitor's definition on its drive, not enabled."""
        for s in self.slots.values():
            _define(s)

    def arm(self, k: int) -> None:
        s = self.slots[k]
        drive_monitors.enable(s.link, s.number)

    def disarm(self, k: int) -> None:
        s = self.slots[k]
        drive_monitors.disarm(s.link, s.number)

    def redefine(self, link: JointLink, going: set[int]) -> None:
        """``link``'s drive booted again (its table is empty): define its monitors again and
        enable those of ``going`` (the program's monitors that are started)."""
        for k, s in self.slots.items():
            if s.link is link:
                _define(s)
                if k in going:
                    drive_monitors.enable(link, s.number)

    def disarm_all(self) -> None:
        """The program has ended (or failed): every drive's bit clear, as far as each drive
        still answers (one that does not is stopped by the host anyway)."""
        for s in self.slots.values():
            with contextlib.suppress(MasterError):  # a lost drive: nothing to clear
                drive_monitors.disarm(s.link, s.number)

    def owner(self, link: JointLink, code: int) -> int | None:
        """The program's monitor an EMCY reports tripping on ``link``'s drive, if any."""
        n = drive_monitors.trip_number(code)
        return None if n is None else self._by_trip.get((link.cfg.node_id, n))


def _define(s: Slot) -> None:
    c = s.condition
    drive_monitors.define(s.link, s.number, c.quantity, c.comparison, c.threshold, s.action)


def _text(c: DriveCondition) -> str:
    q = {v: k for k, v in QUANTITIES.items()}[c.quantity]
    f = f"{q}({c.joint})"
    return f"ABS({f}) > {c.threshold:g}" if c.comparison == "abs>" else \
        f"{f} {c.comparison} {c.threshold:g}"
