"""Programs on the embedded arm (virtual time), built with the Python API (hal_hil.runtime.code):
THEN code at its via in CSP and in segment mode, two devices at once, a busy joint refused,
COBEGIN with three branches, a monitor already true at enable, a via variable changed after
the code was built, deadlock and TERMINATE errors naming the place."""

from __future__ import annotations

import pytest

from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.motion import STARTED, STOPPED, TERMINATED, MotionRuntime
from hal_hil.runtime.code import Builder, MonitorSpec, MoveSpec, ViaSpec
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.program import ProgramRuntime
from tests.test_host import robot_yaml

NAMES = ("j1_waist", "j2_shoulder", "j3_boom", "j4_wrist_roll", "j5_wrist_pitch", "j6_tool_roll")
HOME = (0.0, 0.0, 0.3, 0.0, 0.0, 0.0)


def num(x: float) -> tuple:
    return ("num", x)


def theta(j: str) -> tuple:
    return ("call", "THETA", (("joint", j),))


def builder() -> Builder:
    b = Builder("test.al")
    b.group("ARM", NAMES)
    b.group("upper", NAMES[:3])
    b.group("wrist", NAMES[3:])
    return b


def goal(*offsets: float, base=HOME) -> tuple:
    return tuple(num(q + o) for q, o in zip(base[:len(offsets)], offsets, strict=True))


def move_and_wait(b: Builder, spec: MoveSpec, monitors=()) -> int:
    m = b.move(spec)
    b.emit("PREPARE_MOVE", m, pos=(m + 1, 1))
    for k in monitors:
        b.emit("WAIT_ENABLE", k)
    b.emit("START_MOVE", m, pos=(m + 1, 1))
    b.emit("WAIT")
    return m


def end(b: Builder) -> None:
    b.emit("WAIT")
    b.emit("TERMINATE")


def then_block(b: Builder, name: str, text: str) -> str:
    b.label(name)
    b.emit("PRINT", (("str", text), ("call", "TIME", ())))
    end(b)
    return name


def run(code, robot_config=CONFIGS / "robot.yaml") -> tuple[ProgramRuntime, list[str]]:
    lines: list[str] = []
    with EmbeddedRobot(robot_config) as robot, MotionRuntime.running(robot.master) as rt:
        pr = ProgramRuntime(code, rt, out=lines.append)
        pr.run(timeout_s=60)
    return pr, lines


@pytest.mark.parametrize("mode", ["csp", "segments"])
def test_then_code_runs_within_one_sync_of_its_via(tmp_path, mode):
    b = builder()
    spec = MoveSpec("ARM", (ViaSpec(goal(0.2, 0.1, 0.05, 0.2, 0.1, 0.2), num(0.6), "t1"),
                            ViaSpec(goal(0.3, 0.2, 0.0, 0.3, -0.1, 0.3), num(0.5), "t2"),
                            ViaSpec(goal(0.1, 0.1, 0.02, 0.1, 0.0, 0.1), num(0.5), None)))
    move_and_wait(b, spec)
    b.emit("PRINT", (("str", "after"),))
    end(b)
    then_block(b, "t1", "via 1")
    then_block(b, "t2", "via 2")
    pr, lines = run(b.build(), robot_yaml(tmp_path, mode))
    (r,) = pr.history
    period = pr.period_s
    assert sorted(r.then_at) == [0, 1]  # no THEN code at the goal, none run
    for i, at in r.then_at.items():
        via = r.started_at + r.via_times[i]
        # CSP: the host's own time of the via; segments: the drive's report, seen at the
        # next SYNC
        assert 0 <= at - via <= period * (1 if mode == "csp" else 2) + 1e-9, (i, at, via)
    assert r.device.status() == dict.fromkeys(NAMES, STARTED | TERMINATED)
    prints = [x for x in lines if not x.startswith("[")]
    assert [p.split()[0:2] for p in prints] == [["via", "1"], ["via", "2"], ["after"]]


