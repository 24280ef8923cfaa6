"""A program's on-monitors checked by the drives themselves (hal_hil/runtime/drive_armed.py):
which conditions map onto a drive's hardware monitor, a guarded move stopped by its drive with
its brakes closed and its conclusion run, report-only monitors, run-type monitors enabled and
disabled by the program, and the software fallback on a drive without hardware monitors."""

from __future__ import annotations

import struct

import pytest

from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.language import compile_program
from hal_hil.motion import STARTED, STOPPED, TERMINATED, MotionRuntime
from hal_hil.runtime.drive_armed import DriveCondition, drive_condition
from hal_hil.runtime.program import ProgramRuntime
from tests.test_host_safety import Wire, assert_all_disabled

GUARDED = """MOVE j1_waist TO (0.4 rad) WITH DURATION = 1 s
  ON THETA(j1_waist) > 0.2 rad DO BEGIN STOP; PRINT "stopped at", THETA(j1_waist); END;
PRINT "after the move";
"""
PLAIN = (CONFIGS / "robot_plain.yaml", CONFIGS / "stanford_arm_plain.yaml")


def run(text: str, robot=CONFIGS / "robot.yaml", rack=CONFIGS / "stanford_arm.yaml"):
    lines: list[str] = []
    with EmbeddedRobot(robot, rack) as r:
        wire = Wire(r)
        with MotionRuntime.running(r.master) as rt:
            pr = ProgramRuntime(compile_program(text, "t.al", r.config.joints), rt,
                                out=lines.append)
            pr.run(timeout_s=30)
            braked = r.arm.nodes[0].drive.brake.is_closed  # the stopped device terminated
            peak = r.arm.nodes[0].drive.position  # where the waist came to rest
            enabled_bits = (r.arm.nodes[0].store.value(0x2810)
                            if r.master.joints[1].caps.hardware_monitors else None)
        r.clock.sleep(0.05)
        assert_all_disabled(r, wire, nodes=(1,))  # the moved joint: disabled and braked
        assert all(n.drive.brake.is_closed for n in r.arm.nodes)
    return pr, lines, wire, braked, enabled_bits, peak


def emcys(wire: Wire, node: int) -> list[int]:
    return [struct.unpack_from("<H", bytes(m.data))[0] for m in wire.frames
            if m.arbitration_id == 0x80 + node and len(m.data) == 8]


@pytest.mark.parametrize(("condition", "mapped"), [
    ("THETA(j1_waist) > 0.2 rad", DriveCondition("j1_waist", "position", ">", 0.2)),
    ("THETA(j1_waist) >= 0.2 rad", DriveCondition("j1_waist", "position", ">", 0.2)),
    ("0.2 rad > THETA(j1_waist)", DriveCondition("j1_waist", "position", "<", 0.2)),
    ("VELOCITY(j3_boom) < -0.1 m/s", DriveCondition("j3_boom", "velocity", "<", -0.1)),
    ("ABS(TORQUE(j2_shoulder)) > 40 N*m", DriveCondition("j2_shoulder", "torque", "abs>", 40)),
    ("ABS(ERROR(j3_boom)) >= 5 mm", DriveCondition("j3_boom", "following_error", "abs>",
                                                   0.005)),
    ("ABS(THETA(j1_waist)) < 0.2 rad", None),  # the drive has no "magnitude below"
    ("THETA(j1_waist) > THETA(j2_shoulder)", None),
    ("THETA(j1_waist) > 0.2 rad AND TIME() > 1 s", None),
    ("THETA(j1_waist) == 0.2 rad", None),
    ("TIME() > 1 s", None),
])
def test_which_conditions_a_drive_can_check(condition, mapped):
    from hal_hil.config import load_robot_config
    joints = load_robot_config(CONFIGS / "robot.yaml").joints
    code = compile_program(f"MONITOR m: ON {condition} DO STOP ARM;", "t.al", joints)
    got = drive_condition(code.monitors[0].condition)
    if mapped is None:
        assert got is None
    else:  # (the threshold in SI, as the units made it)
        assert got is not None and got.threshold == pytest.approx(mapped.threshold)
        assert got == DriveCondition(mapped.joint, mapped.quantity, mapped.comparison,
                                     got.threshold)


