"""Frames in the motion language (issue 12): FRAME, VECTOR and ROT values, MOVE to a frame
with APPROACH and DEPARTURE, a frame shifted between two moves moving the second one's path,
the frame word of the location segments on the wire, and refusals that name the frame."""

from __future__ import annotations

import numpy as np
import pytest

from hal_hil.config import load_robot_config
from hal_hil.decode import decode_file
from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.frames import Frame, rot
from hal_hil.kinematics import ArmKinematics
from hal_hil.language import CompileError, compile_program
from hal_hil.motion import STARTED, TERMINATED, MotionRuntime
from hal_hil.runtime.code import disassemble
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.program import ProgramRuntime
from tests.test_host import robot_yaml

JOINTS = load_robot_config(CONFIGS / "robot.yaml").joints
KIN = ArmKinematics(CONFIGS / "stanford_arm.xml", [j.name for j in JOINTS])
DOWN = "ROT(Y, 90 deg)"  # the tool (its site's x) pointing down
# first the wrist pitched down (a move from the straight-out start to a downward frame in one
# spline would swing the pitch past its limit: prepare move refuses that, see the last test)
READY = "MOVE ARM TO (0 deg, 0 deg, 150 mm, 0 deg, 80 deg, 0 deg) WITH DURATION = 1 s;"


def compile_(text: str):
    return compile_program(text, "t.al", JOINTS)


def run(text: str, robot=CONFIGS / "robot.yaml", candump=None):
    lines: list[str] = []
    with EmbeddedRobot(robot, CONFIGS / "stanford_arm.yaml", candump=candump) as r, \
            MotionRuntime.running(r.master) as rt:
        pr = ProgramRuntime(compile_(text), rt, out=lines.append)
        pr.run(timeout_s=60)
        q = rt.positions()
    return pr, [x for x in lines if not x.startswith("[")], q


def test_frame_values_compute_as_al_frames():
    text = f"""FRAME f = FRAME({DOWN}, VECTOR(900, 0, 450) mm), g;
    VECTOR v = VECTOR(0, 100, 0) mm;
    ROT r = ROT(Z, 90 deg);
    g = f * FRAME(r, VECTOR(0, 0, 10) mm);
    PRINT f;  PRINT f + v;  PRINT f * VECTOR(0, 0, 10) mm;  PRINT NORM(v);
    PRINT INV(f) * f;  PRINT POS(g);  PRINT r * VECTOR(1, 0, 0);  PRINT 2 * v / 4;
    PRINT ORIENT(g) * VECTOR(0, 1, 0);"""
    pr, prints, _ = run(text)
    assert prints == [
        "FRAME(ROT((0, 1, 0), 1.5708), (0.9, 0, 0.45))",
        "FRAME(ROT((0, 1, 0), 1.5708), (0.9, 0.1, 0.45))",
        "(0.91, 0, 0.45)",  # the tool's z is the world's x when it points down
        "0.1",
        "FRAME(ROT((0, 0, 1), 0), (0, 0, 0))",
        "(0.91, 0, 0.45)",
        "(6.12323e-17, 1, 0)",
        "(0, 0.05, 0)",
        "(-6.12323e-17, 6.12323e-17, 1)",  # RotY(90) RotZ(90) takes y to z
    ], prints
    assert not pr.failures


