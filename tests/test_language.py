"""The motion-language compiler: the code it emits for each construct, units to SI, and the
exact ``file:line:column: reason`` of every refusal (docs/language.md)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hal_hil.config import load_robot_config
from hal_hil.language import CompileError, compile_file, compile_program, parse
from hal_hil.runtime.code import Code, MonitorSpec, disassemble

ROOT = Path(__file__).resolve().parent.parent
JOINTS = load_robot_config(ROOT / "configs" / "robot.yaml").joints
ZERO6 = "(0 deg, 0 deg, 0.1 m, 0 deg, 0 deg, 0 deg)"


def compile_(text: str) -> Code:
    return compile_program(text, "t.al", JOINTS)


def ops(code: Code, start: int = 0, stop: int | None = None) -> list[str]:
    return [i.op for i in code.instructions[start:stop]]


def process(code: Code, label: str) -> list[tuple]:
    """(op, args) from a label up to and including its TERMINATE."""
    pc, out = code.labels[label], []
    while True:
        ins = code.at(pc)
        out.append((ins.op, *ins.args))
        if ins.op == "TERMINATE":
            return out
        pc += 1


def monitor(code: Code, name: str) -> tuple[int, MonitorSpec]:
    return next((k, m) for k, m in enumerate(code.monitors) if m.name == name)


# ---- the example programs ----------------------------------------------------------------

def test_via_then_program() -> None:
    code = compile_file(ROOT / "configs/programs/via_then.al", JOINTS)
    assert code.entry == 0
    assert ops(code) == [
        "PRINT", "PREPARE_MOVE", "START_MOVE", "WAIT",                     # root
        "JUMP_IF_NOT", "PRINT", "JUMP", "PRINT", "WAIT", "TERMINATE",
        "ASSIGN", "PRINT", "WAIT", "TERMINATE",                            # then.1
        "ASSIGN", "PRINT", "WAIT", "TERMINATE"]                            # then.2
    assert code.variables == {"vias": 0.0, "reach": pytest.approx(0.1)}
    (move,) = code.moves
    assert move.group == "ARM" and move.duration == ("num", 2.0) and move.pos == (9, 1)
    via1, via2, goal = move.vias
    assert via1.then == "then.1" and via2.then == "then.2" and goal.then is None
    assert via1.duration == ("num", 0.6) and via2.duration == ("num", 0.6)
    assert goal.duration is None
    assert via1.goal[0] == ("num", pytest.approx(math.radians(5)))
    assert via1.goal[2] == ("num", pytest.approx(0.04))                    # 40 mm
    assert goal.goal == (("num", 0.2), ("num", -0.1), ("var", "reach"), ("num", 0.1),
                         ("num", 0.2), ("num", -0.2))
    assert via1.pos == (10, 7) and goal.pos == (9, 13)
    assert process(code, "then.1") == [
        ("ASSIGN", "vias", ("bin", "+", ("var", "vias"), ("num", 1.0))),
        ("PRINT", (("str", "via 1 at"), ("call", "TIME", ()), ("str", "s, waist at"),
                   ("call", "THETA", (("joint", "j1_waist"),)))),
        ("WAIT",), ("TERMINATE",)]
    # IF ... ELSE: the jump goes to the ELSE's PRINT, the THEN part jumps over it
    jif, jump = code.at(4), code.at(6)
    assert jif.args[0] == ("bin", "==", ("var", "vias"), ("num", 2.0))
    assert code.labels[jif.args[1]] == 7 and code.labels[jump.args[0]] == 8
    assert code.at(7).args == ((("str", "vias reached:"), ("var", "vias")),)
    assert all(i.pos != (0, 0) for i in code.instructions)
    assert code.source.endswith("via_then.al")


def test_two_groups_program() -> None:
    code = compile_file(ROOT / "configs/programs/two_groups.al", JOINTS)
    assert code.groups["upper"] == ("j1_waist", "j2_shoulder", "j3_boom")
    assert code.groups["wrist"] == ("j4_wrist_roll", "j5_wrist_pitch", "j6_tool_roll")
    assert code.events == ["upper_done"]
    assert [(i.op, *i.args) for i in code.instructions[:3]] == [
        ("SPROUT", "cobegin.1"), ("SPROUT", "cobegin.3"), ("WAIT",)]
    assert ops(code, 3, 9) == ["PREPARE_MOVE", "START_MOVE", "WAIT", "PRINT", "WAIT",
                               "TERMINATE"]
    k, guard = monitor(code, "boom_guard")
    assert guard.stop == "upper" and guard.every_s == pytest.approx(0.02)
    assert guard.condition == ("bin", ">", ("call", "ABS", (("call", "ERROR", (("joint",
                               "j3_boom"),)),)), ("num", pytest.approx(0.05)))
    assert process(code, "cobegin.1") == [
        ("RUN_ENABLE", k), ("PREPARE_MOVE", 0), ("START_MOVE", 0), ("WAIT",),
        ("PRINT", (("str", "upper group in place"),)), ("SIGNAL", 0),
        ("DISABLE", k), ("WAIT",), ("TERMINATE",)]
    assert code.at(code.labels["cobegin.1"] + 6).pos == (17, 3)     # the branch's END
    assert process(code, guard.conclusion) == [
        ("PRINT", (("str", "boom following error too large"),)), ("WAIT",), ("TERMINATE",)]
    assert [op for op, *_ in process(code, "cobegin.3")] == [
        "PREPARE_MOVE", "START_MOVE", "WAIT", "WAIT_EVENT", "PRINT", "PREPARE_MOVE",
        "START_MOVE", "WAIT", "WAIT", "TERMINATE"]
    assert [m.group for m in code.moves] == ["upper", "wrist", "wrist", "ARM"]


# ---- constructs --------------------------------------------------------------------------

def test_move_with_on_clauses_and_their_monitors() -> None:
    code = compile_(
        "GROUP g = j1_waist, j2_shoulder;\n"
        "MOVE g TO (10 deg, 5 deg) WITH DURATION = 1 s\n"
        "  ON TORQUE(j1_waist) > 20 N*m DO STOP\n"
        "  ON ABS(ERROR(j2_shoulder)) > 2 deg EVERY 10 ms DO BEGIN STOP ARM; PRINT \"e\"; END\n"
        "  ON TIME() > 5 s DO PRINT \"late\";\n")
    assert [(i.op, *i.args) for i in code.instructions[:6]] == [
        ("PREPARE_MOVE", 0), ("WAIT_ENABLE", 0), ("WAIT_ENABLE", 1), ("WAIT_ENABLE", 2),
        ("START_MOVE", 0), ("WAIT",)]
    assert {i.pos for i in code.instructions[:6]} == {(2, 1)}
    torque, error, late = code.monitors
    assert (torque.name, torque.stop, torque.conclusion, torque.every_s) == \
        ("on@3:3", "g", None, None)
    assert torque.condition == ("bin", ">", ("call", "TORQUE", (("joint", "j1_waist"),)),
                                ("num", 20.0))
    assert (error.name, error.stop, error.every_s) == ("on@4:3", "ARM", 0.01)
    assert process(code, error.conclusion) == [("PRINT", (("str", "e"),)), ("WAIT",),
                                               ("TERMINATE",)]
    assert late.stop is None and process(code, late.conclusion)[0] == ("PRINT", (("str",
                                                                                 "late"),))
    # wait-type monitors are not disabled at the block's end: the move's WAIT ends them
    assert ops(code, 6, 8) == ["WAIT", "TERMINATE"]


def test_via_where_then_on_the_goal_and_variables_in_goals() -> None:
    code = compile_(
        "SCALAR x = 0.2 rad;\n"
        "x = THETA(j1_waist) + 5 deg;\n"
        "MOVE j1_waist TO (x) WHERE DURATION = 0.5 s THEN PRINT \"goal\"\n"
        "  VIA (-10 deg) WHERE DURATION = 500 ms THEN STOP;\n")
    (move,) = code.moves
    via, goal = move.vias
    assert move.group == "j1_waist" and move.duration is None
    assert goal.goal == (("var", "x"),) and goal.duration == ("num", 0.5)
    assert via.goal == (("num", pytest.approx(-math.pi / 18)),)
    assert via.duration == ("num", pytest.approx(0.5))
    assert process(code, goal.then)[0] == ("PRINT", (("str", "goal"),))
    assert process(code, via.then)[0] == ("STOP", "j1_waist")       # bare STOP in THEN
    assert code.at(0) .args == ("x", ("bin", "+", ("call", "THETA", (("joint", "j1_waist"),)),
                                      ("num", pytest.approx(math.radians(5)))))


def test_units_are_converted_to_si() -> None:
    code = compile_("SCALAR a = 30 deg, b = 0.5 rad, c = 250 mm, d = 0.3 m, e = 2 s,\n"
                    "  f = 500 ms, g = 20 N*m, h = 20 Nm, i = 15 N, k = 3, l = 2 cm,\n"
                    "  n = 2 * 30 DEG - 10 deg;\n"
                    "PAUSE 500 ms;")
    v = code.variables
    assert v["a"] == math.pi / 6
    assert (v["b"], v["d"], v["e"], v["g"], v["h"], v["i"], v["k"]) == \
        (0.5, 0.3, 2.0, 20.0, 20.0, 15.0, 3.0)
    assert v["c"] == pytest.approx(0.25) and v["f"] == pytest.approx(0.5)
    assert v["l"] == pytest.approx(0.02) and v["n"] == pytest.approx(math.radians(50))
    assert code.at(0).op == "PAUSE" and code.at(0).args == (("num", 0.5),)


def test_velocity_units() -> None:
    code = compile_("SCALAR a = 20 deg/s, b = 0.5 rad/s, c = 3 mm/s, d = 0.1 m/s,\n"
                    "  e = 0.1 m/s / 2;\n"
                    "MONITOR fast: ON ABS(VELOCITY(j1_waist)) > 20 deg/s DO STOP ARM;\n"
                    "MONITOR slow: ON VELOCITY(j3_boom) < 5 mm/s DO STOP ARM;")
    v = code.variables
    assert v["a"] == pytest.approx(math.radians(20)) and v["b"] == 0.5
    assert v["c"] == pytest.approx(0.003) and (v["d"], v["e"]) == (0.1, 0.05)
    assert monitor(code, "fast")[1].condition[3] == ("num", pytest.approx(math.radians(20)))
    with pytest.raises(CompileError, match=r"t.al:1:39: cannot compare an angular velocity "
                                           r"\(ABS\(VELOCITY\(j1_waist\)\)\) with a linear "
                                           r"velocity \(3 mm/s\)"):
        compile_("MONITOR m: ON ABS(VELOCITY(j1_waist)) > 3 mm/s DO STOP ARM;")


def test_cobegin_branches_are_processes() -> None:
    code = compile_("EVENT e;\nCOBEGIN\n  SIGNAL e;\n  BEGIN WAIT e; PRINT 1; END;\nCOEND;\n")
    assert [(i.op, *i.args, i.pos) for i in code.instructions[:3]] == [
        ("SPROUT", "cobegin.1", (3, 3)), ("SPROUT", "cobegin.2", (4, 3)), ("WAIT", (5, 1))]
    assert process(code, "cobegin.1") == [("SIGNAL", 0), ("WAIT",), ("TERMINATE",)]
    assert process(code, "cobegin.2") == [("WAIT_EVENT", 0), ("PRINT", (("num", 1.0),)),
                                          ("WAIT",), ("TERMINATE",)]
    assert code.at(code.labels["cobegin.2"] + 2).pos == (4, 26)     # its END


def test_if_without_else_and_while() -> None:
    code = compile_("SCALAR n = 0;\nIF n > 1 THEN n = 0;\nWHILE n < 3 AND NOT n == 2 DO "
                    "n = n + 1;\n")
    assert ops(code) == ["JUMP_IF_NOT", "ASSIGN", "JUMP_IF_NOT", "ASSIGN", "JUMP", "WAIT",
                         "TERMINATE"]
    assert code.labels[code.at(0).args[1]] == 2
    assert code.labels[code.at(2).args[1]] == 5 and code.labels[code.at(4).args[0]] == 2
    assert code.at(2).args[0] == ("bin", "AND", ("bin", "<", ("var", "n"), ("num", 3.0)),
                                  ("not", ("bin", "==", ("var", "n"), ("num", 2.0))))


def test_monitors_are_disabled_at_the_end_of_their_block() -> None:
    code = compile_(
        "MONITOR outer: ON THETA(j1_waist) > 1 rad DO STOP ARM;\n"
        "ENABLE outer;\n"
        "BEGIN\n"
        "  MONITOR inner: ON TIME() > 9 s EVERY 0.5 s DO PRINT \"nine\";\n"
        "  ENABLE inner;\n"
        "  PAUSE 1 s;\n"
        "END;\n"
        "DISABLE outer;\n")
    ko, outer = monitor(code, "outer")
    ki, inner = monitor(code, "inner")
    assert (outer.stop, outer.conclusion, outer.pos) == ("ARM", None, (1, 1))
    assert (inner.stop, inner.every_s) == (None, 0.5)
    assert [(i.op, *i.args, i.pos) for i in code.instructions[:9]] == [
        ("RUN_ENABLE", ko, (2, 1)), ("RUN_ENABLE", ki, (5, 3)), ("PAUSE", ("num", 1.0), (6, 3)),
        ("DISABLE", ki, (7, 1)), ("WAIT", (7, 1)),              # the inner block's END
        ("DISABLE", ko, (8, 1)),                                # the statement
        ("DISABLE", ko, (8, 14)), ("WAIT", (8, 14)), ("TERMINATE", (8, 14))]  # program end


def test_names_and_keywords_are_case_insensitive_and_comments() -> None:
    code = compile_("comment an AL comment; group Pair = J1_WAIST, j2_Shoulder;\n"
                    "-- a line comment\n"
                    "Move pair To (1 DEG, 2 deg) With Duration = 1 S; stop PAIR;")
    assert code.groups["Pair"] == ("j1_waist", "j2_shoulder")
    assert code.moves[0].group == "Pair"
    assert [(i.op, *i.args) for i in code.instructions if i.op == "STOP"] == [("STOP", "Pair")]
    assert code.moves[0].pos == (3, 1)


def test_disassembly_of_a_small_program() -> None:
    code = compile_("MOVE j3_boom TO (200 mm) WITH DURATION = 1 s ON TORQUE(j3_boom) > 80 N "
                    "DO STOP;")
    assert disassemble(code) == "\n".join([
        "   0  PREPARE_MOVE move#0 j3_boom (1 vias)    ; 1:1",
        "   1  WAIT_ENABLE  monitor#0 on@1:46    ; 1:1",
        "   2  START_MOVE   move#0 j3_boom (1 vias)    ; 1:1",
        "   3  WAIT    ; 1:1",
        "   4  WAIT    ; 1:79",
        "   5  TERMINATE    ; 1:79"])


def test_parse_gives_the_syntax_tree() -> None:
    program = parse("PAUSE 2 s;", "p.al")
    (stmt,) = program.body
    assert type(stmt).__name__ == "Pause" and stmt.pos == (1, 1)
    assert (stmt.seconds.value, stmt.seconds.unit, stmt.seconds.text) == (2.0, "s", "2 s")


# ---- errors ------------------------------------------------------------------------------

MOVE1 = "MOVE j1_waist TO (1 deg) WITH DURATION = 1 s"
ERRORS = [
    # syntax
    (f"{MOVE1}\nPRINT 1;", 2, 1, "expected ';' after '1 s', got 'PRINT'"),
    ("PRINT 1", 1, 8, "expected ';' after '1', got end of program"),
    ("MOVE j1_waist (1 deg) WITH DURATION = 1 s;", 1, 15, "unexpected '(', expected TO"),
    ("MOVE j1_waist TO (30 degs) WITH DURATION = 1 s;", 1, 22,
     "unknown unit 'degs' (the units are deg, rad, mm, cm, m, ms, s, sec, N*m, Nm, N)"),
    ("PRINT 1 @ 2;", 1, 9, "unexpected character '@'"),
    ('PRINT "abc;', 1, 7, "unterminated string"),
    ("BEGIN PRINT 1;", 1, 15, "unexpected end of program, expected END"),
    ("COBEGIN PRINT 1;", 1, 17, "unexpected end of program, expected COEND"),
    ("IF 1 < 2 THEN PRINT 1 ELSE;", 1, 27, "expected a statement, got ';'"),
    ("SCALAR x;\nx = ;", 2, 5, "expected an expression, got ';'"),
    # names
    ("MOVE foo TO (1 deg) WITH DURATION = 1 s;", 1, 6, "unknown joint or group 'foo'"),
    ("WAIT e;", 1, 6, "unknown event 'e'"),
    ("x = 1;", 1, 1, "unknown variable 'x'"),
    ("ENABLE m;", 1, 8, "unknown monitor 'm'"),
    ("PRINT THETA(j9);", 1, 13, "unknown joint 'j9'"),
    ("PRINT THETA(ARM);", 1, 13, "'ARM' is a group, not a joint"),
    ("PRINT j1_waist;", 1, 7, "'j1_waist' is a joint, not a variable; THETA(j1_waist) is its "
                              "position"),
    ("PRINT FOO(1);", 1, 7, "unknown function 'FOO' (the functions are THETA, VELOCITY, "
                            "TORQUE, ERROR, TIME, SIGNALS, ABS, MIN, MAX, FRAME, ROT, "
                            "VECTOR, INV, POS, ORIENT, NORM, FORCE, MOMENT, GRIP, "
                            "OPENING)"),
    ("EVENT e;\nEVENT e;", 2, 7, "'e' is already declared as an event at 1:7"),
    ("SCALAR j1_waist;", 1, 8, "'j1_waist' is already declared as a joint of the robot"),
    ("GROUP arm = j1_waist;", 1, 7, "'arm' is already declared as the group of all the "
                                    "robot's joints"),
    ("SCALAR end;", 1, 8, "'end' is a keyword, not a name"),
    ("GROUP g = j1_waist, j1_waist;", 1, 21, "j1_waist is in GROUP g twice"),
    # goals
    ("MOVE ARM TO (1 deg, 2 deg) WITH DURATION = 1 s;", 1, 13,
     "group ARM has 6 joints (j1_waist, j2_shoulder, j3_boom, j4_wrist_roll, j5_wrist_pitch, "
     "j6_tool_roll), but the goal gives 2 coordinates"),
    (f"MOVE ARM TO {ZERO6} VIA (0 deg) WITH DURATION = 1 s;", 1, 60,
     "group ARM has 6 joints (j1_waist, j2_shoulder, j3_boom, j4_wrist_roll, j5_wrist_pitch, "
     "j6_tool_roll), but the via gives 1 coordinate"),
    ("MOVE j3_boom TO (30 deg) WITH DURATION = 1 s;", 1, 18,
     "30 deg given for prismatic joint j3_boom, which needs a length"),
    ("MOVE j2_shoulder TO (0.3 m) WITH DURATION = 1 s;", 1, 22,
     "0.3 m given for revolute joint j2_shoulder, which needs an angle"),
    ("MOVE j1_waist TO (0.3) WITH DURATION = 1 s;", 1, 19,
     "0.3 (a dimensionless number) given for revolute joint j1_waist, which needs an angle"),
    ("MOVE j2_shoulder TO (120 deg) WITH DURATION = 1 s;", 1, 22,
     "j2_shoulder goal 120 deg is beyond its limit 80.21 deg (1.4 rad)"),
    ("MOVE j2_shoulder TO (0 deg) VIA (-90 deg) WITH DURATION = 1 s;", 1, 34,
     "j2_shoulder via -90 deg is beyond its limit -80.21 deg (-1.4 rad)"),
    ("MOVE j3_boom TO (700 mm) WITH DURATION = 1 s;", 1, 18,
     "j3_boom goal 700 mm is beyond its limit 600 mm (0.6 m)"),
    ("MOVE j3_boom TO (-0.1 m) WITH DURATION = 1 s;", 1, 18,
     "j3_boom goal -0.1 m is beyond its limit 0 m"),
    # durations
    ("MOVE j3_boom TO (0.3 m);", 1, 1, "a move needs a DURATION (WITH DURATION = t, or WHERE "
                                       "DURATION = t for each of its segments)"),
    ("MOVE j3_boom TO (0.3 m) VIA (0.2 m) WHERE DURATION = 1 s;", 1, 17,
     "this segment has no WHERE DURATION and the move no WITH DURATION to share out"),
    ("MOVE j1_waist TO (1 deg) WITH DURATION = 1 m;", 1, 42,
     "a DURATION must be a time, got a length (1 m)"),
    ("MOVE j1_waist TO (1 deg) WITH DURATION = 0 s;", 1, 42,
     "a DURATION must be positive, got 0 s"),
    (f"{MOVE1} WITH DURATION = 2 s;", 1, 46, "WITH DURATION is given twice"),
    ("MOVE j3_boom TO (0.3 m) VIA (0.2 m) WHERE DURATION = 1 s WITH DURATION = 3 s WHERE", 1,
     78, "expected ';' after '3 s', got 'WHERE'"),
    ("MOVE j3_boom TO (0.3 m) WHERE DURATION = 1 s VIA (0.2 m) WHERE DURATION = 1 s "
     "WITH DURATION = 3 s;", 1, 79,
     "the segments' WHERE DURATIONs add up to 2 s, but WITH DURATION is 3 s"),
    ("PAUSE 3 m;", 1, 7, "a PAUSE must be a time, got a length (3 m)"),
    # dimensions in expressions and monitors
    ("MONITOR m: ON TORQUE(j3_boom) > 20 N*m DO STOP ARM;", 1, 31,
     "cannot compare a force (TORQUE(j3_boom)) with a torque (20 N*m)"),
    (f"{MOVE1} ON TORQUE(j2_shoulder) > 20 N DO STOP;", 1, 69,
     "cannot compare a torque (TORQUE(j2_shoulder)) with a force (20 N)"),
    ("PRINT 1 deg + 1 m;", 1, 13, "cannot add an angle (1 deg) and a length (1 m)"),
    ("PRINT THETA(j3_boom) - 1 deg;", 1, 22,
     "cannot subtract an angle (1 deg) from a length (THETA(j3_boom))"),
    ("IF THETA(j1_waist) THEN PRINT 1;", 1, 4, "a condition must be a comparison or a "
     "dimensionless number, got an angle (THETA(j1_waist))"),
    ("SCALAR x = 1 deg;\nx = 2 m;", 2, 5,
     "x holds an angle (its first value), so it cannot be given a length (2 m)"),
    ("SCALAR x = THETA(j1_waist);", 1, 12, "the value of SCALAR x must be a constant (it is "
     "set before the program runs); assign x = THETA(j1_waist) in a statement instead"),
    ("SCALAR t = 1 s;\nMONITOR m: ON TIME() > 2 s EVERY t DO STOP ARM;", 2, 34,
     "EVERY needs a constant time, not t"),
    ("MONITOR m: ON TIME() > 2 s EVERY 2 deg DO STOP ARM;", 1, 34,
     "an EVERY interval must be a time, got an angle (2 deg)"),
    ("PRINT MIN(1 s, 1 m);", 1, 7, "MIN of a time (1 s) and a length (1 m)"),
    ("PRINT 1 / 0;", 1, 9, "division by zero"),
    # STOP
    ("STOP;", 1, 1, "STOP needs a group here (a bare STOP only means the move's own group "
                    "inside a move's ON or THEN clause)"),
]


@pytest.mark.parametrize(("text", "line", "column", "reason"), ERRORS)
def test_compile_errors(text: str, line: int, column: int, reason: str) -> None:
    with pytest.raises(CompileError) as info:
        compile_(text)
    err = info.value
    assert isinstance(err, ValueError)
    assert str(err) == f"t.al:{line}:{column}: {reason}"
    assert (err.source, err.line, err.column, err.reason) == ("t.al", line, column, reason)


def test_a_file_error_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.al"
    path.write_text("PAUSE 1 s;\nMOVE j1_waist TO (1 deg);\n")
    with pytest.raises(CompileError, match=rf"^{path}:2:1: a move needs a DURATION"):
        compile_file(path, JOINTS)
