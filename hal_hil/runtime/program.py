"""A program on the arm: the scheduler, the interpreter and the monitors over a MotionRuntime.

The seed's levels become an order of work (see docs/runtime.md):

* **servo level**, at every SYNC (a master ``on_sync`` callback, after the devices have
  streamed their targets): devices that finished are terminated (motors stopped, brakes
  applied, resting points), THEN points reached are noted (CSP: the host's own time of the via;
  segment mode: the THEN tag the drive reports), due monitors are checked and, when one fires,
  its immediate action (stopping a group's devices) is done at once, PAUSE timers run out.
  Nothing here waits, so it may run on the bus's receive thread in real time.
* **interpreter level**, between SYNCs on the program's thread: what the servo level noted is
  handed to the scheduler in order (THEN code and conclusions sprouted, devices terminated as
  dependents, paused processes resumed), then the run queue is run, FIFO, each process until it
  waits or terminates. Start move is the one instruction that blocks (enabling the drives); the
  servo level keeps running meanwhile.

In virtual time both levels run on one thread and a program gives the same frames every time.
"""

from __future__ import annotations

import heapq
import threading
from collections import deque
from collections.abc import Callable

from hal_hil.clock import HostTimeoutError
from hal_hil.joint_drivers import ERROR, STOPPED, MoveError
from hal_hil.motion import MotionRuntime, Move
from hal_hil.runtime.affixment import Affixments
from hal_hil.runtime.checks import check_feedback_mapped, frame_planner
from hal_hil.runtime.code import Code
from hal_hil.runtime.drive_armed import DriveArmed
from hal_hil.runtime.effectors import Effectors
from hal_hil.runtime.environment import ProgramEnvironment
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.interpreter import Interpreter
from hal_hil.runtime.monitors import Monitors, Watch
from hal_hil.runtime.prepare import joint_table
from hal_hil.runtime.running import Running
from hal_hil.runtime.scheduler import DEPENDENT_WAIT, EVENT_WAIT, Onid, Process, Scheduler
from hal_hil.trajectory import TrajectoryError


