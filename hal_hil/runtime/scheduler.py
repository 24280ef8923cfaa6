"""The interpreter scheduler, after the seed's SAIL procedures (PRIVRN.DOC, "THE INTERPRETER
SCHEDULER"): process records, one FIFO run queue, SPROUT, TERMINATE, WAIT, WAIT_ENABLE,
RUN_ENABLE, DISABLE; event waits for SIGNAL/WAIT and PAUSE besides.

Pure logic: no clock, no bus. What a monitor does when it is started is the caller's
(``on_start``, the seed's ``PUSHJ (ONID:OPC(...))``). Every step is recorded in ``trace`` as
``(what, pid)`` so tests can compare schedules.

Two readings of the seed made explicit:

* The seed's WAIT_ENABLE tests ``ONID:NEXT(MON) = NULL`` to mean "not yet on a wait-on list",
  but the last element of a list also has NEXT = NULL; here membership is its own flag, so a
  monitor joins a process's wait-ons once ("WAIT_ENABLE adds one to WAITONS once"); a
  process that terminates gives its wait-ons up (the seed leaves them chained to a dead
  record, and no later WAIT_ENABLE could list them again).
* TERMINATE of a process with live dependents is the seed's error "active process depends on
  block being exited" (there the process reports it, waits for its dependents and then
  terminates); here it raises :class:`SchedulerError`, and the process stays as it was: a
  program with that error is stopped.

A **device** started by START_MOVE is a dependent like a sprouted process (``adopt``): it is
counted in its mother's DEPENDENTS, never queued, and ``terminate``\\ d when its last joint has
finished, which wakes a mother in dependent wait exactly as a dying child does.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

RUN, DEPENDENT_WAIT, EVENT_WAIT = 0, 1, 2  # WAITTYPE
ENABLE, KILL = 0o1, 0o2  # ONID:STATUS bits


class SchedulerError(RuntimeError):
    pass


@dataclass(eq=False)
class Onid:
    """One on-monitor's record: STATUS (ENABLE, KILL), OPC (its index in the code's monitor
    table); ``listed``: on some process's wait-on list (the seed's NEXT chaining)."""

    opc: int
    status: int = 0
    listed: bool = False


@dataclass(eq=False)
class Process:
    """PROCESSID: PC, DEPENDENTS, WAITTYPE, MOTHER, WAITONS (head first, as the seed chains
    them); ``kind`` is "interpreter" or "device"."""

    pid: int
    pc: int
    mother: Process | None
    kind: str = "interpreter"
    dependents: int = 0
    waittype: int = RUN
    waitons: list[Onid] = field(default_factory=list)
    alive: bool = True
    waiting_for: str = ""  # what an event wait waits for (for messages)

    def __repr__(self) -> str:
        return f"<{self.kind} {self.pid} pc={self.pc} deps={self.dependents} w={self.waittype}>"


class Scheduler:
    """CURRENT, the RUNQUEUE and the procedures that act on them."""

    def __init__(self, on_start: Callable[[Onid], None] | None = None) -> None:
        self.runqueue: deque[Process] = deque()
        self.current: Process | None = None
        self.on_start = on_start or (lambda onid: None)
        self.trace: list[tuple[str, int]] = []
        self._pids = 0
        self.counts: dict[int, int] = {}  # event -> signals not yet taken
        self.waiters: dict[int, deque[Process]] = {}  # event -> processes in event wait
        self.live: dict[int, Process] = {}  # pid -> every process (and device) not terminated

    # ---- records and the queue ---------------------------------------------------------------
    def _new(self, pc: int, mother: Process | None, kind: str) -> Process:
        self._pids += 1
        p = self.live[self._pids] = Process(self._pids, pc, mother, kind)
        return p

    def enqueue(self, p: Process) -> None:
        self.runqueue.append(p)

    def dequeue(self) -> Process | None:
        """The level-one handler: the head of the queue becomes CURRENT (None: nothing to do)."""
        if not self.runqueue:
            self.current = None
            return None
        self.current = p = self.runqueue.popleft()
        self.trace.append(("run", p.pid))
        return p

    def root(self, pc: int) -> Process:
        """The program's first process (no mother)."""
        p = self._new(pc, None, "interpreter")
        self.trace.append(("sprout", p.pid))
        self.enqueue(p)
        return p

    # ---- the seed's procedures ------------------------------------------------------------
    def sprout(self, pc: int, mother: Process) -> Process:
        """A new interpreter at ``pc``, a dependent of ``mother``, queued to run."""
        p = self._new(pc, mother, "interpreter")
        mother.dependents += 1
        self.trace.append(("sprout", p.pid))
        self.enqueue(p)
        return p

    def adopt(self, mother: Process) -> Process:
        """A device as a dependent of ``mother`` (start move acts like a sprout)."""
        p = self._new(-1, mother, "device")
        mother.dependents += 1
        self.trace.append(("device", p.pid))
        return p

    def terminate(self, p: Process) -> None:
        """End ``p``; the last dependent to go wakes a mother in dependent wait and disables
        her wait-ons."""
        if p.dependents != 0:
            raise SchedulerError("active process depends on block being exited "
                                 f"({p.dependents} dependent{'s' * (p.dependents > 1)} alive)")
        p.alive = False
        self.live.pop(p.pid, None)
        for onid in p.waitons:
            onid.listed = False
        p.waitons = []
        self.trace.append(("terminate", p.pid))
        if self.current is p:
            self.current = None
        mom = p.mother
        if mom is None:
            return
        mom.dependents -= 1
        if mom.waittype == DEPENDENT_WAIT and mom.dependents == 0:
            for onid in mom.waitons:
                self.disable(onid)
                onid.listed = False
            mom.waitons = []
            mom.waittype = RUN
            self.trace.append(("wake", mom.pid))
            self.enqueue(mom)

    def wait(self, p: Process) -> bool:
        """Dependent wait; True when ``p`` must wait (then its wait-ons are started)."""
        if p.dependents == 0:
            return False
        p.waittype = DEPENDENT_WAIT
        self.trace.append(("wait", p.pid))
        for onid in p.waitons:
            if not onid.status & ENABLE:
                onid.status &= ~KILL
                self.on_start(onid)
        if self.current is p:
            self.current = None
        return True

    def wait_enable(self, p: Process, onid: Onid) -> bool:
        """``onid`` joins ``p``'s wait-ons (at the head), once; True when it is on ``p``'s
        list now (False: another process's wait-ons hold it)."""
        if not onid.listed:
            onid.listed = True
            p.waitons.insert(0, onid)
        return onid in p.waitons

    def conclusion_mother(self, onid: Onid, started_for: Process | None) -> Process | None:
        """Whose dependent a fired monitor's conclusion is: "if an on-test causes another
        interpreter to start, the suspended interpreter must remain suspended until the new one
        dies", so the process whose wait-ons hold it, while that process is in dependent
        wait; else the process it was started for (None, or a dead one: no conclusion)."""
        holder = next((p for p in self.live.values() if onid in p.waitons), None)
        if holder is not None and holder.waittype == DEPENDENT_WAIT:
            return holder
        return started_for if started_for is not None and started_for.alive else None

    def run_enable(self, onid: Onid) -> None:
        if onid.status & ENABLE:
            return  # already going
        onid.status &= ~KILL
        self.on_start(onid)

    @staticmethod
    def disable(onid: Onid) -> None:
        onid.status = KILL

    # ---- event waits (SIGNAL/WAIT, PAUSE) ----------------------------------------------------
    def wait_event(self, p: Process, event: int, what: str = "") -> bool:
        """Take one signal of ``event``, else wait for one (True: ``p`` must wait)."""
        if self.counts.get(event, 0) > 0:
            self.counts[event] -= 1
            return False
        self.suspend(p, what)
        self.waiters.setdefault(event, deque()).append(p)
        return True

    def signal(self, event: int) -> None:
        """Wake the first process waiting on ``event``, else count the signal."""
        q = self.waiters.get(event)
        if q:
            self.resume(q.popleft())
        else:
            self.counts[event] = self.counts.get(event, 0) + 1

    def suspend(self, p: Process, what: str) -> None:
        """An event wait (PAUSE's timer, an event): ``resume`` ends it."""
        p.waittype = EVENT_WAIT
        p.waiting_for = what
        self.trace.append(("wait", p.pid))
        if self.current is p:
            self.current = None

    def resume(self, p: Process) -> None:
        p.waittype = RUN
        p.waiting_for = ""
        self.trace.append(("wake", p.pid))
        self.enqueue(p)