@pytest.mark.parametrize(("text", "where", "reason"), [
    ("FRAME f; f = 1;", (1, 14), "f holds a frame, so it cannot be given a dimensionless "
                                 "number (1)"),
    ("SCALAR x = 1; FRAME f; x = f;", (1, 28), "x holds a number, so it cannot be given a "
                                               "frame (f)"),
    ("VECTOR v = VECTOR(1 m, 2, 3);", (1, 12), "a VECTOR's components must have one "
     "dimension: 1 m is a length, 2 is a dimensionless number, 3 is a dimensionless number"),
    ("VECTOR v = VECTOR(1, 2, 3) mm; v = VECTOR(1, 2, 3);", (1, 36),
     "v holds a vector of lengths (its first value), so it cannot be given a vector "
     "(VECTOR(1, 2, 3))"),
    ("ROT r = ROT(Z, 1 m);", (1, 16), "ROT's angle must be an angle, got a length (1 m)"),
    ("FRAME f = FRAME(ROT(Z, 1 deg), VECTOR(1, 2, 3));", (1, 32),
     "a frame's position is a vector of lengths, got a vector (VECTOR(1, 2, 3))"),
    ("FRAME f; PRINT f < f;", (1, 18), "cannot compute a frame (f) < a frame (f)"),
    ("FRAME f; IF f THEN PRINT 1;", (1, 13), "a condition must be a number, got a frame (f)"),
    ("FRAME f; VECTOR v = VECTOR(1, 2, 3); PRINT f * v;", (1, 46),
     "a frame maps a point (a vector of lengths): a frame (f) * a vector (v)"),
    ("FRAME f; MOVE j1_waist TO f WITH DURATION = 1 s;", (1, 15),
     "a move to a frame moves the whole arm (ARM: the tool's pose takes every joint), not "
     "j1_waist"),
    ("FRAME f; MOVE ARM TO f VIA (1 deg, 1 deg, 1 mm, 1 deg, 1 deg, 1 deg) "
     "WITH DURATION = 1 s;", (1, 28), "a via of a move to a frame must be a frame, got 6 "
                                      "coordinates"),
    ("FRAME f; MOVE ARM TO (0 deg, 0 deg, 0 mm, 0 deg, 0 deg, 0 deg) VIA f "
     "WITH DURATION = 1 s;", (1, 68), "a frame via needs a move TO a frame (this move's goal "
                                      "gives joint coordinates)"),
    ("MOVE ARM TO (0 deg, 0 deg, 0 mm, 0 deg, 0 deg, 0 deg) WITH APPROACH = 1 mm "
     "WITH DURATION = 1 s;", (1, 55), "WITH APPROACH needs a move TO a frame (it is a "
                                      "distance along the tool axis)"),
    ("FRAME f; MOVE ARM TO f WITH APPROACH = 1 s WITH DURATION = 1 s;", (1, 40),
     "an APPROACH is a distance, got a time (1 s)"),
    ("FRAME f; MOVE ARM TO f WITH APPROACH = 0 mm WITH DURATION = 1 s;", (1, 40),
     "an APPROACH must be positive, got 0 mm"),
    ("FRAME f; MOVE ARM TO f WITH DEPARTURE = 1 mm WITH DEPARTURE = 2 mm "
     "WITH DURATION = 1 s;", (1, 46), "WITH DEPARTURE is given twice"),
    ("FRAME f; MOVE ARM TO f WITH APPROACH = 1 cm WHERE DURATION = 1 s;", (1, 22),
     "this segment has no WHERE DURATION and the move no WITH DURATION to share out"),
    ("SCALAR x = FRAME(ROT(Z, 1 deg), VECTOR(1, 2, 3) mm);", (1, 12),
     "the value of SCALAR x must be a number, got a frame (FRAME(ROT(Z, 1 deg), "
     "VECTOR(1, 2, 3) mm))"),
    ("FRAME f; PRINT THETA(j1_waist) + f;", (1, 32), "cannot compute an angle "
     "(THETA(j1_waist)) + a frame (f)"),
    ("SCALAR frame;", (1, 8), "'frame' is a keyword, not a name"),
])
def test_frame_programs_the_compiler_refuses(text, where, reason):
    with pytest.raises(CompileError) as e:
        compile_(text)
    assert (e.value.line, e.value.column, e.value.reason) == (*where, reason)


def test_a_move_to_frames_compiles_to_a_move_the_disassembly_names():
    code = compile_(f"""FRAME place = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    MOVE ARM TO place WITH APPROACH = 50 mm WHERE DURATION = 0.5 s WITH DEPARTURE = 3 cm
      VIA (place + VECTOR(0, 50, 0) mm) WITH DURATION = 2 s;""")
    (spec,) = code.moves
    assert spec.to_frames and code.frames == ["place", "place + VECTOR(0, 50, 0) mm"]
    assert [v.frame for v in spec.vias] == [2, 1]
    assert [type(s).__name__ for s in spec.segments()] == [
        "DeproachSpec", "ViaSpec", "ViaSpec", "DeproachSpec"]
    assert "PREPARE_MOVE move#0 ARM to frames (2 vias, departure, approach)" in \
        disassemble(code)


