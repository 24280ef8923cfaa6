"""Software on-monitors, checked at servo level (each SYNC, or every ``EVERY`` seconds).

The seed's monitor: started (``on_start``), it turns its enable bit on, clears its buffers and
schedules its check; each check looks at the kill bit first (set: clear it and dismiss, never
to run again until started anew), then evaluates the condition; when it holds, the immediate
action happens at once (stopping a group's devices) and the conclusion is instantiated as a new
interpreter, and the monitor dismisses without rescheduling itself (its enable bit is cleared,
so it can be enabled again).

**Firing rule (level-triggered).** A monitor fires at the first check at which its condition is
true, including the first check after it is enabled: a guarded move whose force is already over
its limit when the move starts stops at once. This is the seed's check-then-act, and the
opposite of KRL's edge rule, under which a condition already true when the interrupt is switched
on never fires. The first check is at the first SYNC after enabling.

A monitor a drive checks (``hardware``: ``hal_hil.runtime.drive_armed``) keeps its record here
but is never evaluated by the host: its drive's trip report calls :meth:`Monitors.trip`, which
fires it as a check would; a kill dismisses it as any other, and ``released`` tells the caller
to clear the drive's enabled bit (after a trip as well).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hal_hil.runtime.code import MonitorSpec
from hal_hil.runtime.expressions import Environment, ProgramError, truth
from hal_hil.runtime.scheduler import ENABLE, KILL, Onid, Process


@dataclass(eq=False)
class Watch:
    """A started monitor: when it is next due and whose conclusions are its dependents."""

    onid: Onid
    spec: MonitorSpec
    owner: Process | None
    due: float


class Monitors:
    """The scheduled checks. ``fire(watch)`` is called for each monitor whose condition holds
    (the immediate action and posting the conclusion are the caller's); ``failed(watch, why)``
    for one whose condition cannot be evaluated (a division by zero, a quantity the drive does
    not report): that monitor is dismissed, the others are still checked."""

    def __init__(self, specs: list[MonitorSpec], period_s: float,
                 fire: Callable[[Watch], None],
                 failed: Callable[[Watch, str], None] | None = None,
                 hardware: frozenset[int] = frozenset(),
                 released: Callable[[Watch], None] | None = None) -> None:
        self.failed = failed
        self.hardware = hardware  # the monitors the drives check
        self.released = released or (lambda w: None)
        self.onids = [Onid(i) for i in range(len(specs))]
        self.specs = specs
        self.period_s = period_s
        self.fire = fire
        self.owners: dict[int, Process] = {}
        self.scheduled: dict[int, Watch] = {}
        self.now = 0.0
        self.checks = 0
        self.checked = [0] * len(specs)  # per monitor: its checks
        self.fired = [0] * len(specs)  # per monitor: how often it fired

    def start(self, onid: Onid) -> None:
        """The seed's first entry: enable bit on, buffers cleared, check scheduled."""
        onid.status |= ENABLE
        self.scheduled[onid.opc] = Watch(onid, self.specs[onid.opc],
                                         self.owners.get(onid.opc), self.now)

    def check(self, now: float, env: Environment) -> None:
        """Servo level: run every due check, in monitor order (deterministic)."""
        self.now = now
        for opc in sorted(self.scheduled):
            w = self.scheduled[opc]
            if w.due > now + 1e-9:
                continue
            if w.onid.status & KILL:  # disabled: clear and dismiss
                w.onid.status &= ~(KILL | ENABLE)
                del self.scheduled[opc]
                if opc in self.hardware:
                    self.released(w)
                continue
            if opc in self.hardware:  # its drive checks it: a trip calls trip()
                w.due = now + self.period_s
                continue
            self.checks += 1
            self.checked[opc] += 1
            try:
                holds = truth(w.spec.condition, env)
            except (ProgramError, ArithmeticError, ValueError, LookupError, TypeError) as exc:
                w.onid.status &= ~ENABLE
                del self.scheduled[opc]
                if self.failed is None:
                    raise
                self.failed(w, str(exc))
                continue
            if holds:
                w.onid.status &= ~ENABLE
                del self.scheduled[opc]
                self.fired[opc] += 1
                self.fire(w)
            else:
                w.due = now + (w.spec.every_s or self.period_s)

    def trip(self, opc: int) -> bool:
        """A drive reports monitor ``opc`` tripped: fire it now if it is going (False: it is
        not, and was not the program's to trip)."""
        w = self.scheduled.get(opc)
        if w is None or w.onid.status & KILL:
            return False
        w.onid.status &= ~ENABLE
        del self.scheduled[opc]
        self.fired[opc] += 1
        self.fire(w)
        self.released(w)
        return True

    def active(self) -> bool:
        return bool(self.scheduled)