def test_two_devices_at_once_and_a_busy_joint_refused():
    b = builder()
    m_up = b.move(MoveSpec("upper", (ViaSpec(goal(0.2, 0.1, 0.05)[:3], num(1.0)),)))
    m_wr = b.move(MoveSpec("wrist", (ViaSpec(goal(0, 0, 0, 0.3, 0.2, 0.3)[3:], num(1.0)),)))
    m_bad = b.move(MoveSpec("j2_shoulder", (ViaSpec((num(0.0),), num(0.5)),)))
    for m in (m_up, m_wr):
        b.emit("PREPARE_MOVE", m)
        b.emit("START_MOVE", m)
    b.emit("PREPARE_MOVE", m_bad, pos=(7, 3))
    b.emit("START_MOVE", m_bad, pos=(7, 3))
    end(b)
    with pytest.raises(ProgramError, match=r"test\.al:7:3: joint j2_shoulder already in a "
                                           r"running device"):
        run(b.build())

    b = builder()  # the same two without the third: they overlap in time
    for g, off in (("upper", goal(0.2, 0.1, 0.05)[:3]), ("wrist", goal(0, 0, 0, .3, .2, .3)[3:])):
        m = b.move(MoveSpec(g, (ViaSpec(off, num(1.0)),)))
        b.emit("PREPARE_MOVE", m)
        b.emit("START_MOVE", m)
    end(b)
    pr, _ = run(b.build())
    up, wr = pr.history
    assert up.device.status() == dict.fromkeys(NAMES[:3], STARTED | TERMINATED)
    assert wr.device.status() == dict.fromkeys(NAMES[3:], STARTED | TERMINATED)
    assert wr.device.start_sync < up.device.start_sync + 100  # the second began mid-first


def test_cobegin_with_three_branches_meets_on_signals():
    b = builder()
    ev = b.event("done")
    for name in ("a", "b", "c"):
        b.emit("SPROUT", name)
    b.emit("WAIT_EVENT", ev)
    b.emit("WAIT_EVENT", ev)
    b.emit("WAIT_EVENT", ev)
    b.emit("PRINT", (("str", "three signals"),))
    end(b)
    for name, group, g in (("a", "upper", goal(0.1, 0.1, 0.0)[:3]),
                           ("b", "wrist", goal(0, 0, 0, 0.2, 0.1, 0.2)[3:]), ("c", None, None)):
        b.label(name)
        if group:
            move_and_wait(b, MoveSpec(group, (ViaSpec(g, num(0.6)),)))
        else:
            b.emit("PAUSE", num(0.3))
        b.emit("PRINT", (("str", f"branch {name}"),))
        b.emit("SIGNAL", ev)
        end(b)
    pr, lines = run(b.build())
    prints = [x for x in lines if not x.startswith("[")]
    assert prints == ["branch c", "branch a", "branch b", "three signals"]  # a started first
    runs = [pid for what, pid in pr.sched.trace if what == "terminate"]
    assert runs[-1] == 1  # the root last


def test_monitor_already_true_at_enable_fires_at_its_first_check():
    """Level-triggered (docs/runtime.md): THETA(j1) > -1 holds before the move starts, so the
    monitor fires at the first SYNC after the wait enabled it: the move is STOPPED at once and
    the conclusion runs before the mover goes on."""
    b = builder()
    k = b.monitor(MonitorSpec("already", ("bin", ">", theta("j1_waist"), num(-1.0)),
                              stop="ARM", conclusion="concl"))
    move_and_wait(b, MoveSpec("ARM", (ViaSpec(goal(0.4, 0, 0, 0, 0, 0), num(1.0)),)), [k])
    b.emit("PRINT", (("str", "mover"), theta("j1_waist")))
    end(b)
    b.label("concl")
    b.emit("PAUSE", num(0.2))
    b.emit("PRINT", (("str", "conclusion"),))
    end(b)
    pr, lines = run(b.build())
    (r,) = pr.history
    assert set(r.device.status().values()) == {STARTED | STOPPED}
    prints = [x.split()[0] for x in lines if not x.startswith("[")]
    assert prints == ["conclusion", "mover"]  # the mover stayed suspended until it died
    mover_at = float([x for x in lines if not x.startswith("[")][1].split()[1])
    assert abs(mover_at) < 0.05  # stopped near where it began
    assert any("monitor already fired: STOP ARM" in x for x in lines)