def test_a_move_to_a_frame_ends_at_the_frame_coming_in_along_the_tool_axis():
    goal = Frame(rot("Y", np.pi / 2), np.array([0.9, 0.0, 0.45]))
    pr, _, q = run(f"""{READY} FRAME place = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    MOVE ARM TO place WITH APPROACH = 50 mm WHERE DURATION = 1.2 s WITH DURATION = 3 s;""")
    _, r = pr.history
    assert set(r.device.status().values()) == {STARTED | TERMINATED}
    assert KIN.forward(q).close_to(goal, pos_tol=5e-4, rot_tol=2e-3)
    # the via before the goal is the approach: 50 mm back along the tool axis (above it)
    vias = r.move.go.vias
    assert len(vias) == 2 and [v.frame for v in vias] == [1, 1]
    above = KIN.forward(vias[0].positions)
    assert above.close_to(goal.along((1, 0, 0), -0.05), pos_tol=1e-9, rot_tol=1e-9)
    assert r.via_times == pytest.approx([1.8, 3.0])  # the approach took its own 1.2 s


def test_a_frame_shifted_between_two_moves_moves_the_second_path():
    """Issue 12's Done-when: a program that shifts a frame between two moves gets a path
    through the shifted frame (prepare move solves it when the program reaches the move)."""
    text = f"""FRAME place = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    FRAME pass = FRAME({DOWN}, VECTOR(850, 50, 500) mm);
    MOVE ARM TO place WITH DURATION = 2 s;
    pass = pass + VECTOR(0, 100, 0) mm;  place = place + VECTOR(0, 150, 0) mm;
    MOVE ARM TO place VIA pass THEN PRINT "via", POS(pass) WITH DURATION = 2 s;"""
    pr, prints, q = run(text)
    first, second = pr.history
    shifted_via = Frame(rot("Y", np.pi / 2), np.array([0.85, 0.15, 0.5]))
    shifted_goal = Frame(rot("Y", np.pi / 2), np.array([0.9, 0.15, 0.45]))
    via_q = second.move.go.vias[0].positions
    assert KIN.forward(via_q).close_to(shifted_via, pos_tol=1e-9, rot_tol=1e-9)
    assert KIN.forward(q).close_to(shifted_goal, pos_tol=5e-4, rot_tol=2e-3)
    assert prints == ["via (0.85, 0.15, 0.5)"]
    # the first move went to the frame as it was
    assert KIN.forward(first.move.go.vias[-1].positions).close_to(
        Frame(rot("Y", np.pi / 2), np.array([0.9, 0.0, 0.45])), pos_tol=1e-9, rot_tol=1e-9)


def test_in_segment_mode_the_location_segments_carry_the_frame_ids(tmp_path):
    log = tmp_path / "frames.log"
    pr, _, _ = run(f"""{READY} FRAME place = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    FRAME pass = FRAME({DOWN}, VECTOR(850, 50, 500) mm);
    MOVE ARM TO place VIA pass WITH APPROACH = 40 mm WITH DURATION = 3 s;""",
                   robot_yaml(tmp_path, "segments"), candump=log)
    assert set(pr.history[-1].device.status().values()) == {STARTED | TERMINATED}
    tables = [e.text for e in decode_file(log)
              if "location segments" in e.text]
    assert len(tables) == 6  # one table per joint
    assert all("(3 location segments: 1000 ms THEN 1 frame 2; 1000 ms THEN 2 "
                "frame 1; 1000 ms THEN 3 frame 1)" in t for t in tables), tables[0]


def test_an_unreachable_constant_frame_is_refused_before_anything_moves():
    text = f"""MOVE ARM TO (0.2 rad, 0 rad, 0.1 m, 0 rad, 0 rad, 0 rad) WITH DURATION = 1 s;
    FRAME far = FRAME({DOWN}, VECTOR(2500, 0, 450) mm);
    MOVE ARM TO far WITH DURATION = 1 s;"""
    with EmbeddedRobot(CONFIGS / "robot.yaml", CONFIGS / "stanford_arm.yaml") as r, \
            MotionRuntime.running(r.master) as rt:
        with pytest.raises(ProgramError) as e:
            ProgramRuntime(compile_(text), rt)
        assert not r.master.was_enabled  # nothing moved: no drive was enabled
    assert str(e.value).startswith("t.al:3:17: far: j3_boom would need ")
    assert str(e.value).endswith("beyond its limit 0.6 m")


