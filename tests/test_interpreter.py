"""The interpreter on its own (a fake Machine, no arm): ASSIGN and arithmetic, IF made of
JUMP_IF_NOT and JUMP, PRINT's formatting, the joint functions and TIME through the Machine, the
instruction budget of one turn (no preemption), run-time errors naming file:line:column, and the
disassembler's exact listing."""

from __future__ import annotations

import pytest

from hal_hil.runtime.code import Builder, Code, Instr, MonitorSpec, MoveSpec, ViaSpec, disassemble
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.interpreter import Interpreter
from hal_hil.runtime.scheduler import EVENT_WAIT, Onid, Process, Scheduler


def num(x: float) -> tuple:
    return ("num", x)


def var(name: str) -> tuple:
    return ("var", name)


def bin_(op: str, a: tuple, b: tuple) -> tuple:
    return ("bin", op, a, b)


def call(f: str, *args: tuple) -> tuple:
    return ("call", f, tuple(args))


class FakeMachine:
    def __init__(self, sched: Scheduler) -> None:
        self.sched = sched
        self.interp: Interpreter | None = None
        self.printed: list[str] = []
        self.calls: list[tuple] = []
        self.devices: list[Process] = []
        self.joints: dict[tuple[str, str], float] = {}
        self.t = 0.0

    def prepare_move(self, move: int, p: Process) -> None:
        self.calls.append(("prepare", move, p.pid))

    def start_move(self, move: int, p: Process) -> None:
        self.calls.append(("start", move, p.pid))
        self.devices.append(self.sched.adopt(p))

    def stop(self, group: str) -> None:
        self.calls.append(("stop", group))

    def pause(self, p: Process, seconds: float) -> None:
        self.calls.append(("pause", p.pid, seconds))
        self.sched.suspend(p, f"PAUSE {seconds:g} s")

    def print(self, text: str) -> None:
        self.printed.append(text)

    def disabled(self, monitor: int) -> None:
        pass

    def monitor_owner(self, onid: Onid, p: Process) -> None:
        self.calls.append(("owner", onid.opc, p.pid))

    def variable(self, name: str) -> float:
        assert self.interp is not None
        return self.interp.variable(name)

    def joint(self, quantity: str, name: str) -> float:
        try:
            return self.joints[(quantity, name)]
        except KeyError:
            raise ProgramError(f"no joint {name}") from None

    def now(self) -> float:
        return self.t


def make(b: Builder) -> tuple[Code, Scheduler, FakeMachine, Interpreter]:
    code = b.build()
    sched = Scheduler()
    machine = FakeMachine(sched)
    interp = Interpreter(code, sched, machine, [Onid(i) for i in range(len(code.monitors))])
    machine.interp = interp
    return code, sched, machine, interp


def run_all(b: Builder) -> tuple[FakeMachine, Interpreter, Scheduler]:
    code, sched, machine, interp = make(b)
    sched.root(code.entry)
    while (p := sched.dequeue()) is not None:
        interp.run(p)
    return machine, interp, sched


# ---- ASSIGN, arithmetic, IF ---------------------------------------------------------------------
def test_assign_and_arithmetic():
    b = Builder("t.al")
    b.variable("x", 2.0)
    b.variable("y")
    b.emit("ASSIGN", "y", bin_("-", bin_("*", bin_("+", var("x"), num(4)), num(3)),
                               bin_("/", num(1), num(4))))  # (2 + 4) * 3 - 1/4
    b.emit("ASSIGN", "x", ("neg", var("y")))
    b.emit("ASSIGN", "a", bin_("AND", bin_(">", var("y"), num(17)), bin_("<=", var("x"), num(0))))
    b.emit("ASSIGN", "o", bin_("OR", bin_("==", var("y"), num(0)), ("not", num(0))))
    b.emit("ASSIGN", "c", bin_("!=", var("x"), var("y")))
    b.emit("ASSIGN", "m", call("MAX", call("ABS", var("x")), call("MIN", num(3), num(-1))))
    b.emit("TERMINATE")
    _, interp, _ = run_all(b)
    assert interp.variables == {"x": -17.75, "y": 17.75, "a": 1.0, "o": 1.0, "c": 1.0,
                                "m": 17.75}
    assert interp.executed == 7