def test_a_via_variable_changed_after_building_moves_the_path():
    b = builder()
    b.variable("lift", 0.1)
    spec = MoveSpec("j2_shoulder", (ViaSpec((("var", "lift"),), num(0.6)),))
    b.emit("ASSIGN", "lift", num(0.25))
    move_and_wait(b, spec)
    b.emit("PRINT", (theta("j2_shoulder"),))
    end(b)
    _pr, lines = run(b.build())
    reached = float(next(x for x in lines if not x.startswith("[")))
    assert reached == pytest.approx(0.25, abs=0.005)


def test_deadlock_and_terminate_with_dependents_name_the_place():
    b = builder()
    ev = b.event("never")
    b.emit("WAIT_EVENT", ev, pos=(3, 5))
    b.emit("TERMINATE")
    with pytest.raises(ProgramError, match=r"deadlock: process 1 at test\.al:3:5 waits for "
                                           r"event never"):
        run(b.build())
    b = builder()
    b.emit("SPROUT", "child")
    b.emit("TERMINATE", pos=(2, 1))
    b.label("child")
    b.emit("PAUSE", num(0.1))
    b.emit("TERMINATE")
    with pytest.raises(ProgramError, match=r"test\.al:2:1: active process depends on block "
                                           r"being exited"):
        run(b.build())


def test_a_run_type_monitor_on_an_event_fires_without_taking_the_signal():
    from hal_hil.config import load_robot_config
    from hal_hil.language import compile_program

    text = """EVENT go;
MONITOR seen: ON SIGNALS(go) > 0 DO PRINT "monitor saw go at", SIGNALS(go);
ENABLE seen;
PAUSE 0.1 s;
SIGNAL go;
PAUSE 0.1 s;
WAIT go;
PRINT "took it, left", SIGNALS(go);
"""
    joints = load_robot_config(CONFIGS / "robot.yaml").joints
    _, lines = run(compile_program(text, "ev.al", joints))
    prints = [x for x in lines if not x.startswith("[")]
    assert prints == ["monitor saw go at 1", "took it, left 0"]
    assert any("monitor seen fired" in x for x in lines)


# ---- written as programs: STOP of a device, a failing monitor, TORQUE of an unmapped drive ----

def _run_text(tmp_path, text: str, robot=CONFIGS / "robot.yaml"):
    from hal_hil.language import compile_file

    path = tmp_path / "t.al"
    path.write_text(text)
    lines: list[str] = []
    with EmbeddedRobot(robot) as robot_, MotionRuntime.running(robot_.master) as rt:
        pr = ProgramRuntime(compile_file(path, robot_.config.joints), rt, out=lines.append)
        try:
            pr.run(timeout_s=30)
        finally:
            brakes = [n.drive.brake.is_closed for n in robot_.arm.nodes]
    return pr, lines, brakes


def test_stop_of_one_joint_stops_its_whole_device(tmp_path):
    # the seed's STOP acts on a device: half of a MOVE ARM cannot go on without the rest
    pr, _, _ = _run_text(tmp_path, "COBEGIN\n"
                             "  MOVE ARM TO (20 deg, 10 deg, 100 mm, 10 deg, 10 deg, 10 deg)"
                             " WITH DURATION = 1 s;\n"
                             "  BEGIN PAUSE 0.3 s; STOP j1_waist; END;\nCOEND;\n")
    (r,) = pr.history
    assert set(r.device.status().values()) == {STARTED | STOPPED}
    assert r.device.stopped_by == "STOP j1_waist"