def test_a_guarded_move_is_stopped_by_its_drive_braked_and_its_conclusion_runs():
    pr, lines, wire, braked, bits, peak = run(GUARDED)
    assert "[  0.000 s] monitor on@2:3 (ON THETA(j1_waist) > 0.2): checked by j1_waist's " \
           "drive, its hardware monitor 0 (quick stop)" in lines
    (r,) = pr.history
    assert r.device.status() == {"j1_waist": STARTED | STOPPED}
    assert r.device.stopped_by == "STOP j1_waist"  # the monitor's STOP, not a drive failure
    assert not pr.failures
    # the conclusion sees the position of the last SYNC before the trip (the host's view);
    # the drive stopped the joint itself, from the tick it crossed 0.2 rad
    stopped = next(x for x in lines if x.startswith("stopped at"))
    assert float(stopped.split()[2]) == pytest.approx(0.2, abs=0.01)
    assert 0.2 < peak < 0.25  # (the rest of the way: the drive's quick stop ramp)
    assert lines[-1] == "after the move"
    assert any("monitor on@2:3 fired: STOP j1_waist" in x for x in lines)
    assert emcys(wire, 1) == [0xFF20]  # the drive's trip report, once
    assert braked  # the stopped device was terminated: its brake applied
    assert bits == 0  # the program cleared the drive's enabled bit after the trip


def test_on_a_plain_drive_the_same_program_is_monitored_by_the_host_and_said_so():
    pr, lines, wire, braked, _, peak = run(GUARDED, *PLAIN)
    assert "[  0.000 s] monitor on@2:3 (ON THETA(j1_waist) > 0.2): j1_waist's drive has no " \
           "hardware monitors: checked by the host every SYNC" in lines
    (r,) = pr.history
    assert r.device.status() == {"j1_waist": STARTED | STOPPED}
    assert emcys(wire, 1) == []
    assert float(next(x for x in lines if x.startswith("stopped at")).split()[2]) > 0.2
    assert braked and lines[-1] == "after the move"
    assert peak > 0.2


def test_a_program_can_keep_every_monitor_on_the_host():
    lines: list[str] = []
    with EmbeddedRobot() as r:
        wire = Wire(r)
        with MotionRuntime.running(r.master) as rt:
            pr = ProgramRuntime(compile_program(GUARDED, "t.al", r.config.joints), rt,
                                out=lines.append, drive_monitors=False)
            pr.run(30)
    assert not any("checked by" in x for x in lines) and emcys(wire, 1) == []
    assert pr.history[0].device.status() == {"j1_waist": STARTED | STOPPED}


def test_the_drive_stops_the_joint_sooner_than_the_host_does():
    """The same drive, the same stop (quick stop): checked by the drive every servo tick, or
    by the host every SYNC (a condition the drive cannot take: THETA minus a constant)."""
    *_, hardware = run(GUARDED)
    _pr, lines, *_, software = run(GUARDED.replace("THETA(j1_waist) > 0.2 rad",
                                                  "THETA(j1_waist) - 0.2 rad > 0 rad"))
    assert not any("checked by j1_waist's drive" in x for x in lines)
    assert 0.2 < hardware < software - 0.005


def test_a_monitor_without_a_stop_reports_only_and_the_move_goes_on():
    pr, lines, wire, _, bits, _ = run("""MOVE j1_waist TO (0.3 rad) WITH DURATION = 1 s
      ON THETA(j1_waist) > 0.1 rad DO PRINT "passed 0.1 at", THETA(j1_waist);""")
    assert any(x.endswith("checked by j1_waist's drive, its hardware monitor 0 (report)")
               for x in lines)
    (r,) = pr.history
    assert r.device.status() == {"j1_waist": STARTED | TERMINATED}
    passed = next(x for x in lines if x.startswith("passed 0.1 at"))
    assert float(passed.split()[3]) == pytest.approx(0.1, abs=0.01)  # (the last SYNC's)
    assert emcys(wire, 1) == [0xFF20] and bits == 0


def test_a_run_type_monitor_disabled_before_it_holds_never_fires():
    pr, lines, wire, _, bits, _ = run("""MONITOR far: ON THETA(j1_waist) > 0.25 rad DO STOP ARM;
    ENABLE far;
    MOVE j1_waist TO (0.2 rad) WITH DURATION = 0.5 s;
    DISABLE far;
    MOVE j1_waist TO (0.3 rad) WITH DURATION = 0.5 s;""")
    _first, second = pr.history
    assert second.device.status() == {"j1_waist": STARTED | TERMINATED}
    assert emcys(wire, 1) == [] and bits == 0
    assert not any(" fired:" in x for x in lines)
    assert lines[-1].endswith("monitor far never fired (checked by its drive)")


