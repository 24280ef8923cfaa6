# ruff: noqa: N802 - the reference model keeps the seed's SAIL procedure names
"""The interpreter scheduler against the seed's SAIL procedures (PRIVRN.DOC, "THE INTERPRETER
SCHEDULER", "IMPLEMENTATION OF ON-MONITORS"), pure logic, no arm.

Cases: SPROUT and WAIT with several children (FIFO, the last child's TERMINATE wakes the
mother, queued at the tail); TERMINATE with live dependents (SchedulerError, and a ProgramError
naming the TERMINATE's place); wait-type monitors (WAIT_ENABLE once, started by WAIT unless
already enabled, disabled at the wake); RUN_ENABLE, DISABLE and the kill bit at the next check;
the level-triggered firing rule; a conclusion that keeps the mover asleep after the device has
ended; the last joint's device waking the mover; no preemption; event waits. Then a property
test: random programs through the real Scheduler + Interpreter + Monitors against a reference
model written here straight from the seed (records, a linked-list queue with a HEAD sentinel,
the monitors' two entries, its own loop): moves, guarded moves, WAIT_ENABLE / RUN_ENABLE /
DISABLE, and monitors whose conditions come true at drawn turns, so they fire while their
process waits (or runs), stop devices and sprout conclusions. Where hal-hil reads the seed
otherwise than its text, the reference has a switch, and a test pins the difference.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hal_hil.runtime.code import Builder, Code, MonitorSpec, MoveSpec, ViaSpec
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.interpreter import Interpreter
from hal_hil.runtime.monitors import Monitors, Watch
from hal_hil.runtime.scheduler import (
    DEPENDENT_WAIT,
    ENABLE,
    EVENT_WAIT,
    KILL,
    RUN,
    Onid,
    Process,
    Scheduler,
    SchedulerError,
)


def num(x: float) -> tuple:
    return ("num", x)


def var(name: str) -> tuple:
    return ("var", name)


# ---- a fake Machine: everything the interpreter asks of the world, recorded ------------------
class FakeMachine:
    """Devices are scheduler records the test terminates itself ("the last joint finished");
    PAUSE suspends and is resumed by the test; joint values come from ``joints``."""

    def __init__(self, sched: Scheduler) -> None:
        self.sched = sched
        self.interp: Interpreter | None = None
        self.devices: list[Process] = []
        self.prepared: list[int] = []
        self.printed: list[str] = []
        self.stops: list[str] = []
        self.paused: list[tuple[Process, float]] = []
        self.owners: dict[int, Process] = {}
        self.monitors: Monitors | None = None
        self.joints: dict[tuple[str, str], float] = {}
        self.t = 0.0

    def prepare_move(self, move: int, p: Process) -> None:
        self.prepared.append(move)

    def start_move(self, move: int, p: Process) -> None:
        self.devices.append(self.sched.adopt(p))

    def stop(self, group: str) -> None:
        self.stops.append(group)

    def pause(self, p: Process, seconds: float) -> None:
        self.sched.suspend(p, f"PAUSE {seconds:g} s")
        self.paused.append((p, seconds))

    def print(self, text: str) -> None:
        self.printed.append(text)

    def disabled(self, monitor: int) -> None:
        pass

    def monitor_owner(self, onid: Onid, p: Process) -> None:
        self.owners[onid.opc] = p
        if self.monitors is not None:  # as ProgramRuntime: conclusions are p's dependents
            self.monitors.owners[onid.opc] = p

    def variable(self, name: str) -> float:
        assert self.interp is not None
        return self.interp.variable(name)

    def joint(self, quantity: str, name: str) -> float:
        return self.joints[(quantity, name)]

    def now(self) -> float:
        return self.t


@dataclass
class Rig:
    code: Code
    sched: Scheduler
    machine: FakeMachine
    interp: Interpreter
    monitors: Monitors
    fired: list[Watch] = field(default_factory=list)

    def start(self, label: str | None = None) -> Process:
        return self.sched.root(self.code.labels[label] if label else self.code.entry)

    def run_queue(self) -> None:
        """The level-one handler: run the queue's head until it waits or terminates, FIFO,
        until nothing is left to run."""
        while (p := self.sched.dequeue()) is not None:
            self.interp.run(p)


def rig(b: Builder) -> Rig:
    code = b.build()
    fired: list[Watch] = []
    sched = Scheduler()
    monitors = Monitors(code.monitors, 0.01, fired.append)
    sched.on_start = monitors.start
    machine = FakeMachine(sched)
    interp = Interpreter(code, sched, machine, monitors.onids)
    machine.interp = interp
    machine.monitors = monitors
    return Rig(code, sched, machine, interp, monitors, fired)


def a_move(b: Builder) -> int:
    return b.move(MoveSpec("g", (ViaSpec((num(1.0),)),), num(1.0)))


# ---- SPROUT, WAIT, TERMINATE -----------------------------------------------------------------
def test_sprout_and_wait_with_three_children_fifo_last_child_wakes_the_mother():
    b = Builder("t.al")
    b.emit("PRINT", (("str", "mother"),))
    for c in "abc":
        b.emit("SPROUT", c)
    b.emit("WAIT")
    b.emit("PRINT", (("str", "mother again"),))
    b.emit("TERMINATE")
    for c in "abc":
        b.label(c)
        b.emit("PRINT", (("str", c),))
        b.emit("TERMINATE")
    r = rig(b)
    mother = r.start()
    r.run_queue()
    assert r.machine.printed == ["mother", "a", "b", "c", "mother again"]
    assert r.sched.trace == [
        ("sprout", 1), ("run", 1), ("sprout", 2), ("sprout", 3), ("sprout", 4), ("wait", 1),
        ("run", 2), ("terminate", 2), ("run", 3), ("terminate", 3), ("run", 4),
        ("terminate", 4), ("wake", 1), ("run", 1), ("terminate", 1)]
    assert not mother.alive and mother.dependents == 0 and r.sched.live == {}


def test_counting_dependents_and_the_wait_type_on_the_records():
    s = Scheduler()
    m = s.root(0)
    assert s.dequeue() is m and s.current is m
    kids = [s.sprout(10 + i, m) for i in range(3)]
    assert m.dependents == 3 and [k.mother for k in kids] == [m, m, m]
    assert [k.pc for k in kids] == [10, 11, 12] and all(k.waittype == RUN for k in kids)
    assert list(s.runqueue) == kids
    assert s.wait(m) is True and m.waittype == DEPENDENT_WAIT and s.current is None
    for i, k in enumerate(kids):
        assert s.dequeue() is k
        s.terminate(k)
        assert m.dependents == 2 - i
        assert m.waittype == (RUN if i == 2 else DEPENDENT_WAIT)
        assert list(s.runqueue) == kids[i + 1:] + ([m] if i == 2 else [])
    assert s.dequeue() is m and s.dequeue() is None and s.current is None


def test_a_woken_mother_is_queued_at_the_tail_behind_what_was_already_queued():
    s = Scheduler()
    m, n = s.root(0), s.root(0)
    assert s.dequeue() is m
    a = s.sprout(1, m)
    assert s.wait(m)
    assert s.dequeue() is n
    c = s.sprout(2, n)
    assert s.wait(n)
    assert s.dequeue() is a
    s.terminate(a)  # m wakes, behind c which was queued before
    assert list(s.runqueue) == [c, m]
    assert s.dequeue() is c
    s.terminate(c)
    assert list(s.runqueue) == [m, n]
    assert s.trace == [("sprout", 1), ("sprout", 2), ("run", 1), ("sprout", 3), ("wait", 1),
                       ("run", 2), ("sprout", 4), ("wait", 2), ("run", 3), ("terminate", 3),
                       ("wake", 1), ("run", 4), ("terminate", 4), ("wake", 2)]


def test_wait_with_no_dependents_does_not_wait():
    s = Scheduler()
    m = s.root(0)
    s.dequeue()
    assert s.wait(m) is False and m.waittype == RUN and s.current is m
    assert s.trace == [("sprout", 1), ("run", 1)]


def test_terminate_with_live_dependents_is_the_seeds_error_and_changes_nothing():
    s = Scheduler()
    m = s.root(0)
    s.dequeue()
    s.sprout(5, m)
    s.adopt(m)
    trace = list(s.trace)
    with pytest.raises(SchedulerError, match="^active process depends on block being exited "
                       r"\(2 dependents alive\)$"):
        s.terminate(m)
    assert m.alive and m.dependents == 2 and s.live[m.pid] is m and s.current is m
    assert s.trace == trace


def test_terminate_with_a_live_dependent_names_the_terminate_instruction():
    b = Builder("prog.al")
    b.emit("SPROUT", "child", pos=(3, 5))
    b.emit("TERMINATE", pos=(4, 7))
    b.label("child")
    b.emit("TERMINATE", pos=(9, 1))
    r = rig(b)
    r.start()
    with pytest.raises(ProgramError) as err:
        r.run_queue()
    assert str(err.value) == ("prog.al:4:7: active process depends on block being exited "
                              "(1 dependent alive)")


def test_terminate_while_a_device_runs_names_the_place():
    b = Builder("prog.al")
    m = a_move(b)
    b.emit("PREPARE_MOVE", m, pos=(2, 1))
    b.emit("START_MOVE", m, pos=(2, 1))
    b.emit("TERMINATE", pos=(3, 2))
    r = rig(b)
    r.start()
    with pytest.raises(ProgramError, match=r"^prog\.al:3:2: active process depends on block "
                       r"being exited \(1 dependent alive\)$"):
        r.run_queue()


# ---- devices: the last joint wakes the interpreter ---------------------------------------------
def test_the_last_device_to_finish_wakes_the_waiting_mover():
    b = Builder("t.al")
    m1, m2 = a_move(b), a_move(b)
    for m in (m1, m2):
        b.emit("PREPARE_MOVE", m)
        b.emit("START_MOVE", m)
    b.emit("WAIT")
    b.emit("PRINT", (("str", "moved"),))
    b.emit("TERMINATE")
    r = rig(b)
    mover = r.start()
    r.run_queue()
    d1, d2 = r.machine.devices
    assert (d1.kind, d2.kind, d1.mother, d2.mother) == ("device", "device", mover, mover)
    assert mover.dependents == 2 and mover.waittype == DEPENDENT_WAIT
    assert d1 not in r.sched.runqueue and d2 not in r.sched.runqueue  # devices never queue
    r.sched.terminate(d2)  # servo level: the second move's last joint finished
    r.run_queue()
    assert r.machine.printed == [] and mover.waittype == DEPENDENT_WAIT
    r.sched.terminate(d1)
    assert list(r.sched.runqueue) == [mover]
    r.run_queue()
    assert r.machine.printed == ["moved"]
    assert r.machine.prepared == [m1, m2]
    assert r.sched.trace == [("sprout", 1), ("run", 1), ("device", 2), ("device", 3),
                             ("wait", 1), ("terminate", 3), ("terminate", 2), ("wake", 1),
                             ("run", 1), ("terminate", 1)]


# ---- wait-type monitors ------------------------------------------------------------------------
def monitor_rig(n: int = 2) -> tuple[Rig, list[int]]:
    """n monitors on ``hit > 0``; the tests drive the scheduler and the checks themselves."""
    b = Builder("t.al")
    b.variable("hit", 0.0)
    ks = [b.monitor(MonitorSpec(f"mon{i}", ("bin", ">", var("hit"), num(0)))) for i in range(n)]
    b.emit("TERMINATE")
    return rig(b), ks


def test_wait_enable_lists_a_monitor_once_at_the_head():
    r, _ = monitor_rig(2)
    s = r.sched
    k0, k1 = r.monitors.onids
    p = s.root(0)
    s.dequeue()
    s.wait_enable(p, k0)
    s.wait_enable(p, k0)
    assert p.waitons == [k0]
    s.wait_enable(p, k1)
    s.wait_enable(p, k0)
    assert p.waitons == [k1, k0]  # the seed chains the newest first
    assert k0.status == 0 and k1.status == 0  # WAIT_ENABLE only lists: nothing starts yet
    q = s.sprout(0, p)
    s.wait_enable(q, k0)  # one copy of a monitor: on one list only
    assert q.waitons == []


def test_wait_starts_the_wait_ons_and_the_wake_disables_them():
    r, _ = monitor_rig(2)
    s = r.sched
    k0, k1 = r.monitors.onids
    started: list[int] = []
    s.on_start = lambda onid: (started.append(onid.opc), r.monitors.start(onid))
    p = s.root(0)
    s.dequeue()
    s.wait_enable(p, k0)
    s.wait_enable(p, k1)
    child = s.sprout(7, p)
    assert s.wait(p)
    assert started == [1, 0]  # in list order, newest first
    assert k0.status == ENABLE and k1.status == ENABLE
    assert sorted(r.monitors.scheduled) == [0, 1]
    s.dequeue()
    s.terminate(child)  # the last dependent: the mother wakes, her wait-ons are disabled
    assert k0.status == KILL and k1.status == KILL
    assert p.waitons == [] and not k0.listed and not k1.listed
    assert p.waittype == RUN and list(s.runqueue) == [p]
    # at the next check the kill bit is seen: cleared, dismissed, never checked again
    r.monitors.check(0.01, r.machine)
    assert k0.status == 0 and k1.status == 0 and not r.monitors.active()
    assert r.monitors.checks == 0
    # listed no more: the same process may list it again for its next wait
    s.dequeue()
    s.wait_enable(p, k0)
    assert p.waitons == [k0]


def test_a_wait_on_already_enabled_is_not_started_again_by_wait():
    r, _ = monitor_rig(2)
    s = r.sched
    k0, k1 = r.monitors.onids
    started: list[int] = []
    s.on_start = lambda onid: (started.append(onid.opc), r.monitors.start(onid))
    p = s.root(0)
    s.dequeue()
    s.run_enable(k0)
    assert started == [0] and k0.status == ENABLE
    watch = r.monitors.scheduled[0]
    s.wait_enable(p, k0)
    s.wait_enable(p, k1)
    s.sprout(3, p)
    s.wait(p)
    assert started == [0, 1]  # k0 was going already
    assert r.monitors.scheduled[0] is watch


def test_wait_ons_through_the_interpreter_twice_listed_once_started():
    b = Builder("t.al")
    b.variable("hit", 0.0)
    k = b.monitor(MonitorSpec("guard", ("bin", ">", var("hit"), num(0))))
    m = a_move(b)
    b.emit("WAIT_ENABLE", k)
    b.emit("WAIT_ENABLE", k)
    b.emit("PREPARE_MOVE", m)
    b.emit("START_MOVE", m)
    b.emit("WAIT")
    b.emit("TERMINATE")
    r = rig(b)
    onid = r.monitors.onids[k]
    p = r.start()
    r.run_queue()
    assert p.waitons == [onid] and onid.status == ENABLE and r.machine.owners[k] is p
    assert r.monitors.active()
    r.sched.terminate(r.machine.devices[0])
    assert onid.status == KILL and p.waitons == []
    r.run_queue()
    assert not p.alive


# ---- RUN_ENABLE, DISABLE, the kill bit, the firing rule -----------------------------------------
def test_run_enable_of_an_enabled_monitor_does_nothing_and_disable_sets_kill():
    r, _ = monitor_rig(1)
    s = r.sched
    (k,) = r.monitors.onids
    started: list[int] = []
    s.on_start = lambda onid: (started.append(onid.opc), r.monitors.start(onid))
    s.run_enable(k)
    s.run_enable(k)
    assert started == [0] and k.status == ENABLE
    s.disable(k)
    assert k.status == KILL  # STATUS <- KILL: the enable bit goes with it
    r.monitors.check(0.0, r.machine)
    assert k.status == 0 and not r.monitors.active() and r.monitors.checks == 0
    r.machine.interp.variables["hit"] = 1.0
    r.monitors.check(0.01, r.machine)
    assert r.fired == [] and r.monitors.checks == 0
    s.run_enable(k)  # enabled anew after the kill was seen
    assert started == [0, 0] and k.status == ENABLE


def test_disable_then_run_enable_before_the_check_restarts_it():
    r, _ = monitor_rig(1)
    s = r.sched
    (k,) = r.monitors.onids
    s.on_start = r.monitors.start
    s.run_enable(k)
    s.disable(k)
    s.run_enable(k)  # enable bit is clear after DISABLE: the kill is cleared, started again
    assert k.status == ENABLE
    r.monitors.check(0.0, r.machine)
    assert r.monitors.checks == 1 and r.monitors.active()


def test_a_condition_true_at_the_first_check_fires_and_the_monitor_is_dismissed():
    r, _ = monitor_rig(1)
    s = r.sched
    (k,) = r.monitors.onids
    s.on_start = r.monitors.start
    r.machine.interp.variables["hit"] = 1.0  # already true when it is enabled
    s.run_enable(k)
    assert r.fired == []  # nothing at enable: the first check is at the next SYNC
    r.monitors.check(0.01, r.machine)
    assert [w.onid for w in r.fired] == [k] and r.fired[0].spec.name == "mon0"
    assert k.status & ENABLE == 0 and not r.monitors.active()
    r.monitors.check(0.02, r.machine)
    assert len(r.fired) == 1  # dismissed: not rescheduled
    s.run_enable(k)  # the enable bit is clear: it can be enabled again
    assert k.status == ENABLE
    r.monitors.check(0.03, r.machine)
    assert len(r.fired) == 2


def test_a_false_condition_is_rechecked_each_period_or_every_s():
    b = Builder("t.al")
    b.variable("hit", 0.0)
    b.monitor(MonitorSpec("fast", ("bin", ">", var("hit"), num(0))))
    b.monitor(MonitorSpec("slow", ("bin", ">", var("hit"), num(0)), every_s=0.03))
    b.emit("TERMINATE")
    r = rig(b)
    fast, slow = r.monitors.onids
    r.sched.run_enable(fast)
    r.sched.run_enable(slow)
    counts = []
    for i in range(7):
        r.monitors.check(i * 0.01, r.machine)
        counts.append(r.monitors.checks)
    # fast: every check; slow: at 0, 0.03, 0.06
    assert counts == [2, 3, 4, 6, 7, 8, 10]
    r.machine.interp.variables["hit"] = 1.0
    r.monitors.check(0.07, r.machine)
    assert [w.spec.name for w in r.fired] == ["fast"]
    r.monitors.check(0.09, r.machine)
    assert [w.spec.name for w in r.fired] == ["fast", "slow"]


def test_a_conclusion_keeps_the_mover_asleep_after_its_device_has_ended():
    """The seed's "interpreter code for motions": the monitor fires during the move, its
    conclusion is instantiated as a dependent of the mover; the device ends first; the mover
    must not wake until the conclusion has terminated too."""
    b = Builder("t.al")
    b.variable("hit", 0.0)
    k = b.monitor(MonitorSpec("touch", ("bin", ">", var("hit"), num(0)), stop="g",
                              conclusion="concl"))
    m = a_move(b)
    b.emit("WAIT_ENABLE", k)
    b.emit("PREPARE_MOVE", m)
    b.emit("START_MOVE", m)
    b.emit("WAIT")
    b.emit("PRINT", (("str", "mover woke"),))
    b.emit("TERMINATE")
    b.label("concl")
    b.emit("PRINT", (("str", "conclusion"),))
    b.emit("PAUSE", num(0.5))
    b.emit("PRINT", (("str", "conclusion done"),))
    b.emit("WAIT")
    b.emit("TERMINATE")
    r = rig(b)
    mover = r.start()
    r.run_queue()
    onid = r.monitors.onids[k]
    assert onid.status == ENABLE and mover.waittype == DEPENDENT_WAIT
    r.monitors.check(0.01, r.machine)
    assert r.fired == []
    r.machine.interp.variables["hit"] = 1.0
    r.monitors.check(0.02, r.machine)  # fires: the immediate action is the caller's
    (w,) = r.fired
    assert w.owner is mover and w.spec.stop == "g"
    concl = r.sched.sprout(r.code.labels["concl"], w.owner)  # as ProgramRuntime does
    (device,) = r.machine.devices
    r.sched.terminate(device)  # the stopped device ends before the conclusion has run
    assert mover.dependents == 1 and mover.waittype == DEPENDENT_WAIT
    assert list(r.sched.runqueue) == [concl]
    r.run_queue()  # the conclusion runs into its PAUSE
    assert r.machine.printed == ["conclusion"] and mover.waittype == DEPENDENT_WAIT
    assert concl.waittype == EVENT_WAIT and list(r.sched.runqueue) == []
    r.sched.resume(concl)
    r.run_queue()
    assert r.machine.printed == ["conclusion", "conclusion done", "mover woke"]
    assert onid.status == KILL and mover.waitons == []
    assert r.sched.trace == [
        ("sprout", 1), ("run", 1), ("device", 2), ("wait", 1), ("sprout", 3),
        ("terminate", 2), ("run", 3), ("wait", 3), ("wake", 3), ("run", 3), ("terminate", 3),
        ("wake", 1), ("run", 1), ("terminate", 1)]


# ---- no preemption ---------------------------------------------------------------------------
def test_no_preemption_a_process_runs_until_it_waits_even_with_others_queued():
    b = Builder("t.al")
    b.variable("i", 0.0)
    b.emit("SPROUT", "other")
    b.emit("SPROUT", "other")
    b.label("loop")  # 50 turns round a loop, with two processes queued all the while
    b.emit("ASSIGN", "i", ("bin", "+", var("i"), num(1)))
    b.emit("JUMP_IF_NOT", ("bin", ">=", var("i"), num(50)), "loop")
    b.emit("PRINT", (("str", "first"), var("i")))
    b.emit("WAIT")
    b.emit("PRINT", (("str", "last"),))
    b.emit("TERMINATE")
    b.label("other")
    b.emit("PRINT", (("str", "other"), var("i")))
    b.emit("TERMINATE")
    r = rig(b)
    r.start()
    r.run_queue()
    assert r.machine.printed == ["first 50", "other 50", "other 50", "last"]
    assert r.sched.trace == [("sprout", 1), ("run", 1), ("sprout", 2), ("sprout", 3),
                             ("wait", 1), ("run", 2), ("terminate", 2), ("run", 3),
                             ("terminate", 3), ("wake", 1), ("run", 1), ("terminate", 1)]
    assert r.interp.executed == (2 + 100 + 2) + 2 * 2 + 2


# ---- event waits -------------------------------------------------------------------------------
def test_signal_before_wait_counts():
    s = Scheduler()
    p = s.root(0)
    s.dequeue()
    s.signal(0)
    s.signal(0)
    assert s.counts == {0: 2}
    assert s.wait_event(p, 0) is False and s.wait_event(p, 0) is False
    assert s.counts == {0: 0} and p.waittype == RUN
    assert s.wait_event(p, 0) is True and p.waittype == EVENT_WAIT
    assert s.trace[-1] == ("wait", p.pid)


def test_wait_before_signal_suspends_and_signals_wake_fifo():
    b = Builder("t.al")
    e = b.event("go")
    for name in ("w1", "w2", "w3"):
        b.emit("SPROUT", name)
    b.emit("SIGNAL", e)  # nobody waits yet: counted
    b.emit("WAIT")
    b.emit("TERMINATE")
    for name in ("w1", "w2", "w3"):
        b.label(name)
        b.emit("WAIT_EVENT", e)
        b.emit("PRINT", (("str", name),))
        b.emit("TERMINATE")
    r = rig(b)
    r.start()
    r.run_queue()
    # w1 took the counted signal; w2 and w3 wait in that order
    assert r.machine.printed == ["w1"] and r.sched.counts == {e: 0}
    assert [p.pid for p in r.sched.waiters[e]] == [3, 4]
    assert r.sched.live[3].waiting_for == "event go"
    r.sched.signal(e)
    r.sched.signal(e)
    r.sched.signal(e)  # the third is counted
    r.run_queue()
    assert r.machine.printed == ["w1", "w2", "w3"] and r.sched.counts == {e: 1}
    assert r.sched.trace == [
        ("sprout", 1), ("run", 1), ("sprout", 2), ("sprout", 3), ("sprout", 4), ("wait", 1),
        ("run", 2), ("terminate", 2), ("run", 3), ("wait", 3), ("run", 4), ("wait", 4),
        ("wake", 3), ("wake", 4), ("run", 3), ("terminate", 3), ("run", 4), ("terminate", 4),
        ("wake", 1), ("run", 1), ("terminate", 1)]


def test_pause_suspends_and_resume_queues_at_the_tail():
    b = Builder("t.al")
    b.emit("SPROUT", "p")
    b.emit("PAUSE", ("bin", "*", num(2), num(0.25)))
    b.emit("WAIT")
    b.emit("TERMINATE")
    b.label("p")
    b.emit("TERMINATE")
    r = rig(b)
    root = r.start()
    r.run_queue()
    assert [(p.pid, s) for p, s in r.machine.paused] == [(1, 0.5)]
    # the child ended while root paused: an event wait is not woken by dependents
    assert root.waittype == EVENT_WAIT and root.dependents == 0 and root.alive
    assert list(r.sched.runqueue) == []
    r.sched.resume(root)
    r.run_queue()
    assert not root.alive
    assert r.sched.trace == [("sprout", 1), ("run", 1), ("sprout", 2), ("wait", 1), ("run", 2),
                             ("terminate", 2), ("wake", 1), ("run", 1), ("terminate", 1)]


# ---- property: random programs against a reference model written from the seed ----------------
VARS = ("x", "y")
N_EVENTS = 2
N_MONITORS = 3
TURNS = 5000  # far more than any generated program needs
FIRE_TURNS = 40  # a monitor's condition can be true (at drawn turns) only before this turn
EVERY = (None, None, 2.0)  # monitor 2 checks itself every other turn, the others every turn
STOPS = ("g", None, None)  # monitor 0's immediate action: STOP g (its devices end next turn)

KINDS = ("end", "assign", "print", "signal", "wait_event", "wait", "move", "pause", "stop",
         "wait_enable", "monitor", "sprout", "if", "guarded")
MAX_DEPTH = 3


def decode(codes: list[int]) -> list:
    """A program tree from a list of integers (a stream hypothesis draws and shrinks fast):
    each integer is a statement kind (code % 14) and its argument (code // 14); "end" closes
    the innermost block; "sprout" and "if" open blocks (as "wait" beyond MAX_DEPTH); "guarded"
    is a move with an ON clause as the seed codes it: WAIT_ENABLE, the move, WAIT."""
    stream = iter(codes)

    def block(depth: int) -> list:
        out: list = []
        for c in stream:
            kind, arg = KINDS[c % len(KINDS)], c // len(KINDS)
            if kind == "end":
                if depth:
                    return out
            elif kind == "assign":
                out.append(("assign", VARS[arg % 2], arg // 2 % 7 - 3))
            elif kind == "print":
                out.append(("print", VARS[arg % 2]))
            elif kind in ("signal", "wait_event"):
                out.append((kind, arg % N_EVENTS))
            elif kind == "move":
                out.append(("move", 1 + arg % 5))  # a device that lives this many turns
            elif kind == "pause":
                out.append(("pause", 1 + arg % 4))  # turns
            elif kind == "wait_enable":
                out.append(("wait_enable", arg % N_MONITORS))
            elif kind == "guarded":
                out += [("wait_enable", arg % N_MONITORS), ("move", 1 + arg // 3 % 5), ("wait",)]
            elif kind == "monitor":
                out.append((("run_enable", "disable")[arg % 2], arg // 2 % N_MONITORS))
            elif kind in ("sprout", "if") and depth < MAX_DEPTH:
                if kind == "sprout":
                    out.append(("sprout", block(depth + 1)))
                else:
                    out.append(("if", VARS[arg % 2], arg // 2 % 5 - 2, block(depth + 1),
                                block(depth + 1)))
            else:
                out.append((kind,) if kind in ("wait", "stop") else ("wait",))
        return out

    return block(0)


def pulses(masks: list[int]) -> frozenset:
    """(turn, k) at which monitor k's condition is true: at turn t, when both of bits 2k and
    2k + 1 of masks[t] are set (one turn in four, at random)."""
    return frozenset((t, k) for t, m in enumerate(masks) for k in range(N_MONITORS)
                     if m >> 2 * k & 3 == 3)


STREAM = st.integers(0, len(KINDS) * 60 - 1)
# (root's statements, each monitor's conclusion (None: it has none), the turns at which each
# monitor's condition is true, whether each body ends by disabling the monitors it RUN_ENABLEd
# as the compiler does at the end of a block)
PROGRAMS = st.tuples(
    st.lists(STREAM, min_size=16, max_size=80).map(decode),
    st.tuples(*[st.none() | st.lists(STREAM, max_size=24).map(decode)] * N_MONITORS),
    st.lists(st.integers(0, 4 ** N_MONITORS - 1), min_size=FIRE_TURNS,
             max_size=FIRE_TURNS).map(pulses),
    st.booleans())


def compile_program(prog: list, conclusions: tuple = (None,) * N_MONITORS,
                    block_disables: bool = False) -> Code:
    """Every body (the root's, each sprouted branch's, each conclusion's) ends with WAIT;
    TERMINATE (with ``block_disables``, a DISABLE of each monitor it RUN_ENABLEs first).
    Monitor k's condition is THETA(jk) > 0: true at the turns the test draws."""
    b = Builder("random.al")
    for v in VARS:
        b.variable(v, 0.0)
    for e in range(N_EVENTS):
        b.event(f"e{e}")
    pending: list[tuple[str, list]] = []
    for k in range(N_MONITORS):
        label = None
        if conclusions[k] is not None:
            label = b.fresh("conclusion")
            pending.append((label, conclusions[k]))
        b.monitor(MonitorSpec(f"m{k}", ("bin", ">", ("call", "THETA", (("joint", f"j{k}"),)),
                                        num(0)),
                              every_s=EVERY[k], stop=STOPS[k], conclusion=label))
    line = [0]

    def emit(op: str, *args) -> None:
        line[0] += 1
        b.emit(op, *args, pos=(line[0], 1))

    def body(stmts: list, enabled: set[int]) -> None:
        for s in stmts:
            stmt(s, enabled)

    def stmt(s: tuple, enabled: set[int]) -> None:
        kind = s[0]
        if kind == "assign":
            emit("ASSIGN", s[1], ("bin", "+", var(s[1]), num(s[2])))
        elif kind == "print":
            emit("PRINT", (("str", s[1]), var(s[1])))
        elif kind == "signal":
            emit("SIGNAL", s[1])
        elif kind == "wait_event":
            emit("WAIT_EVENT", s[1])
        elif kind == "wait":
            emit("WAIT")
        elif kind == "move":
            m = b.move(MoveSpec("g", (ViaSpec((num(0.0),)),), num(s[1])))
            emit("PREPARE_MOVE", m)
            emit("START_MOVE", m)
        elif kind == "pause":
            emit("PAUSE", num(s[1]))
        elif kind == "stop":
            emit("STOP", "g")
        elif kind in ("wait_enable", "run_enable", "disable"):
            if kind == "run_enable":
                enabled.add(s[1])
            emit(kind.upper(), s[1])
        elif kind == "sprout":
            label = b.fresh("branch")
            pending.append((label, s[1]))
            emit("SPROUT", label)
        elif kind == "if":
            other, end = b.fresh("else"), b.fresh("end")
            emit("JUMP_IF_NOT", ("bin", ">", var(s[1]), num(s[2])), other)
            body(s[3], enabled)
            emit("JUMP", end)
            b.label(other)
            body(s[4], enabled)
            b.label(end)
        else:  # pragma: no cover
            raise AssertionError(kind)

    def process(stmts: list) -> None:
        enabled: set[int] = set()
        body(stmts, enabled)
        for k in sorted(enabled) if block_disables else ():
            emit("DISABLE", k)
        emit("WAIT")
        emit("TERMINATE")

    process(prog)
    while pending:
        label, stmts = pending.pop(0)
        b.label(label)
        process(stmts)
    return b.build()


# The environment both models share (the rules, written twice): at each turn, first the servo
# level: every device and PAUSE timer counts down one turn, in start order (at zero the device is
# terminated: its last joint finished / the paused process is resumed), then every monitor that
# is due is checked, in monitor order (its condition is true at the drawn turns; one that fires
# does its immediate action and instantiates its conclusion at once, as the seed's on-level
# does). Then one process is taken from the run queue and run until it waits or terminates.
# With nothing to run and nothing counting down, turns go on while a monitor is going (until
# FIRE_TURNS), then the outside world signals the lowest-numbered event someone waits on (so
# every generated program finishes). A TERMINATE with live dependents stops the program.


class PropMachine(FakeMachine):
    def __init__(self, sched: Scheduler, code: Code, pulses: frozenset) -> None:
        super().__init__(sched)
        self.code = code
        self.pulses = pulses  # (turn, monitor) at which the monitor's condition is true
        self.turn = 0
        self.clocks: list[list] = []  # [record, turns left]
        self.timers: list[list] = []  # [process, turns left]

    def start_move(self, move: int, p: Process) -> None:
        self.clocks.append([self.sched.adopt(p), self.code.moves[move].duration[1]])

    def pause(self, p: Process, seconds: float) -> None:
        self.sched.suspend(p, f"PAUSE {seconds:g}")
        self.timers.append([p, int(seconds)])

    def stop(self, group: str) -> None:
        for c in self.clocks:
            c[1] = min(c[1], 1)

    def joint(self, quantity: str, name: str) -> float:
        return float((self.turn, int(name[1:])) in self.pulses)

    def fired(self, w: Watch) -> None:
        """What ProgramRuntime does for a monitor that fires (``_fired``, then ``_drain``'s
        "fired"), at once: the immediate action, then the conclusion sprouted as a dependent of
        the mother the scheduler names (``conclusion_mother``: the waiting holder, else the
        process it was started for, unless that one has terminated)."""
        self.sched.trace.append(("fire", w.onid.opc))
        if w.spec.stop is not None:
            self.stop(w.spec.stop)
        mother = self.sched.conclusion_mother(w.onid, w.owner)
        if w.spec.conclusion is not None and mother is not None:
            self.sched.sprout(self.code.labels[w.spec.conclusion], mother)


def run_real(code: Code, pulses: frozenset = frozenset()) -> dict:
    """The real Scheduler, Interpreter and Monitors in the shared environment."""
    sched = Scheduler()
    trace = sched.trace
    machine = PropMachine(sched, code, pulses)
    monitors = Monitors(code.monitors, 1.0, machine.fired)  # a turn is one period

    def start(onid: Onid) -> None:  # the monitor's first entry
        trace.append(("start", onid.opc))
        monitors.start(onid)

    sched.on_start = start
    machine.monitors = monitors  # monitor_owner: conclusions are the enabler's dependents
    interp = Interpreter(code, sched, machine, monitors.onids)
    machine.interp = interp
    root = sched.root(code.entry)
    for turn in range(TURNS):
        machine.turn = turn
        for c in list(machine.clocks):
            c[1] -= 1
            if c[1] <= 0:
                machine.clocks.remove(c)
                sched.terminate(c[0])
        for t in list(machine.timers):
            t[1] -= 1
            if t[1] <= 0:
                machine.timers.remove(t)
                sched.resume(t[0])
        monitors.check(float(turn), machine)
        p = sched.dequeue()
        if p is not None:
            try:
                interp.run(p)
            except ProgramError:  # TERMINATE with live dependents: the program stops
                trace.append(("error", p.pid))
                break
            continue
        if machine.clocks or machine.timers or (monitors.active() and turn < FIRE_TURNS):
            continue
        waiting = [e for e in range(len(code.events)) if sched.waiters.get(e)]
        if not waiting:
            break
        sched.signal(waiting[0])
    else:
        raise AssertionError("the real scheduler did not finish")
    onids = monitors.onids
    return {"trace": list(trace), "printed": machine.printed, "variables": interp.variables,
            "status": [o.status for o in onids], "listed": [o.listed for o in onids],
            "going": sorted(monitors.scheduled), "checks": monitors.checks,
            "counts": [sched.counts.get(e, 0) for e in range(len(code.events))],
            "finished": not root.alive and not sched.live}


# Where hal-hil reads the seed otherwise than its text says (each is a switch of the reference;
# an empty set is the seed's text; test_hal_hil_departs_from_the_seed_text_... pins each):
OWN_WAITONS_UNCHAINED = "TERMINATE unchains the dying process's own wait-ons"
FIRE_CLEARS_ENABLE = "a monitor that fires clears its enable bit"
OWNER_IS_LAST_ENABLER = "a conclusion's mother is the last process to list or RUN_ENABLE it"
# the first two are hal-hil's documented readings (scheduler.py, monitors.py, docs/runtime.md);
# (OWNER_IS_LAST_ENABLER was a third, fixed: a wait-on's conclusion is its mover's dependent,
# test_a_wait_on_started_by_its_movers_wait_keeps_the_mover_suspended)
HAL_HIL = frozenset({OWN_WAITONS_UNCHAINED, FIRE_CLEARS_ENABLE})


class ActiveDependentsError(Exception):
    """The seed's TERMINATE error, "ACTIVE PROCESS DEPENDS ON BLOCK BEING EXITED"."""


class Reference:
    """The seed's scheduler, transcribed: RCLASS PROCESSID, ONID and QUEUE as records, ENQUEUE and
    DEQUEUE on a singly linked list with a HEAD sentinel, SPROUT, TERMINATE, WAIT, WAIT_ENABLE,
    RUN_ENABLE, DISABLE, the level-one handler, the software monitor's two entries
    ("IMPLEMENTATION OF ON-MONITORS"), and a small interpreter of its own.

    Readings where the seed is silent or slips (the seed's words quoted at each place):
    INITIALIZE also sets TAIL = HEAD (DEQUEUE's empty test needs it); WAIT_ENABLE's
    ``ONID:NEXT(MON) = NULL`` means "on no list", so wait-on chains end in an END record instead
    of NULL (else the only element of a chain could be chained again, onto itself); WAIT_ENABLE
    puts MON (not ONID) at the head; the first process (no MOTHER) ends the program; a TERMINATE
    with dependents stops the program (the seed: ``ERROR(...); WAIT;``); a conclusion whose mother
    has terminated is not instantiated. Event waits (WAITTYPE 2, the seed gives no procedure)
    keep a QUEUE of waiters per event and a count of signals nobody took; PAUSE is an event wait
    ended by a timer. ``readings``: hal-hil's departures from the seed's text to apply (above)."""

    class Process:  # RCLASS PROCESSID
        def __init__(self, pid: int, pc: int) -> None:
            self.pid, self.PC, self.DEPENDENTS, self.WAITTYPE = pid, pc, 0, 0
            self.NEXT = self.MOTHER = None
            self.WAITONS = Reference.END
            self.dead = False

    class Onid:  # RCLASS ONID, and whom the monitor was last started for (not in the seed)
        def __init__(self, opc: int) -> None:
            self.STATUS, self.OPC, self.NEXT = 0, opc, None
            self.FOR = None  # the process CURRENT when it was started (WAIT or RUN_ENABLE)
            self.OWNER = None  # OWNER_IS_LAST_ENABLER: the last to list or RUN_ENABLE it

    class Queue:  # RCLASS QUEUE
        def __init__(self, sentinel) -> None:
            self.HEAD = self.TAIL = sentinel

    END = object()  # the end of a wait-on chain (NULL is "on no chain")
    ENABLE, KILL = 1, 2

    def __init__(self, code: Code, pulses: frozenset = frozenset(),
                 readings: frozenset = HAL_HIL) -> None:
        self.code = code
        self.pulses = pulses
        self.readings = readings
        self.pids = 0
        self.RUNQUEUE = self.Queue(self.Process(0, -1))
        self.eventq = [self.Queue(self.Process(0, -1)) for _ in code.events]
        self.count = [0 for _ in code.events]
        self.onids = [self.Onid(i) for i in range(len(code.monitors))]
        self.due: dict[int, float] = {}  # OPC -> when the monitor's second entry is awakened
        self.checks = 0
        self.turn = 0
        self.CURRENT = None
        self.trace: list[tuple[str, int]] = []
        self.vars = dict(code.variables)
        self.printed: list[str] = []
        self.clocks: list[list] = []
        self.timers: list[list] = []
        self.all: list[Reference.Process] = []

    # ---- the seed's procedures --------------------------------------------------------------
    def ENQUEUE(self, where, new) -> None:
        where.TAIL.NEXT = new  # TAIL(WHERE) <- NEXT(TAIL(WHERE)) <- NEW
        where.TAIL = new
        where.TAIL.NEXT = None

    def DEQUEUE(self, where):
        if where.HEAD is where.TAIL:
            return None  # empty queue
        answer = where.HEAD.NEXT
        where.HEAD.NEXT = answer.NEXT
        if where.HEAD.NEXT is None:
            where.TAIL = where.HEAD
        return answer

    def NEW_RECORD(self, pc: int):
        self.pids += 1
        new = self.Process(self.pids, pc)
        self.all.append(new)
        return new

    def SPROUT(self, ipc: int, mother=None) -> None:
        """``mother``: a monitor's conclusion, sprouted at on-level for the interpreter it must
        keep suspended (CURRENT at interpreter level)."""
        new = self.NEW_RECORD(ipc)
        new.MOTHER = self.CURRENT if mother is None else mother
        if new.MOTHER is not None:
            new.MOTHER.DEPENDENTS += 1
        self.trace.append(("sprout", new.pid))
        self.ENQUEUE(self.RUNQUEUE, new)

    def ADOPT(self):  # START_MOVE: a device record, a dependent never queued
        new = self.NEW_RECORD(-1)
        new.MOTHER = self.CURRENT
        self.CURRENT.DEPENDENTS += 1
        self.trace.append(("device", new.pid))
        return new

    def TERMINATE(self, who=None) -> None:
        who = self.CURRENT if who is None else who
        if who.DEPENDENTS != 0:  # "ERROR("ACTIVE PROCESS DEPENDS ON BLOCK BEING EXITED"); WAIT;"
            raise ActiveDependentsError(who.pid)
        who.dead = True
        self.trace.append(("terminate", who.pid))
        if OWN_WAITONS_UNCHAINED in self.readings:
            # hal-hil (scheduler.py): "a process that terminates gives its wait-ons up". The
            # seed's TERMINATE touches only MOM's: a dying process's own chain stays on its dead
            # record, and "IF ONID:NEXT(MON) = NULL" keeps every later WAIT_ENABLE of it out
            self.unchain(who, disable=False)
        # "MOM <- PROCESSID:MOTHER(CURRENT);
        #  TEMP <- PROCESSID:DEPENDENTS(MOM) <- PROCESSID:DEPENENTS(MOM) - 1;
        #  IF PROCESSID:WAITTYPE(MOM)=1 AND TEMP=0
        #  THEN BEGIN COMMENT: Must awaken mom;"
        mom = who.MOTHER
        if mom is not None:
            mom.DEPENDENTS -= 1
            temp = mom.DEPENDENTS
            if mom.WAITTYPE == 1 and temp == 0:  # must awaken mom
                # "VICTIM <- PROCESSID:WAITONS(MOM); PROCESSID:WAITONS(MOM) <- NULL;
                #  WHILE VICTIM ≠ NULL DO BEGIN COMMENT: Disable mom's wait ons;
                #  DISABLE(VICTIM); OLD <- VICTIM; VICTIM <- ONID:NEXT(VICTIM);
                #  ONID:NEXT(OLD) <- NULL; END;"  ("When finally she wakes up, all her
                # wait-monitors must be disabled.")
                self.unchain(mom, disable=True)
                mom.WAITTYPE = 0
                self.trace.append(("wake", mom.pid))
                self.ENQUEUE(self.RUNQUEUE, mom)
        if who is self.CURRENT:
            self.CURRENT = None

    def unchain(self, p, disable: bool) -> None:
        victim = p.WAITONS
        p.WAITONS = self.END
        while victim is not self.END:
            if disable:
                self.DISABLE(victim)
            old = victim
            victim = victim.NEXT
            old.NEXT = None

    def WAIT(self) -> bool:
        cur = self.CURRENT
        if cur.DEPENDENTS == 0:
            return False
        cur.WAITTYPE = 1
        self.trace.append(("wait", cur.pid))
        deb = cur.WAITONS
        while deb is not self.END:  # enable all wait ons
            if deb.STATUS & self.ENABLE == 0:
                deb.STATUS &= ~self.KILL
                self.PUSHJ(deb)
            deb = deb.NEXT
        return True

    def WAIT_ENABLE(self, mon) -> None:
        if mon.NEXT is None:
            mon.NEXT = self.CURRENT.WAITONS
            self.CURRENT.WAITONS = mon
        if self.holder(mon) is self.CURRENT:
            mon.OWNER = self.CURRENT

    def RUN_ENABLE(self, mon) -> None:
        mon.OWNER = self.CURRENT
        if mon.STATUS & self.ENABLE != 0:
            return  # already going
        mon.STATUS &= ~self.KILL
        self.PUSHJ(mon)

    def DISABLE(self, mon) -> None:
        mon.STATUS = self.KILL

    def holder(self, mon):
        """The process whose WAITONS chain holds ``mon`` (one at most: the NEXT guard)."""
        for p in self.all:
            deb = p.WAITONS
            while deb is not self.END:
                if deb is mon:
                    return p
                deb = deb.NEXT
        return None

    # ---- a software monitor's two entries ("IMPLEMENTATION OF ON-MONITORS") -----------------
    def PUSHJ(self, mon) -> None:
        """The first entry: "1) look at its "enabled bit". If already on, dismiss. If not, turn
        on. 2) clear all its working buffers (if any) 3) schedule its second entry (the monitor
        itself) to be awakened at the appropriate intervals." One entry per monitor: "Only one
        copy of an on-monitor ever exists." """
        if mon.STATUS & self.ENABLE:
            return
        mon.STATUS |= self.ENABLE
        mon.FOR = mon.OWNER if OWNER_IS_LAST_ENABLER in self.readings else self.CURRENT
        self.trace.append(("start", mon.OPC))
        self.due[mon.OPC] = self.turn  # awakened at the next servo pass

    def MONITORS(self) -> None:
        """The second entry of each monitor that is due: "1) look at its "kill bit". If on,
        clear and dismiss. 2) execute the code for its check. 3) if condition satisfied, do
        immediate stuff, instantiate the conclusion, and dismiss. 4) reschedule self at
        appropriate interval. Dismiss." """
        for opc in sorted(self.due):
            if self.due[opc] > self.turn:
                continue
            mon, spec = self.onids[opc], self.code.monitors[opc]
            if mon.STATUS & self.KILL:
                mon.STATUS &= ~self.KILL
                del self.due[opc]
                continue
            self.checks += 1
            if not self.value(spec.condition):
                self.due[opc] = self.turn + (spec.every_s or 1)
                continue
            self.trace.append(("fire", opc))
            del self.due[opc]  # dismissed: not rescheduled
            if FIRE_CLEARS_ENABLE in self.readings:
                mon.STATUS &= ~self.ENABLE  # (the seed's "dismiss" leaves the bit on)
            if spec.stop is not None:  # immediate stuff
                for c in self.clocks:
                    c[1] = min(c[1], 1)
            if spec.conclusion is None:
                continue
            # Whose dependent the conclusion is. "during a move, the interpreter that initiated
            # that move is suspended until it is complete. Therefore, if an on-test causes
            # another interpreter to start, the suspended interpreter must remain suspended
            # until the new one dies." and "WAITONS is list of dependent on-monitors active
            # only during wait": a wait-on fired while the process whose chain holds it is in
            # dependent wait makes a dependent of that process; else (the seed is silent:
            # "Standard ON-monitors ... are treated directly, and not by these routines") of
            # the process it was started for, CURRENT at its RUN_ENABLE
            if OWNER_IS_LAST_ENABLER in self.readings:
                mother = mon.FOR
            else:
                holder = self.holder(mon)
                waiting = holder is not None and holder.WAITTYPE == 1
                mother = holder if waiting else mon.FOR
            if mother is not None and not mother.dead:
                self.SPROUT(self.code.labels[spec.conclusion], mother)

    def EVENT_WAIT(self, e: int) -> bool:
        if self.count[e] > 0:
            self.count[e] -= 1
            return False
        self.CURRENT.WAITTYPE = 2
        self.trace.append(("wait", self.CURRENT.pid))
        self.ENQUEUE(self.eventq[e], self.CURRENT)
        return True

    def SIGNAL(self, e: int) -> None:
        w = self.DEQUEUE(self.eventq[e])
        if w is None:
            self.count[e] += 1
        else:
            self.AROUSE(w)

    def AROUSE(self, w) -> None:
        w.WAITTYPE = 0
        self.trace.append(("wake", w.pid))
        self.ENQUEUE(self.RUNQUEUE, w)

    # ---- interpreter level ------------------------------------------------------------------
    def value(self, x: tuple):
        if x[0] in ("num", "str"):
            return x[1]
        if x[0] == "var":
            return self.vars[x[1]]
        if x[0] == "call":  # THETA(jk): true at the drawn turns
            return float((self.turn, int(x[2][0][1][1:])) in self.pulses)
        assert x[0] == "bin", x
        a, b = self.value(x[2]), self.value(x[3])
        return {"+": lambda: a + b, ">": lambda: float(a > b)}[x[1]]()

    def INTERPRETER(self) -> None:
        """Run CURRENT from its PC until it waits or terminates."""
        code, cur = self.code, self.CURRENT
        while True:
            ins = code.instructions[cur.PC]
            cur.PC += 1
            op, a = ins.op, ins.args
            if op == "ASSIGN":
                self.vars[a[0]] = self.value(a[1])
            elif op == "JUMP":
                cur.PC = code.labels[a[0]]
            elif op == "JUMP_IF_NOT":
                if not self.value(a[0]):
                    cur.PC = code.labels[a[1]]
            elif op == "PRINT":
                vals = [self.value(x) for x in a[0]]
                self.printed.append(" ".join(v if isinstance(v, str) else f"{v:.6g}"
                                             for v in vals))
            elif op == "PREPARE_MOVE":
                pass
            elif op == "START_MOVE":
                self.clocks.append([self.ADOPT(), code.moves[a[0]].duration[1]])
            elif op == "STOP":
                for c in self.clocks:
                    c[1] = min(c[1], 1)
            elif op == "WAIT":
                if self.WAIT():
                    return
            elif op == "WAIT_ENABLE":
                self.WAIT_ENABLE(self.onids[a[0]])
            elif op == "RUN_ENABLE":
                self.RUN_ENABLE(self.onids[a[0]])
            elif op == "DISABLE":
                self.DISABLE(self.onids[a[0]])
            elif op == "SPROUT":
                self.SPROUT(code.labels[a[0]])
            elif op == "TERMINATE":
                self.TERMINATE()
                return
            elif op == "SIGNAL":
                self.SIGNAL(a[0])
            elif op == "WAIT_EVENT":
                if self.EVENT_WAIT(a[0]):
                    return
            elif op == "PAUSE":
                self.CURRENT.WAITTYPE = 2
                self.trace.append(("wait", self.CURRENT.pid))
                self.timers.append([self.CURRENT, int(self.value(a[0]))])
                return
            else:  # pragma: no cover
                raise AssertionError(op)

    def LEVEL_ONE_INTERRUPT_HANDLER(self) -> bool:
        self.CURRENT = self.DEQUEUE(self.RUNQUEUE)
        if self.CURRENT is None:
            return False  # no one left to run: clear the interrupt
        self.trace.append(("run", self.CURRENT.pid))
        self.INTERPRETER()
        return True

    def run(self) -> dict:
        self.SPROUT(self.code.entry)  # the first process (CURRENT is NULL: no mother)
        root = self.all[0]
        for turn in range(TURNS):
            self.turn = turn
            for c in list(self.clocks):  # servo level: the devices' last joints
                c[1] -= 1
                if c[1] <= 0:
                    self.clocks.remove(c)
                    self.TERMINATE(c[0])
            for t in list(self.timers):
                t[1] -= 1
                if t[1] <= 0:
                    self.timers.remove(t)
                    self.AROUSE(t[0])
            self.MONITORS()
            try:
                if self.LEVEL_ONE_INTERRUPT_HANDLER():
                    continue
            except ActiveDependentsError as halt:
                self.trace.append(("error", halt.args[0]))
                break
            if self.clocks or self.timers or (self.due and turn < FIRE_TURNS):
                continue
            waiting = [e for e, q in enumerate(self.eventq) if q.HEAD is not q.TAIL]
            if not waiting:
                break
            self.SIGNAL(waiting[0])
        else:
            raise AssertionError("the reference did not finish")
        return {"trace": self.trace, "printed": self.printed, "variables": self.vars,
                "status": [o.STATUS for o in self.onids],
                "listed": [o.NEXT is not None for o in self.onids],
                "going": sorted(self.due), "checks": self.checks, "counts": self.count,
                "finished": root.dead and all(p.dead for p in self.all)}


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(PROGRAMS)
def test_random_programs_schedule_as_the_seeds_reference_model(drawn):
    """Same trace (run, wait, wake, terminate, sprout, device, monitor starts and firings, in
    order), same output, variables, monitor status words, listings, monitors still going,
    condition checks and event counts; everything ends (or stops at a TERMINATE with live
    dependents, in both)."""
    prog, conclusions, pulses, block_disables = drawn
    code = compile_program(prog, conclusions, block_disables)
    expected = Reference(code, pulses).run()
    assert expected["finished"] or expected["trace"][-1][0] == "error"
    assert run_real(code, pulses) == expected


def test_the_reference_model_on_a_fixed_program():
    """The reference itself, on a program whose schedule is worked out by hand."""
    prog = [("sprout", [("move", 2), ("wait",), ("signal", 0)]),
            ("sprout", [("wait_event", 0), ("print", "x")]),
            ("wait_enable", 1), ("assign", "x", 2)]
    code = compile_program(prog)
    ref = Reference(code).run()
    assert ref["trace"] == [
        ("sprout", 1), ("run", 1), ("sprout", 2), ("sprout", 3), ("wait", 1), ("start", 1),
        ("run", 2), ("device", 4), ("wait", 2), ("run", 3), ("wait", 3),
        ("terminate", 4), ("wake", 2), ("run", 2), ("wake", 3), ("terminate", 2),
        ("run", 3), ("terminate", 3), ("wake", 1), ("run", 1), ("terminate", 1)]
    # m1 was killed at the wake; its next check (one more turn) clears the kill bit
    assert ref["printed"] == ["x 2"] and ref["status"] == [0, 0, 0] and ref["going"] == []
    assert run_real(code) == ref


def test_the_reference_model_with_a_monitor_that_fires_while_its_mover_waits():
    """Worked by hand: a guarded move (WAIT_ENABLE m0; the move; WAIT), m0's condition true at
    turn 2: it fires, stops the device (it ends next turn), and its conclusion, a dependent of
    the mover, PAUSEs 3 turns: the device ends first and the mover sleeps on until the
    conclusion has died, then wakes with m0 disabled."""
    prog = [("wait_enable", 0), ("move", 5), ("wait",), ("print", "x")]
    code = compile_program(prog, ([("pause", 3), ("print", "y")], None, None))
    pulses = frozenset({(2, 0)})
    ref = Reference(code, pulses).run()
    assert ref["trace"] == [
        ("sprout", 1), ("run", 1), ("device", 2), ("wait", 1), ("start", 0),  # turn 0
        ("fire", 0), ("sprout", 3), ("run", 3), ("wait", 3),  # turn 2: fired, STOP g
        ("terminate", 2),  # turn 3: the stopped device ends; the mover still has a dependent
        ("wake", 3), ("run", 3), ("terminate", 3), ("wake", 1),  # turn 5
        ("run", 1), ("terminate", 1)]  # turn 6
    assert ref["printed"] == ["y 0", "x 0"] and ref["checks"] == 2
    assert ref["status"] == [KILL, 0, 0] and ref["going"] == [] and ref["listed"] == [False] * 3
    assert Reference(code, pulses, frozenset()).run() == ref  # the seed's text says the same
    assert run_real(code, pulses) == ref


def test_hal_hil_departs_from_the_seed_text_where_its_docstrings_say():
    """The two readings hal-hil documents, each on a program where the seed's text gives
    another schedule (the reference with the reading switched off)."""
    # OWN_WAITONS_UNCHAINED: a child lists m1, waits with no dependents and terminates. The
    # seed's TERMINATE disables and unchains only MOM's wait-ons ("VICTIM <-
    # PROCESSID:WAITONS(MOM)"), so m1 stays chained to the dead record and the root's later
    # WAIT_ENABLE of it ("IF ONID:NEXT(MON) = NULL") is void: the root's WAIT starts nothing.
    prog = [("sprout", [("wait_enable", 1)]), ("wait",), ("wait_enable", 1), ("move", 2),
            ("wait",)]
    code = compile_program(prog)
    hal = run_real(code)
    assert hal == Reference(code).run()
    seed = Reference(code, readings=HAL_HIL - {OWN_WAITONS_UNCHAINED}).run()
    assert ("start", 1) in hal["trace"] and ("start", 1) not in seed["trace"]
    assert hal["listed"] == [False, False, False] and seed["listed"] == [False, True, False]
    # FIRE_CLEARS_ENABLE: m1, RUN_ENABLEd, fires at turn 1; RUN_ENABLE again at turn 2. The
    # seed's monitor "instantiate[s] the conclusion, and dismiss[es]" leaving its enable bit on
    # (only DISABLE, "ONID:STATUS(MON) <- KILL", clears it), so the second RUN_ENABLE finds it
    # "Already going"; hal-hil clears the bit on firing and starts it again.
    prog = [("run_enable", 1), ("pause", 2), ("run_enable", 1), ("pause", 2)]
    code = compile_program(prog)
    pulses = frozenset({(1, 1)})
    hal = run_real(code, pulses)
    assert hal == Reference(code, pulses).run()
    seed = Reference(code, pulses, HAL_HIL - {FIRE_CLEARS_ENABLE}).run()
    assert [e for e in hal["trace"] if e[0] in ("start", "fire")] == [
        ("start", 1), ("fire", 1), ("start", 1)]
    assert [e for e in seed["trace"] if e[0] in ("start", "fire")] == [("start", 1), ("fire", 1)]
    assert hal["going"] == [1] and seed["going"] == []  # the seed's m1 is "enabled", unchecked


def test_a_wait_on_started_by_its_movers_wait_keeps_the_mover_suspended():
    """The seed: "if an on-test causes another interpreter to start, the suspended interpreter
    must remain suspended until the new one dies". p lists m1, its child q RUN_ENABLEs and
    DISABLEs m1 and dies (while p PAUSEs), then p's move and WAIT start m1 as p's wait-on; m1
    fires while p waits. hal-hil's Monitors once took m1's owner from the last RUN_ENABLE (q,
    dead): the conclusion never ran and p woke when its device ended."""
    prog = [("wait_enable", 1), ("sprout", [("run_enable", 1), ("disable", 1)]), ("pause", 1),
            ("move", 3), ("wait",), ("print", "x")]
    code = compile_program(prog, (None, [("print", "y")], None))
    pulses = frozenset({(3, 1)})
    seed = Reference(code, pulses, HAL_HIL - {OWNER_IS_LAST_ENABLER}).run()
    assert seed["printed"] == ["y 0", "x 0"]
    assert run_real(code, pulses) == seed


def test_the_comparison_catches_a_scheduler_that_queues_the_woken_at_the_head(monkeypatch):
    """The property can fail: a scheduler that puts a process woken by SIGNAL at the head of the
    queue (before what was queued earlier) gives another trace."""
    prog = [("sprout", [("wait_event", 0), ("print", "x")]),
            ("sprout", [("sprout", [("print", "y")]), ("signal", 0)])]
    code = compile_program(prog)
    ref = Reference(code).run()
    assert run_real(code) == ref

    def head_first(self: Scheduler, p: Process) -> None:
        p.waittype = RUN
        self.trace.append(("wake", p.pid))
        self.runqueue.appendleft(p)

    monkeypatch.setattr(Scheduler, "resume", head_first)
    mutant = run_real(code)
    assert mutant["trace"] != ref["trace"]
    assert mutant["trace"][:10] == ref["trace"][:10]


def test_a_wait_on_listed_by_one_process_keeps_its_owner_when_another_asks():
    """Regression: B's WAIT_ENABLE of a monitor on A's list must not make B its owner (B dies
    first, and A's conclusion would be dropped); and a monitor listed by a process that then
    terminated is free for the next WAIT_ENABLE."""
    b = Builder("own.al")
    k = b.monitor(MonitorSpec("k", ("num", 1.0)))
    e = b.event("e")
    b.emit("WAIT_ENABLE", k)
    b.emit("SPROUT", "B")
    b.emit("WAIT_EVENT", e)
    b.emit("TERMINATE")
    b.label("B")
    b.emit("WAIT_ENABLE", k)
    b.emit("SIGNAL", e)
    b.emit("TERMINATE")
    b.label("C")
    b.emit("WAIT_ENABLE", k)
    b.emit("TERMINATE")
    r = rig(b)
    a = r.start()
    r.run_queue()
    assert r.machine.owners[k] is a
    onid = r.monitors.onids[k]
    assert not onid.listed and a.waitons == []  # A terminated: its wait-ons were given up
    c = r.start("C")
    r.run_queue()
    assert r.machine.owners[k] is c