def test_a_monitor_whose_condition_fails_stops_the_move_and_names_its_place(tmp_path):
    with pytest.raises(ProgramError, match=r"t.al:2:47: monitor on@2:47: division by zero"):
        _run_text(tmp_path, "SCALAR x = 0;\nMOVE j1_waist TO (10 deg) WITH DURATION = 1 s ON "
                  "1 / x > 2 DO STOP;\nPRINT \"after\";\n")


def test_torque_of_a_drive_that_does_not_report_it_is_refused_before_anything_moves(tmp_path):
    with EmbeddedRobot() as robot, MotionRuntime.running(robot.master) as rt:
        from hal_hil.language import compile_program

        # (a condition the drive cannot check itself: the host reads the torque; the simple
        # ABS(TORQUE(j2_shoulder)) > 40 N*m the drive checks: tests/test_language_monitors.py)
        code = compile_program("MOVE j1_waist TO (10 deg) WITH DURATION = 1 s\n"
                               "  ON ABS(TORQUE(j2_shoulder)) > 40 N*m AND TIME() > 0.1 s "
                               "DO STOP;\n", "t.al", robot.config.joints)
        with pytest.raises(ProgramError, match=r"^t.al:2:3: TORQUE\(j2_shoulder\): "
                                               r"j2_shoulder's drive does not report"):
            ProgramRuntime(code, rt)
        assert not robot.master.was_enabled


def test_a_move_is_said_started_at_its_start_sync(tmp_path):
    pr, lines, _ = _run_text(tmp_path, "MOVE j1_waist TO (5 deg) WITH DURATION = 0.2 s;\n")
    (r,) = pr.history
    (started,) = [x for x in lines if "started on SYNC" in x]
    assert started.startswith(f"[{r.started_at - pr.t0:7.3f} s]")
    assert started.endswith("j1_waist STARTED|RUNNING")


def test_a_movers_wait_ons_end_with_its_device_even_while_another_process_blocks():
    """The device ends at servo level while the program thread is held up by another process's
    START_MOVE (enabling its joints): the mover's wait-on, due a moment later, must not fire
    and give a mover that is about to wake a new dependent (it did: "active process depends on
    block being exited")."""
    b = builder()
    k = b.monitor(MonitorSpec("late", ("bin", ">", ("call", "TIME", ()), num(1.08)),
                              conclusion="concl"))
    up = b.move(MoveSpec("upper", (ViaSpec((num(0.1), num(0.1), num(0.35)), num(0.5)),)))
    wr = b.move(MoveSpec("wrist", (ViaSpec((num(0.2), num(0.1), num(0.2)), num(0.5)),)))
    b.emit("SPROUT", "p1")
    b.emit("SPROUT", "p2")
    end(b)
    b.label("p1")
    b.emit("WAIT_ENABLE", k)
    b.emit("PREPARE_MOVE", up)
    b.emit("START_MOVE", up)
    b.emit("WAIT")
    b.emit("PRINT", (("str", "mover woke"),))
    b.emit("TERMINATE")
    b.label("p2")
    b.emit("PAUSE", num(0.56))  # its START_MOVE blocks from 1.04 s to 1.14 s
    b.emit("PREPARE_MOVE", wr)
    b.emit("START_MOVE", wr)
    end(b)
    b.label("concl")
    b.emit("PRINT", (("str", "conclusion"),))
    end(b)
    lines: list[str] = []
    with EmbeddedRobot() as robot, MotionRuntime.running(robot.master) as rt:
        pr = ProgramRuntime(b.build(), rt, out=lines.append)
        pr.run(timeout_s=30)
    assert "mover woke" in lines and "conclusion" not in lines
    assert not [x for x in lines if "monitor late fired" in x]