def test_a_frame_unreachable_when_the_move_runs_stops_the_program_there():
    """A frame known only at run time is solved by prepare move: refused with the move's
    place and the frame's name before that move starts; the approach is named as such."""
    text = f"""FRAME low = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    low = low + VECTOR(2000, 0, 0) mm;
    MOVE ARM TO low WITH APPROACH = 30 mm WITH DURATION = 1 s;"""
    with pytest.raises(ProgramError, match=r"^t\.al:3:5: approach of low: j3_boom would "
                                           r"need .* beyond its limit 0.6 m$"):
        run(text)


def test_a_path_to_a_frame_that_would_swing_a_joint_past_its_limit_is_refused():
    """A quick approach after a slow traverse: the spline through the approach point swings
    the wrist pitch past its limit, and prepare move refuses it, naming the joint, before the
    move starts."""
    with pytest.raises(ProgramError, match=r"^t\.al:2:5: joint j5_wrist_pitch, segment 0: "
                                           r"reaches 1\.\d+, above L2 = 1\.8$"):
        run(f"""{READY} FRAME place = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    MOVE ARM TO place WITH APPROACH = 50 mm WHERE DURATION = 0.3 s WITH DURATION = 3 s;""")


def test_a_frame_affixed_to_another_moves_with_it_until_unfixed():
    _, prints, _ = run("""FRAME table = FRAME(ROT(Z, 0 deg), VECTOR(1, 0, 0) m), cup;
    cup = table * FRAME(ROT(Z, 90 deg), VECTOR(0, 0.1, 0) m);
    AFFIX cup TO table;
    table = table + VECTOR(0, 0, 0.5) m;      -- the table moves: the cup with it
    PRINT POS(cup);
    UNFIX cup;
    table = table + VECTOR(1, 0, 0) m;        -- the cup stays
    PRINT POS(cup);
    AFFIX cup TO table;
    cup = FRAME(ROT(Z, 0 deg), VECTOR(0, 0, 0) m);   -- an assignment ends the affixment
    table = table + VECTOR(1, 0, 0) m;
    PRINT POS(cup);""")
    assert prints == ["(1, 0.1, 0.5)", "(1, 0.1, 0.5)", "(0, 0, 0)"]


@pytest.mark.parametrize(("text", "reason"), [
    ("VECTOR v; FRAME f; AFFIX v TO f;", "only a FRAME can be affixed: v holds a vector"),
    ("FRAME f; AFFIX f TO f;", "f cannot be affixed to itself"),
    ("FRAME f; SCALAR x; AFFIX f TO x;", "a frame is affixed to a FRAME or to the hand, not "
                                         "to x"),
    ("FRAME f; AFFIX f TO hand;", "unknown variable 'hand'"),
])
def test_affixments_the_compiler_refuses(text, reason):
    with pytest.raises(CompileError) as e:
        compile_(text)
    assert e.value.reason == reason


def test_affixing_in_a_circle_stops_the_program_naming_the_place():
    with pytest.raises(ProgramError, match=r"^t\.al:2:5: AFFIX b TO a: a is carried by b$"):
        run("""FRAME a, b; AFFIX a TO b;
    AFFIX b TO a;""")


def _planned_deviation(go, a, b, steps: int = 40) -> float:
    """The planned tool path's largest distance from the segment a-b (dense samples)."""
    from hal_hil.trajectory import location_tables
    tables = location_tables(go)
    worst = 0.0
    for seg in range(len(go.vias)):
        for s in np.linspace(0.0, 1.0, steps):
            p = KIN.forward([float(t[seg].position(s)) for t in tables]).position
            ab = b - a
            t = min(1.0, max(0.0, float((p - a) @ ab) / float(ab @ ab)))
            worst = max(worst, float(np.linalg.norm(p - (a + ab * t))))
    return worst


