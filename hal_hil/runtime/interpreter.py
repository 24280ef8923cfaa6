"""The interpreter: runs one process's code from its PC until it waits, or terminates.

No preemption (the seed's level-one rule): ``run`` returns only when the process gives up its
turn (a dependent wait with dependents, an event wait, a PAUSE) or terminates. Everything that
touches the world (moves, stops, time, printing, joint values) goes through a
:class:`Machine`, so the interpreter is pure logic and is tested on its own. A loop that never
waits would hold the arm's host forever: after ``budget`` instructions in one turn it is a
:class:`ProgramError`.
"""

from __future__ import annotations

from typing import Any, Protocol

from hal_hil.frames import text as value_text
from hal_hil.runtime.code import Code
from hal_hil.runtime.expressions import Environment, ProgramError, evaluate, truth
from hal_hil.runtime.scheduler import ENABLE, Onid, Process, Scheduler, SchedulerError


class Machine(Environment, Protocol):
    """What the interpreter needs from the runtime around it."""

    def prepare_move(self, move: int, p: Process) -> None: ...

    def start_move(self, move: int, p: Process) -> None:
        """Start the prepared move as a device adopted by ``p`` (``Scheduler.adopt``)."""

    def stop(self, group: str) -> None: ...

    def pause(self, p: Process, seconds: float) -> None:
        """Suspend ``p`` (``Scheduler.suspend``) and resume it ``seconds`` later."""

    def print(self, text: str) -> None: ...

    def hand(self, p: Process, action: str, hand: str, width: float | None,
             force: float | None) -> None:
        """Start OPEN, CLOSE or CENTER on the hand and suspend ``p`` until it is done."""

    def monitor_owner(self, onid: Onid, p: Process) -> None:
        """``p`` enabled ``onid``: its conclusions will be ``p``'s dependents."""

    def disabled(self, monitor: int) -> None:
        """DISABLE ran (interpreter level): a monitor its drive checks stops being checked."""

    def affix(self, name: str, parent: str) -> Any:
        """What variable ``name`` holds once affixed to ``parent`` (a frame or the hand)."""


class Interpreter:
    budget = 1_000_000  # instructions one turn may run without waiting

    def __init__(self, code: Code, scheduler: Scheduler, machine: Machine,
                 onids: list[Onid]) -> None:
        self.code = code
        self.sched = scheduler
        self.machine = machine
        self.onids = onids
        self.variables: dict[str, Any] = dict(code.variables)  # numbers, vectors, frames
        self.executed = 0  # instructions, all turns

    def run(self, p: Process) -> str:
        """Run ``p`` until it waits ("wait") or terminates ("terminate")."""
        code, sched, m = self.code, self.sched, self.machine
        n = 0
        while True:
            pc = p.pc
            if not 0 <= pc < len(code.instructions):
                raise ProgramError(f"{code.source}: process {p.pid} ran off the code (pc {pc})")
            ins = code.instructions[pc]
            p.pc = pc + 1
            n += 1
            self.executed += 1
            if n > self.budget:
                raise ProgramError(f"{code.where(pc)}: {self.budget} instructions without "
                                   "waiting (no preemption: a loop needs a PAUSE or a WAIT)")
            op, a = ins.op, ins.args
            try:
                if op == "ASSIGN":
                    self.variables[a[0]] = evaluate(a[1], m)
                elif op == "JUMP":
                    p.pc = code.labels[a[0]]
                elif op == "JUMP_IF_NOT":
                    if not truth(a[0], m):
                        p.pc = code.labels[a[1]]
                elif op == "PRINT":
                    m.print(" ".join(value_text(evaluate(x, m)) for x in a[0]))
                elif op == "PREPARE_MOVE":
                    m.prepare_move(a[0], p)
                elif op == "START_MOVE":
                    m.start_move(a[0], p)
                elif op == "WAIT":
                    for onid in p.waitons:  # the wait-ons this WAIT starts are started for p
                        if not onid.status & ENABLE:
                            m.monitor_owner(onid, p)
                    if sched.wait(p):
                        return "wait"
                elif op == "WAIT_ENABLE":
                    if sched.wait_enable(p, self.onids[a[0]]):
                        m.monitor_owner(self.onids[a[0]], p)
                elif op == "RUN_ENABLE":
                    if not self.onids[a[0]].status & ENABLE:  # (already going: it stays whose
                        m.monitor_owner(self.onids[a[0]], p)  # it was)
                    sched.run_enable(self.onids[a[0]])
                elif op == "DISABLE":
                    sched.disable(self.onids[a[0]])
                    m.disabled(a[0])
                elif op == "SPROUT":
                    sched.sprout(code.labels[a[0]], p)
                elif op == "TERMINATE":
                    sched.terminate(p)
                    return "terminate"
                elif op == "SIGNAL":
                    sched.signal(a[0])
                elif op == "WAIT_EVENT":
                    if sched.wait_event(p, a[0], f"event {code.events[a[0]]}"):
                        return "wait"
                elif op == "STOP":
                    m.stop(a[0])
                elif op == "PAUSE":
                    m.pause(p, float(evaluate(a[0], m)))
                    return "wait"
                elif op == "AFFIX":
                    self.variables[a[0]] = m.affix(a[0], a[1])
                elif op == "UNFIX":
                    self.variables[a[0]] = m.variable(a[0])
                elif op == "HAND":
                    m.hand(p, a[0], a[1], None if a[2] is None else float(evaluate(a[2], m)),
                           None if a[3] is None else float(evaluate(a[3], m)))
                    return "wait"
                else:  # pragma: no cover - Instr refuses unknown ops
                    raise ProgramError(f"no such instruction {op}")
            except ProgramError as exc:
                text = str(exc)
                if text.startswith(code.source + ":"):
                    raise
                raise ProgramError(f"{code.where(pc)}: {text}") from None
            except (SchedulerError, ValueError, ArithmeticError, LookupError, TypeError) as exc:
                raise ProgramError(f"{code.where(pc)}: {exc}") from None

    # the machine's variables, for expressions
    def variable(self, name: str) -> Any:
        try:
            return self.variables[name]
        except KeyError:
            raise ProgramError(f"variable {name} has no value") from None