@pytest.mark.parametrize(("x", "branch"), [(5.0, "big"), (1.0, "small"), (3.0, "small")])
def test_if_then_else_made_of_jump_if_not_and_jump(x, branch):
    b = Builder("t.al")
    b.variable("x", x)
    b.variable("r")
    b.emit("JUMP_IF_NOT", bin_(">", var("x"), num(3)), "else")
    b.emit("ASSIGN", "r", num(1))
    b.emit("PRINT", (("str", "big"),))
    b.emit("JUMP", "end")
    b.label("else")
    b.emit("ASSIGN", "r", num(2))
    b.emit("PRINT", (("str", "small"),))
    b.label("end")
    b.emit("TERMINATE")
    machine, interp, _ = run_all(b)
    assert machine.printed == [branch]
    assert interp.variables["r"] == (1 if branch == "big" else 2)
    assert interp.executed == (5 if branch == "big" else 4)


def test_a_counting_loop():
    b = Builder("t.al")
    b.variable("i")
    b.variable("sum")
    b.label("top")
    b.emit("ASSIGN", "i", bin_("+", var("i"), num(1)))
    b.emit("ASSIGN", "sum", bin_("+", var("sum"), var("i")))
    b.emit("JUMP_IF_NOT", bin_(">=", var("i"), num(10)), "top")
    b.emit("PRINT", (("str", "sum"), var("sum")))
    b.emit("TERMINATE")
    machine, interp, _ = run_all(b)
    assert machine.printed == ["sum 55"] and interp.executed == 32


# ---- PRINT -----------------------------------------------------------------------------------
def test_print_formatting_strings_as_they_are_numbers_to_six_significant_digits():
    b = Builder("t.al")
    b.emit("PRINT", (("str", "a  b"), num(1.0), num(0.1 + 0.2), num(-0.5), num(1234567.0),
                     num(1e-7), num(3), num(2.0 / 3.0), bin_("<", num(1), num(2))))
    b.emit("PRINT", (call("TIME"), call("THETA", ("joint", "j1")),
                     call("TORQUE", ("joint", "j2"))))
    b.emit("PRINT", ())
    b.emit("TERMINATE")
    _, sched, machine, interp = make(b)
    machine.t = 12.3456789
    machine.joints = {("THETA", "j1"): -0.25, ("TORQUE", "j2"): 100.0}
    sched.root(0)
    interp.run(sched.dequeue())
    assert machine.printed == ["a  b 1 0.3 -0.5 1.23457e+06 1e-07 3 0.666667 1",
                               "12.3457 -0.25 100", ""]


def test_the_machine_is_asked_for_moves_stops_pauses_and_monitors():
    b = Builder("t.al")
    m = b.move(MoveSpec("g", (ViaSpec((num(1.0),)),), num(1.0)))
    k = b.monitor(MonitorSpec("k", num(0)))
    b.emit("WAIT_ENABLE", k)
    b.emit("RUN_ENABLE", k)
    b.emit("PREPARE_MOVE", m)
    b.emit("START_MOVE", m)
    b.emit("STOP", "g")
    b.emit("PAUSE", bin_("/", num(1), num(4)))
    b.emit("WAIT")
    b.emit("TERMINATE")
    _, sched, machine, interp = make(b)
    p = sched.root(0)
    assert interp.run(sched.dequeue()) == "wait"
    assert p.waittype == EVENT_WAIT and p.waiting_for == "PAUSE 0.25 s"
    assert machine.calls == [("owner", 0, 1), ("owner", 0, 1), ("prepare", 0, 1),
                             ("start", 0, 1), ("stop", "g"), ("pause", 1, 0.25)]
    sched.resume(p)
    assert interp.run(sched.dequeue()) == "wait"  # the device is still a dependent
    sched.terminate(machine.devices[0])
    assert interp.run(sched.dequeue()) == "terminate"
    assert p.pc == 8 and not p.alive