def test_a_straight_move_keeps_the_tool_on_the_line_by_adding_vias():
    text = f"""{READY}
    FRAME a = FRAME({DOWN}, VECTOR(900, -100, 450) mm), b = a + VECTOR(0, 300, 0) mm;
    MOVE ARM TO a WITH DURATION = 1.5 s;
    MOVE ARM TO b THEN PRINT "at b" WITH STRAIGHT = 2 mm WITH DURATION = 2 s;
    MOVE ARM TO a WITH DURATION = 2 s;"""
    pr, prints, _ = run(text)
    _, _, straight, curved = pr.history
    a, b = np.array([0.9, -0.1, 0.45]), np.array([0.9, 0.2, 0.45])
    go = straight.move.go
    assert len(go.vias) > 1  # vias were added
    assert [v.frame for v in go.vias][-1] == 2 and set(v.frame for v in go.vias[:-1]) == {0}
    assert sum(v.duration_ms for v in go.vias) == 2000
    assert _planned_deviation(go, a, b) < 0.002 + 1e-4  # (checked at quarter points)
    # the same segment without STRAIGHT (back from b to a) bows further than that (12 mm)
    assert _planned_deviation(curved.move.go, b, a) > 0.008
    assert prints == ["at b"] and straight.thens[-1] is not None
    assert set(straight.device.status().values()) == {STARTED | TERMINATED}


@pytest.mark.parametrize(("text", "reason"), [
    ("MOVE ARM TO (0 deg, 0 deg, 0 mm, 0 deg, 0 deg, 0 deg) WITH STRAIGHT = 1 mm "
     "WITH DURATION = 1 s;", "WITH STRAIGHT needs a move TO a frame (it keeps the tool on the "
                             "line between frames)"),
    ("FRAME f; MOVE ARM TO f WITH STRAIGHT = 1 s WITH DURATION = 1 s;",
     "a STRAIGHT deviation is a positive length, got 1 s"),
    ("FRAME f; MOVE ARM TO f WITH STRAIGHT = 1 mm WITH STRAIGHT = 2 mm WITH DURATION = 1 s;",
     "WITH STRAIGHT is given twice"),
])
def test_straight_moves_the_compiler_refuses(text, reason):
    with pytest.raises(CompileError) as e:
        compile_(text)
    assert e.value.reason == reason


def test_a_line_the_arm_cannot_follow_closely_enough_is_refused_naming_the_frame():
    with pytest.raises(ProgramError, match=r"^t\.al:4:5: b: the tool cannot keep within "
                                           r"0\.001 mm of the straight line there"):
        run(f"""{READY}
    FRAME a = FRAME({DOWN}, VECTOR(900, -100, 450) mm), b = a + VECTOR(0, 300, 0) mm;
    MOVE ARM TO a WITH DURATION = 1.5 s;
    MOVE ARM TO b WITH STRAIGHT = 0.001 mm WITH DURATION = 2 s;""")


@pytest.mark.parametrize("clause", ["WITH APPROACH = d", "WITH DEPARTURE = d",
                                    "WITH APPROACH = d WITH STRAIGHT = 1 mm"])
def test_a_deproach_that_is_zero_when_the_move_runs_is_refused(clause):
    """(A zero distance would drop a segment that has its own time and THEN position.)"""
    with pytest.raises(ProgramError, match=r"^t\.al:4:5: (an APPROACH|a DEPARTURE) must be "
                                           r"positive, got 0 m$"):
        run(f"""{READY}
    SCALAR d = 0 mm;
    FRAME place = FRAME({DOWN}, VECTOR(900, 0, 450) mm);
    MOVE ARM TO place {clause} WITH DURATION = 2 s;""")


def test_what_counts_as_a_constant_frame_before_the_program_runs():
    """Only a frame the program never changes is checked before it runs: a variable assigned
    by a statement, or changed later, waits for prepare move (these programs run, their first
    moves reachable); a frame changed in a loop is not taken for a constant either."""
    _, prints, _ = run(f"""{READY}
    SCALAR x = 900;
    FRAME f = FRAME({DOWN}, VECTOR(x, 0, 450) mm), g = f;
    MOVE ARM TO f WITH DURATION = 1.5 s;
    x = 2500;                                   -- f stays as it was made
    WHILE NORM(POS(g) - POS(f)) < 50 mm DO g = g + VECTOR(0, 10, 0) mm;
    MOVE ARM TO g WITH DURATION = 1 s;
    PRINT POS(g);""")
    assert prints == ["(0.9, 0.05, 0.45)"]