class ProgramRuntime(ProgramEnvironment):
    """Runs one :class:`Code` on a running :class:`MotionRuntime`; ``run`` returns when the
    program's root process has terminated and its devices are terminated."""

    # a joint still not finished this long after its move's planned end (not settling in its
    # position window, a drive that stopped answering) ends in ERROR and its device stops
    settle_timeout_s = 5.0

    def __init__(self, code: Code, motion: MotionRuntime,
                 out: Callable[[str], None] = print, *, drive_monitors: bool = True) -> None:
        """``drive_monitors=False``: every monitor is checked by the host at SYNC rate, none
        is put on the drives (to compare, or where a drive's monitors are someone else's)."""
        self.code = code
        self.motion = motion
        self.master = m = motion.master
        self.clock = m.clock
        self.period_s = m.cfg.sync_period_us * 1e-6
        self.out = out
        self.sched = Scheduler(on_start=self._start_monitor)
        self.monitors = Monitors(code.monitors, self.period_s, self._fired,
                                 self._monitor_failed,
                                 released=lambda w: self.posted.append(("disarm", w)))
        self.interp = Interpreter(code, self.sched, self, self.monitors.onids)
        self.posted: deque[tuple] = deque()  # servo level -> interpreter level, in order
        self.running: list[Running] = []
        self.history: list[Running] = []  # every device the program started, in order
        self.prepared: dict[int, tuple[Move, int, list[float], list[str | None]]] = {}
        self.timers: list[tuple[float, int, Process]] = []
        self._seq = 0
        self._lock = threading.Lock()  # monitors are started here and checked at servo level
        self.log: list[tuple[float, str, str]] = []  # (program time, kind, text)
        self.failures: list[str] = []  # what failed at run time (ERROR joints, lost drives)
        self.t0 = self.clock.now()
        self.joint_index = {n: i for i, n in enumerate(motion.names)}
        self._checked = 0  # the last SYNC whose feedback the monitors were checked on
        self._ending: dict[int, int] = {}  # mover pid -> its devices ended, not yet drained
        links = {n: d.link for n, d in zip(motion.names, motion.drivers, strict=True)}
        self.drive_armed = DriveArmed(code.monitors if drive_monitors else [], links,
                                      lambda t: self._note("monitor", t), code.groups)
        check_feedback_mapped(code, links, skip=frozenset(self.drive_armed.slots))
        self.frames = frame_planner(code, m.cfg.model, motion.names)
        self.effectors = Effectors(m, code)
        self.affixments = Affixments(
            self.interp.variable,
            None if self.frames is None else
            (lambda: self.frames.kin.forward(self.motion.positions())),  # type: ignore[union-attr]
            None if m.hand is None else m.hand.cfg.name)
        self.drive_armed.define()
        self.monitors.hardware = frozenset(self.drive_armed.slots)
        motion.on_trip = self._on_trip
        m.on_sync.append(self._servo_level)
        m.on_feedback.append(self._check_monitors)

    # ---- what the interpreter asks for ------------------------------------------------------
    def _group(self, name: str) -> tuple[str, ...]:
        if name in self.code.groups:
            return self.code.groups[name]
        if name in self.joint_index:
            return (name,)
        raise ProgramError(f"no group or joint {name}")

    def prepare_move(self, move: int, p: Process) -> None:
        """From where the arm is now, with the via expressions' values now (frames solved
        for joint values now: ``hal_hil.runtime.prepare``)."""
        spec = self.code.moves[move]
        group = self._group(spec.group)
        here = self.motion.positions()
        if spec.to_frames:
            assert self.frames is not None  # (made in __init__ for a program with any)
            ready = self.frames.table(spec, here, self)
        else:
            ready = joint_table(spec, group, self.joint_index, here, self)
        mask = sum(1 << self.joint_index[n] for n in group)
        try:
            prepared = self.motion.prepare_move(ready.table, mask)
        except (MoveError, TrajectoryError) as exc:
            raise ProgramError(str(exc)) from None
        self.prepared[move] = (prepared, mask, ready.times, ready.thens)

    def start_move(self, move: int, p: Process) -> None:
        if move not in self.prepared:
            raise ProgramError("START_MOVE of a move that was not prepared")
        prepared, mask, times, thens = self.prepared.pop(move)
        group = self.code.moves[move].group
        try:
            device = self.motion.start_move(prepared, mask)
        except MoveError as exc:
            raise ProgramError(str(exc)) from None
        record = self.sched.adopt(p)
        run = Running(device, record, group, times, thens, prepared)
        self.running.append(run)
        self.history.append(run)

    def stop(self, group: str) -> None:
        """The seed's STOP acts on devices: every device moving a joint of ``group`` stops,
        all of its joints (a device's joints move together, so half a device cannot go on)."""
        joints = set(self._group(group))
        for r in list(self.running):  # (the servo level may be removing one meanwhile)
            if not any(d.link.cfg.name in joints for d in r.device.drivers):
                continue
            for d in r.device.drivers:
                if d.running:
                    d.stop()
                    r.device.stopped_by = r.device.stopped_by or f"STOP {group}"

    def pause(self, p: Process, seconds: float) -> None:
        self.sched.suspend(p, f"PAUSE {seconds:g} s")
        self._seq += 1
        heapq.heappush(self.timers, (self.clock.now() + max(0.0, seconds), self._seq, p))

    def print(self, text: str) -> None:
        self._note("print", text)

    def hand(self, p: Process, action: str, hand: str, width: float | None,
             force: float | None) -> None:
        self.effectors.start(p, action, width, force)
        self.sched.suspend(p, f"{action} {hand}")


    def monitor_owner(self, onid: Onid, p: Process) -> None:
        self.monitors.owners[onid.opc] = p

    def _start_monitor(self, onid: Onid) -> None:
        with self._lock:
            self.monitors.start(onid)
        if onid.opc in self.drive_armed.slots:  # its drive checks it: set its enabled bit
            self.drive_armed.arm(onid.opc)  # (SDO, here at interpreter level, not under the lock)

    def disabled(self, monitor: int) -> None:
        """DISABLE of a monitor its drive checks: its bit is cleared now, before the next
        statement can start a move (the servo level's dismissal follows at the next SYNC)."""
        if monitor in self.drive_armed.slots:
            self.drive_armed.disarm(monitor)

    def _on_trip(self, link, code: int) -> bool:
        """An EMCY: if it is a drive's trip of a monitor of this program that is going, the
        monitor fires (its STOP, then its conclusion) instead of the device failing."""
        k = self.drive_armed.owner(link, code)
        if k is None:
            return False
        with self._lock:
            return self.monitors.trip(k)

    def _note(self, kind: str, text: str, at: float | None = None) -> None:
        """Logged and said with the program time it happened at (default: now)."""
        t = self.now() if at is None else at - self.t0
        self.log.append((t, kind, text))
        self.out(text if kind == "print" else f"[{t:7.3f} s] {text}")

    # ---- servo level (each SYNC; never waits) -----------------------------------------------
    def _servo_level(self, k: int) -> None:
        for r in list(self.running):
            if k == r.device.start_sync:
                r.started_at = self.clock.now()
                self.posted.append(("started", r))
            if r.host_timed:  # (segment mode: on feedback)
                self._then_points(r, k)
            self._overdue(r)
            dev = r.device
            if not r.terminating and dev.finished:
                r.terminating = True
                self.motion.begin_termination(dev)
                self.posted.append(("ended", r))
            if r.terminating and self.motion.advance_termination(dev):
                self.motion.end_termination(dev)
                self.running.remove(r)
                self._ends_wait(r.record)
                self.posted.append(("device", r))
        if self._checked < k - 1:  # SYNC k - 1's feedback never completed (a silent drive)
            self._check_monitors(k - 1)
        self.posted.extend(self.effectors.servo_level())
        now = self.clock.now()
        while self.timers and self.timers[0][0] <= now + 1e-9:
            self.posted.append(("resume", heapq.heappop(self.timers)[2]))

    def _ends_wait(self, record: Process) -> None:
        """A device terminated at servo level: if it is the last dependent its mover waits on,
        the mover's wait-ons are disabled now, before any further check (the seed's TERMINATE
        does this at servo level; the scheduler hears of the termination only at interpreter
        level, which another process's START_MOVE may hold up for many SYNCs, and a wait-on
        firing meanwhile would give a mover that is about to wake a new dependent)."""
        mom = record.mother
        if mom is None or mom.waittype != DEPENDENT_WAIT:
            return
        ending = self._ending[mom.pid] = self._ending.get(mom.pid, 0) + 1
        if mom.dependents - ending == 0:
            with self._lock:
                for onid in mom.waitons:
                    Scheduler.disable(onid)

    def _check_monitors(self, k: int) -> None:
        """As soon as every drive has reported for SYNC k (else at SYNC k + 1): the THEN tags
        the drives report in segment mode are noted (within a frame or so of the report), and
        a monitor that fires stops its group before the next SYNC goes out."""
        self._checked = k
        for r in list(self.running):
            if not r.host_timed:  # the drives report the THEN points
                self._then_points(r, k)
        with self._lock:
            self.monitors.check(self.now(), self)

    def _then_points(self, r: Running, k: int) -> None:
        if r.terminating:
            return
        if r.host_timed:  # the host's own time of each via
            t = (k - r.device.start_sync) * self.period_s
            reached = [i for i, tv in enumerate(r.via_times) if t >= tv - 1e-9]
        else:  # the THEN tag the drives report for this move (tags are via numbers, 1-based)
            tag = max(d.then_tag for d in r.device.drivers)
            reached = list(range(min(tag, len(r.via_times))))
        for i in reached:
            if i not in r.fired:
                r.fired.add(i)
                if r.thens[i] is not None:
                    self.posted.append(("then", r, i))

    def _overdue(self, r: Running) -> None:
        if r.terminating or r.started_at is None or r.device.finished:
            return
        late = self.clock.now() - r.started_at - r.via_times[-1]
        if late <= self.settle_timeout_s:
            return
        r.device.stopped_by = r.device.stopped_by or "a joint did not finish"
        for d in r.device.drivers:
            if d.running:
                r.device.failures[d.link.cfg.name] = (
                    f"not finished {self.settle_timeout_s:g} s after the move's end: "
                    f"{d.progress()}")
                d.stop()  # quick stop
                d.status = (d.status & ~STOPPED) | ERROR

    def _monitor_failed(self, w: Watch, why: str) -> None:
        """A condition that cannot be evaluated is the program's error: every device stops
        at once (the monitor guarded them), and the program ends with the place named."""
        line, col = w.spec.pos
        for r in list(self.running):
            for d in r.device.drivers:
                if d.running:
                    d.stop()
            r.device.stopped_by = r.device.stopped_by or f"monitor {w.spec.name} failed"
        self.posted.append(("error", f"{self.code.source}:{line}:{col}: monitor "
                                     f"{w.spec.name}: {why}"))

    def _fired(self, w: Watch) -> None:
        if w.spec.stop is not None:
            self.stop(w.spec.stop)
        self.posted.append(("fired", w))

    # ---- interpreter level ----------------------------------------------------------------
    def _drain(self) -> None:
        while self.posted:
            item = self.posted.popleft()
            kind = item[0]
            if kind == "then":
                r, i = item[1], item[2]
                r.then_at[i] = self.clock.now()
                self._note("then", f"THEN of via {i + 1} of MOVE {r.group}")
                self.sched.sprout(self.code.labels[r.thens[i]], r.record.mother)
            elif kind == "fired":
                w = item[1]
                self._note("monitor", f"monitor {w.spec.name} fired"
                           + (f": STOP {w.spec.stop}" if w.spec.stop else ""))
                mother = self.sched.conclusion_mother(w.onid, w.owner)
                if w.spec.conclusion is not None and mother is not None:
                    self.sched.sprout(self.code.labels[w.spec.conclusion], mother)
            elif kind == "started":
                r = item[1]
                self._note("move", f"MOVE {r.group} started on SYNC {r.device.start_sync}: "
                           f"{r.status_line()}", at=r.started_at)
            elif kind == "ended":
                r = item[1]
                self._note("move", f"MOVE {r.group} ended: {r.status_line()}"
                           + (f" ({r.device.stopped_by})" if r.device.stopped_by else ""))
            elif kind == "device":  # terminated: its final status is what the run reports
                self._account(item[1])
                mom = item[1].record.mother
                if mom is not None and mom.pid in self._ending:
                    self._ending[mom.pid] -= 1
                self.sched.terminate(item[1].record)
            elif kind == "disarm":  # a monitor its drive checked is done: clear its bit
                self.drive_armed.disarm(item[1].onid.opc)
            elif kind == "error":
                raise ProgramError(item[1])
            elif kind == "resume":
                self.sched.resume(item[1])

    def _account(self, r: Running) -> None:
        """A device's failures, from its final status (an EMCY may come after its joints
        reported TERMINATED and before the brakes closed: that is still this move's ERROR)."""
        status = r.device.final or r.device.status()
        bad = [n for n, b in status.items() if b & ERROR]
        if bad:
            self.failures.append(f"MOVE {r.group}: {', '.join(bad)} ended in ERROR"
                                 + (f" ({r.device.stopped_by})" if r.device.stopped_by else ""))
        self.failures.extend(f"{n}: {why}" for n, why in r.device.failures.items())

    def run(self, timeout_s: float = 600.0) -> None:
        """Until the program has ended; a ProgramError names the place that failed."""
        root = self.sched.root(self.code.entry)
        deadline = self.clock.now() + timeout_s
        try:
            self._run(root, deadline, timeout_s)
        finally:  # the servo level goes with the program, and its monitors on the drives
            self.master.on_sync.remove(self._servo_level)
            self.master.on_feedback.remove(self._check_monitors)
            if self.motion.on_trip == self._on_trip:
                self.motion.on_trip = None
            self.drive_armed.disarm_all()
        m = self.monitors
        for opc, spec in enumerate(self.code.monitors):  # what each monitor did, said once
            if not m.fired[opc]:
                how = ("checked by its drive" if opc in m.hardware else
                       f"{m.checked[opc]} check{'s' * (m.checked[opc] != 1)}")
                self._note("monitor", f"monitor {spec.name} never fired ({how})")

    def _run(self, root: Process, deadline: float, timeout_s: float) -> None:
        while True:
            self._drain()
            while (p := self.sched.dequeue()) is not None:
                self.interp.run(p)
                self._drain()
            if not root.alive and not self.running and not self.posted:
                return
            self._service()
            self._check_stuck()
            try:
                self.clock.wait_until(lambda: bool(self.posted) or self.motion.rebooted(),
                                      max(0.0, deadline - self.clock.now()), "the program")
            except HostTimeoutError:
                raise ProgramError(f"{self.code.source}: still running after {timeout_s:g} s: "
                                   f"{self._waiting()}") from None

    def _service(self) -> None:
        """Drives that booted again are re-configured here, on the program's thread."""
        for lk in self.motion.service_reboots([r.device for r in self.running]):
            self._note("drive", f"node {lk.cfg.node_id} ({lk.cfg.name}) booted again: "
                       "re-configured")
            # its monitor table is empty again: the program's definitions go back, and the
            # ones going are enabled again
            self.drive_armed.redefine(lk, set(self.monitors.scheduled))

    def _waiting(self) -> str:
        out = []
        for p in self.sched.live.values():
            if p.kind == "interpreter":
                what = p.waiting_for if p.waittype == EVENT_WAIT else \
                    f"{p.dependents} dependent(s)"
                out.append(f"process {p.pid} at {self.code.where(p.pc - 1)} waits for {what}")
        return "; ".join(out) or "nothing runs"

    def _check_stuck(self) -> None:
        """Every live process waits on an event no one can signal any more."""
        if self.posted or self.running or self.timers or self.monitors.active() \
                or self.effectors.waits:
            return
        raise ProgramError(f"{self.code.source}: deadlock: {self._waiting()}")