# ---- the budget: no preemption -----------------------------------------------------------------
def test_a_loop_without_waiting_is_an_error_after_the_budget():
    b = Builder("loop.al")
    b.variable("i")
    b.label("top")
    b.emit("ASSIGN", "i", bin_("+", var("i"), num(1)), pos=(2, 3))
    b.emit("JUMP", "top", pos=(3, 3))
    _, sched, _, interp = make(b)
    interp.budget = 1001
    sched.root(0)
    with pytest.raises(ProgramError) as err:
        interp.run(sched.dequeue())
    assert str(err.value) == ("loop.al:3:3: 1001 instructions without waiting (no preemption: "
                              "a loop needs a PAUSE or a WAIT)")
    assert interp.variables["i"] == 501


def test_the_budget_is_per_turn_a_loop_that_pauses_runs_on():
    b = Builder("loop.al")
    b.variable("i")
    b.label("top")
    b.emit("ASSIGN", "i", bin_("+", var("i"), num(1)))
    b.emit("PAUSE", num(0.01))
    b.emit("JUMP_IF_NOT", bin_(">=", var("i"), num(100)), "top")
    b.emit("TERMINATE")
    _, sched, _, interp = make(b)
    interp.budget = 5
    p = sched.root(0)
    turns = 0
    while (q := sched.dequeue()) is not None:
        turns += 1
        if interp.run(q) == "wait":
            sched.resume(p)
    assert turns == 101 and interp.variables["i"] == 100 and interp.executed == 301


def test_the_default_budget_is_a_million_instructions():
    assert Interpreter.budget == 1_000_000


# ---- run-time errors name the place -----------------------------------------------------------
def test_division_by_zero_names_file_line_and_column():
    b = Builder("div.al")
    b.variable("y", 2.0)
    b.emit("ASSIGN", "x", num(1), pos=(6, 1))
    b.emit("ASSIGN", "x", bin_("/", var("x"), bin_("-", var("y"), var("y"))), pos=(7, 12))
    b.emit("TERMINATE", pos=(8, 1))
    _, sched, _, interp = make(b)
    sched.root(0)
    with pytest.raises(ProgramError) as err:
        interp.run(sched.dequeue())
    assert str(err.value) == "div.al:7:12: division by zero"
    assert interp.variables["x"] == 1


@pytest.mark.parametrize(("instr", "message"), [
    (Instr("ASSIGN", ("x", var("nope")), (4, 9)), "e.al:4:9: variable nope has no value"),
    (Instr("PRINT", ((call("MIN", num(1)),),), (5, 2)), "e.al:5:2: MIN takes 2 arguments"),
    (Instr("JUMP_IF_NOT", (bin_("/", num(1), num(0.0)), "end"), (6, 3)),
     "e.al:6:3: division by zero"),
    (Instr("PRINT", ((call("THETA", ("joint", "j9")),),), (7, 4)), "e.al:7:4: no joint j9"),
])
def test_runtime_errors_name_the_place(instr, message):
    b = Builder("e.al")
    b.code.instructions.append(instr)
    b.label("end")
    b.emit("TERMINATE")
    _, sched, _, interp = make(b)
    sched.root(0)
    with pytest.raises(ProgramError) as err:
        interp.run(sched.dequeue())
    assert str(err.value) == message