def test_a_run_type_monitor_enabled_again_trips_again():
    pr, _lines, wire, _, _, _ = run("""MONITOR far: ON THETA(j1_waist) > 0.15 rad DO STOP ARM;
    ENABLE far;
    MOVE j1_waist TO (0.3 rad) WITH DURATION = 1 s;
    MOVE j1_waist TO (0 rad) WITH DURATION = 1 s;
    ENABLE far;
    MOVE j1_waist TO (0.3 rad) WITH DURATION = 1 s;""")
    first, back, again = pr.history
    assert first.device.status() == again.device.status() == {"j1_waist": STARTED | STOPPED}
    assert back.device.status() == {"j1_waist": STARTED | TERMINATED}
    assert emcys(wire, 1) == [0xFF20, 0xFF20]


def test_a_trip_the_program_did_not_arm_still_stops_the_device_as_a_drive_failure():
    """Not every EMCY 0xFF2n is a program's: one from a monitor armed by hand (or left on by
    another host) fails the device naming it, as before."""
    from hal_hil import drive_monitors
    lines: list[str] = []
    with EmbeddedRobot() as r:
        waist = next(lk for lk in r.master.joints.values() if lk.cfg.name == "j1_waist")
        with MotionRuntime.running(r.master) as rt:
            drive_monitors.arm(waist, 3, "position", ">", 0.1)
            pr = ProgramRuntime(compile_program(
                "MOVE j1_waist TO (0.3 rad) WITH DURATION = 1 s;", "t.al", r.config.joints),
                rt, out=lines.append)
            pr.run(timeout_s=30)
    (rec,) = pr.history
    assert rec.device.stopped_by == "hardware monitor 3 of j1_waist tripped (EMCY 0xFF23)"


def test_a_drive_checked_monitor_whose_stop_is_of_other_joints_only_reports():
    """STOP j2_shoulder on a waist condition: the drive must not quick-stop the waist (it is
    not in the STOP's group); its report fires the monitor, the host stops j2's devices
    (none here), and the waist's move goes on to its goal."""
    pr, lines, wire, *_ = run("""MOVE j1_waist TO (0.4 rad) WITH DURATION = 1 s
      ON THETA(j1_waist) > 0.2 rad DO STOP j2_shoulder;
    PRINT "at", THETA(j1_waist);""")
    assert any(x.endswith("its hardware monitor 0 (report)") for x in lines)
    (r,) = pr.history
    assert r.device.status() == {"j1_waist": STARTED | TERMINATED}
    at = next(x for x in lines if x.startswith("at "))
    assert float(at.split()[1]) == pytest.approx(0.4, abs=0.002)
    assert emcys(wire, 1) == [0xFF20]


def test_the_drives_bits_are_cleared_and_the_trip_hook_gone_when_the_program_ends():
    """A monitor still enabled at the end, or disabled by the last statement: no drive keeps
    checking it for a later move, and the ended program takes no further trip."""
    for text in ("""MONITOR far: ON THETA(j1_waist) > 0.25 rad DO STOP ARM;
        ENABLE far; MOVE j1_waist TO (0.2 rad) WITH DURATION = 0.5 s;""",
                 """MONITOR far: ON THETA(j1_waist) > 0.25 rad DO STOP ARM;
        ENABLE far; MOVE j1_waist TO (0.2 rad) WITH DURATION = 0.5 s; DISABLE far;"""):
        with EmbeddedRobot() as r, MotionRuntime.running(r.master) as rt:
            ProgramRuntime(compile_program(text, "t.al", r.config.joints), rt,
                           out=lambda s: None).run(30)
            assert r.arm.nodes[0].store.value(0x2810) == 0
            assert rt.on_trip is None


def test_a_drive_that_boots_again_mid_program_gets_the_programs_monitors_back():
    """An NMT reset empties the drive's monitor table: the runtime defines the program's
    monitors again when it re-configures the drive, so the guard still stops the move."""
    lines: list[str] = []
    with EmbeddedRobot() as r:
        def out(text: str) -> None:
            lines.append(text)
            if text == "reset":
                r.master.nmt(0x81, 1)  # reset node 1
        with MotionRuntime.running(r.master) as rt:
            ProgramRuntime(compile_program("""MONITOR far: ON THETA(j1_waist) > 0.25 rad
                DO STOP ARM;
            PRINT "reset"; PAUSE 0.5 s;
            ENABLE far;
            MOVE j1_waist TO (0.4 rad) WITH DURATION = 1 s;""", "t.al", r.config.joints),
                rt, out=out).run(30)
            assert r.arm.nodes[0].drive.position < 0.3
    assert any("booted again: re-configured" in x for x in lines)
    assert any("monitor far fired: STOP ARM" in x for x in lines)
