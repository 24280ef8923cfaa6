"""Successive segment-table moves on the embedded arm (virtual time): a drive keeps reporting
the last move's joint status (STARTED|TERMINATED) and THEN tag until it starts the next table,
and the host must not take that report for the next move's. Two moves of one joint both reach
their goals; the second move's THEN code runs at its own via, within one SYNC period of the
TPDO3 frame that reports its tag; two_groups.al runs to its end with every move at its goal."""

from __future__ import annotations

import struct
from pathlib import Path
from types import SimpleNamespace

from hal_hil.drives import JOINT_STATUS, THEN_TAG
from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.joint_drivers import SegmentDriver
from hal_hil.language import compile_file
from hal_hil.motion import RUNNING, STARTED, STOPPED, TERMINATED, MotionRuntime
from hal_hil.runtime.program import ProgramRuntime
from hal_hil.testing import CandumpLog, read_frames
from tests.test_host import robot_yaml

WINDOW = 0.003  # rad or m: "at its goal"
ROUND_S = 0.002  # a SYNC's feedback round: six drives' TPDOs at 1 Mbit/s, about 1.3 ms


def run(tmp_path: Path, program: Path) -> tuple[ProgramRuntime, list[str], dict, Path]:
    """The program in segment mode; returns the runtime, its PRINT lines, the measured
    position of every joint of each device when it was terminated, and the candump log."""
    log = tmp_path / "run.log"
    lines: list[str] = []
    rests: dict[int, dict[str, float]] = {}
    with EmbeddedRobot(robot_yaml(tmp_path, "segments"), candump=log) as robot, \
            MotionRuntime.running(robot.master) as rt:
        end_termination = rt.end_termination

        def measured(device):
            rests[id(device)] = {d.link.cfg.name: d.link.position for d in device.drivers}
            return end_termination(device)

        rt.end_termination = measured
        pr = ProgramRuntime(compile_file(program, robot.config.joints), rt, out=lines.append)
        pr.run(timeout_s=60)
    return pr, [x for x in lines if not x.startswith("[")], rests, log


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "prog.al"
    p.write_text(text)
    return p


def assert_at(rest: dict[str, float], goals: dict[str, float]) -> None:
    for name, goal in goals.items():
        assert abs(rest[name] - goal) <= WINDOW, (name, rest[name], goal)


def test_two_successive_moves_of_one_joint_both_reach_their_goals(tmp_path):
    prog = write(tmp_path, """
MOVE j1_waist TO (0.2 rad) WITH DURATION = 1 s;
PRINT "first", THETA(j1_waist);
MOVE j1_waist TO (0 rad) WITH DURATION = 1 s;
PRINT "second", THETA(j1_waist);
""")
    pr, prints, rests, log = run(tmp_path, prog)
    first, second = pr.history
    for r, goal in ((first, 0.2), (second, 0.0)):
        assert r.device.status() == {"j1_waist": STARTED | TERMINATED}
        assert_at(rests[id(r.device)], {"j1_waist": goal})
    (p1, t1), (p2, t2) = (x.split() for x in prints)
    assert (p1, p2) == ("first", "second")
    assert abs(float(t1) - 0.2) <= WINDOW and abs(float(t2)) <= WINDOW
    # the second move ran its whole table (not ended a few ms after its start)
    ends = [t for t, kind, text in pr.log if kind == "move" and "ended" in text]
    assert ends[1] + pr.t0 >= second.started_at + 1.0
    assert not pr.failures
    assert CandumpLog(log).of("emcy") == []  # no START refused (EMCY 0x6320)


def tpdo3_reports(log: Path, node: int) -> list[tuple[float, int, int]]:
    """(timestamp, joint status 0x2310, THEN tag 0x2312) of every TPDO3 frame of ``node``."""
    out = []
    for ts, can_id, data in read_frames(log):
        if can_id == 0x380 + node:
            status, _segment, tag = struct.unpack_from("<BHH", data)
            out.append((ts, status, tag))
    return out


def test_the_second_moves_then_code_runs_at_its_own_via(tmp_path):
    prog = write(tmp_path, """
MOVE j1_waist TO (0.2 rad) VIA (0.1 rad) WHERE DURATION = 0.5 s THEN PRINT "A via1", TIME()
  VIA (0.15 rad) WHERE DURATION = 0.5 s THEN PRINT "A via2", TIME() WITH DURATION = 1.5 s;
MOVE j1_waist TO (0 rad) VIA (0.1 rad) WHERE DURATION = 0.5 s THEN PRINT "B via1", TIME()
  WITH DURATION = 1 s;
PRINT "end", THETA(j1_waist);
""")
    pr, prints, rests, log = run(tmp_path, prog)
    a, b = pr.history
    assert [p.split()[:2] for p in prints[:3]] == [["A", "via1"], ["A", "via2"], ["B", "via1"]]
    assert prints[3].startswith("end")
    assert sorted(a.then_at) == [0, 1] and sorted(b.then_at) == [0]
    reports = tpdo3_reports(log, 1)
    period = pr.period_s
    for r in (a, b):
        assert r.device.status() == {"j1_waist": STARTED | TERMINATED}
        for i, at in r.then_at.items():
            # the first frame of this move (sampled at its start SYNC or later, the move
            # started) in which the drive reports the via's tag
            frames = [ts for ts, status, tag in reports
                      if ts > r.started_at and status & STARTED and tag == i + 1]
            assert frames, f"THEN {i + 1} of a move ran at {at:.6f} s, its tag never reported"
            frame = frames[0]
            # never before that report; the host acts on it as soon as that SYNC's feedback
            # round is in (docs/runtime.md): within the round's length (well under 1 ms), and
            # the bound is one SYNC period
            assert 0 <= at - frame <= min(period, ROUND_S), (r.group, i, at, frame)
            assert at >= r.started_at + r.via_times[i]  # never before the via
    assert_at(rests[id(a.device)], {"j1_waist": 0.2})
    assert_at(rests[id(b.device)], {"j1_waist": 0.0})
    assert not pr.failures