def test_an_error_already_naming_the_place_is_not_named_twice():
    class Refusing(FakeMachine):
        def prepare_move(self, move: int, p: Process) -> None:
            raise ProgramError("e.al:1:1: the move was refused")

    b = Builder("e.al")
    m = b.move(MoveSpec("g", (ViaSpec((num(1.0),)),), num(1.0)))
    b.emit("PREPARE_MOVE", m, pos=(2, 5))
    b.emit("TERMINATE")
    code, sched, _, _ = make(b)
    interp = Interpreter(code, sched, Refusing(sched), [])
    sched.root(0)
    with pytest.raises(ProgramError, match=r"^e\.al:1:1: the move was refused$"):
        interp.run(sched.dequeue())


def test_running_off_the_end_of_the_code():
    b = Builder("off.al")
    b.emit("ASSIGN", "x", num(1))
    _, sched, _, interp = make(b)
    sched.root(0)
    with pytest.raises(ProgramError, match=r"^off\.al: process 1 ran off the code \(pc 1\)$"):
        interp.run(sched.dequeue())


def test_instructions_and_labels_are_checked_when_built():
    with pytest.raises(ValueError, match="unknown instruction FLY"):
        Instr("FLY")
    with pytest.raises(ValueError, match="ASSIGN takes 2 arguments: variable, value"):
        Instr("ASSIGN", ("x",))
    with pytest.raises(ValueError, match="WAIT takes 0 arguments: none"):
        Instr("WAIT", (1,))
    b = Builder()
    b.label("a")
    with pytest.raises(ValueError, match="label a placed twice"):
        b.label("a")
    b.emit("JUMP_IF_NOT", num(1), "nowhere")
    with pytest.raises(ValueError, match="JUMP_IF_NOT to label nowhere, which is never placed"):
        b.build()


# ---- the disassembler --------------------------------------------------------------------------
def test_disassemble_lists_a_small_program_exactly():
    b = Builder("demo.al")
    b.group("arm", ("j1_waist", "j2_shoulder"))
    b.variable("n", 0.0)
    e = b.event("done")
    k = b.monitor(MonitorSpec("guard", bin_(">", call("ABS", call("TORQUE", ("joint", "j1_waist"))),
                                            num(2.5)), stop="arm", conclusion="react"))
    m = b.move(MoveSpec("arm", (ViaSpec((num(0.1), num(-0.2)), None, "via1"),
                                ViaSpec((num(0.5), ("neg", var("n"))),)), num(2.0)))
    b.emit("ASSIGN", "n", bin_("+", var("n"), num(1)), pos=(1, 1))
    b.label("top")
    b.emit("JUMP_IF_NOT", bin_("<", var("n"), num(3)), "go", pos=(2, 4))
    b.emit("WAIT_ENABLE", k, pos=(3, 4))
    b.emit("PREPARE_MOVE", m, pos=(4, 4))
    b.emit("START_MOVE", m, pos=(4, 4))
    b.emit("WAIT", pos=(4, 4))
    b.label("go")
    b.emit("SIGNAL", e)
    b.emit("PRINT", (("str", "n is"), var("n"), call("TIME")), pos=(5, 2))
    b.emit("PAUSE", num(0.25))
    b.emit("TERMINATE", pos=(6, 1))
    b.label("via1")
    b.label("react")
    b.emit("STOP", "arm")
    b.emit("JUMP", "top")
    assert disassemble(b.build()) == "\n".join([
        "   0  ASSIGN       n  (n + 1)    ; 1:1",
        "   1  top: JUMP_IF_NOT  (n < 3)  go (@6)    ; 2:4",
        "   2  WAIT_ENABLE  monitor#0 guard    ; 3:4",
        "   3  PREPARE_MOVE move#0 arm (2 vias)    ; 4:4",
        "   4  START_MOVE   move#0 arm (2 vias)    ; 4:4",
        "   5  WAIT    ; 4:4",
        "   6  go: SIGNAL       event#0 done",
        "   7  PRINT        'n is', n, TIME()    ; 5:2",
        "   8  PAUSE        0.25",
        "   9  TERMINATE    ; 6:1",
        "  10  react: via1: STOP         arm",
        "  11  JUMP         top (@1)",
    ])