def test_two_groups_in_segment_mode_runs_to_its_end_with_every_move_at_its_goal(tmp_path):
    pr, prints, rests, log = run(tmp_path, CONFIGS / "programs" / "two_groups.al")
    assert [r.group for r in pr.history] == ["upper", "wrist", "wrist", "ARM"]
    assert prints[-1] == "done"
    assert not pr.failures
    goals = [
        {"j1_waist": 0.3, "j2_shoulder": -0.2, "j3_boom": 0.1},
        {"j4_wrist_roll": 0.2, "j5_wrist_pitch": 0.3, "j6_tool_roll": -0.2},
        {"j4_wrist_roll": 0.0, "j5_wrist_pitch": 0.1, "j6_tool_roll": 0.0},
        {"j1_waist": 0.0, "j2_shoulder": 0.0, "j3_boom": 0.05, "j4_wrist_roll": 0.0,
         "j5_wrist_pitch": 0.0, "j6_tool_roll": 0.0},
    ]
    for r, goal in zip(pr.history, goals, strict=True):
        assert set(r.device.status().values()) == {STARTED | TERMINATED}, r.group
        assert_at(rests[id(r.device)], goal)
    assert CandumpLog(log).of("emcy") == []


class _Link:
    """What SegmentDriver reads of a JointLink: the last TPDO3 values."""

    def __init__(self, status: int, tag: int) -> None:
        self.cfg = SimpleNamespace(node_id=1, name="j1_waist")
        self.values = {JOINT_STATUS: status, THEN_TAG: tag}
        self.position, self.segment = 0.0, 0

    joint_status = property(lambda self: self.values[JOINT_STATUS])
    then_tag = property(lambda self: self.values[THEN_TAG])


def test_reports_before_the_drive_shows_the_new_table_are_ignored():
    """Any drive of docs/protocol.md: the last move's status and tag stay until the new table
    starts (the drive model's way), or read 0 while armed (a drive that starts late, or one
    that clears them when a table is loaded); a START is never sent to a joint stopped first."""
    armed = []
    master = SimpleNamespace(cfg=SimpleNamespace(sync_period_us=10_000),
                             arm_segments=armed.append)
    k0 = 10
    old, new = False, True
    # the report the host has at SYNC k0 - 1, k0, ...: (status, tag, of the new move?)
    cases = {
        "starts at k0": [(STARTED | TERMINATED, 3, old)] * 2 + [(STARTED | RUNNING, 0, new)]
        + [(STARTED | RUNNING, 1, new), (STARTED, 1, new), (STARTED | TERMINATED, 1, new)],
        "starts late": [(STARTED | TERMINATED, 3, old)] * 2 + [(0, 3, new)] * 2
        + [(STARTED | RUNNING, 0, new), (STARTED | TERMINATED, 1, new)],
        "cleared at load": [(0, 0, old)] * 2 + [(0, 0, new), (STARTED | RUNNING, 1, new),
                                                (STARTED | TERMINATED, 1, new)],
        "stopped while armed": [(STARTED | STOPPED, 3, old)] * 2 + [(0, 3, new),
                                                                    (STOPPED, 3, new)],
    }
    for name, reports in cases.items():
        link = _Link(*reports[0][:2])
        d = SegmentDriver(master, link)  # type: ignore[arg-type]
        d.start(k0)
        for k, (status, tag, of_new) in enumerate(reports, start=k0 - 1):
            link.values.update({JOINT_STATUS: status, THEN_TAG: tag})
            d.update(k)
            d.on_sync(k, None)
            if not of_new:  # the previous move's report: this one goes on
                assert d.running, (name, k)
            if not of_new or not status & STARTED:  # no THEN tag of this move yet
                assert d.then_tag == 0, (name, k)
        final = reports[-1][0]
        assert d.status == (STARTED | (final & (TERMINATED | STOPPED))), name
        if final & STARTED:
            assert link.then_tag == d.then_tag == 1, name
    assert armed == [1] * len(cases)  # once each, right after SYNC k0 - 1

    link = _Link(STARTED | TERMINATED, 3)
    d = SegmentDriver(master, link)  # type: ignore[arg-type]
    d.start(k0)
    d.stop = lambda: d.end(STOPPED)  # the host stops it before its start SYNC
    d.stop()
    for k in range(k0 - 2, k0 + 2):
        d.update(k)
        d.on_sync(k, None)
    assert armed == [1] * len(cases) and d.then_tag == 0  # never armed: no tag of its own
