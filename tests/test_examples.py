"""The example programs (configs/programs/) end to end on the embedded arm, in virtual time:
THEN code at its vias in both drive modes, two groups in parallel meeting on an event, the
guarded move stopped at the post with its brake closed, and the same program giving the same
candump log twice."""

from __future__ import annotations

import struct
from pathlib import Path

import can
import pytest

from hal_hil import cia402
from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.language import compile_file
from hal_hil.motion import STARTED, STOPPED, TERMINATED, MotionRuntime
from hal_hil.runtime.program import ProgramRuntime
from tests.test_host import robot_yaml

PROGRAMS = CONFIGS / "programs"


def run(program: Path, robot=CONFIGS / "robot.yaml", rack=CONFIGS / "stanford_arm.yaml",
        candump: Path | None = None) -> tuple[ProgramRuntime, list[str]]:
    lines: list[str] = []
    with EmbeddedRobot(robot, rack, candump=candump) as robot_, \
            MotionRuntime.running(robot_.master) as rt:
        pr = ProgramRuntime(compile_file(program, robot_.config.joints), rt, out=lines.append)
        pr.run(timeout_s=60)
    return pr, [x for x in lines if not x.startswith("[")]


@pytest.mark.parametrize("mode", ["csp", "segments"])
def test_via_then_runs_each_then_block_at_its_via(tmp_path, mode):
    pr, prints = run(PROGRAMS / "via_then.al", robot_yaml(tmp_path, mode))
    (r,) = pr.history
    assert sorted(r.then_at) == [0, 1]
    for i, at in r.then_at.items():
        late = at - (r.started_at + r.via_times[i])
        assert 0 <= late <= pr.period_s * (1 if mode == "csp" else 2) + 1e-9, (i, late)
    assert set(r.device.status().values()) == {STARTED | TERMINATED}
    assert prints[0] == "start, boom goal 0.1"
    assert prints[1].startswith("via 1 at") and prints[2].startswith("via 2, boom at")
    assert prints[-1] == "both vias reached"
    assert not pr.failures


def test_two_groups_move_in_parallel_and_meet_on_the_event():
    pr, prints = run(PROGRAMS / "two_groups.al")
    upper, wrist, wrist2, arm = pr.history
    assert [r.group for r in pr.history] == ["upper", "wrist", "wrist", "ARM"]
    # the wrist's first move started while the upper group's was running
    assert upper.started_at < wrist.started_at < upper.started_at + 1.0
    assert prints.index("upper group in place") < prints.index("wrist saw upper_done")
    assert wrist2.started_at > upper.started_at + 1.0  # after the signal
    assert arm.started_at > wrist2.started_at
    assert prints[-1] == "done"
    for r in pr.history:
        assert set(r.device.status().values()) == {STARTED | TERMINATED}


def test_the_guarded_move_stops_at_the_post_with_its_brake_closed_and_goes_on(tmp_path):
    log = tmp_path / "guarded.log"
    pr, prints = run(PROGRAMS / "guarded.al", CONFIGS / "robot_guarded.yaml",
                     CONFIGS / "stanford_arm_obstacle.yaml", candump=log)
    guarded, back = pr.history
    assert guarded.device.status() == {"j1_waist": STARTED | STOPPED}
    assert back.device.status() == {"j1_waist": STARTED | TERMINATED}
    touched = next(p for p in prints if p.startswith("post touched at"))
    assert float(touched.split()[3]) == pytest.approx(0.3565, abs=0.01)  # the contact angle
    assert prints[-2] == "guarded move stopped at the post"
    assert prints[-1].startswith("backed off to 0.19")
    assert any(kind == "monitor" for _, kind, _ in pr.log)
    # on the wire: after the quick stop, the waist reached Switch on disabled with its brake
    # closed (bit 14 clear) before it was enabled again for the second move
    frames = [(f.arbitration_id, bytes(f.data)) for f in can.CanutilsLogReader(str(log))]
    cw = [(k, struct.unpack_from("<H", d)[0]) for k, (i, d) in enumerate(frames) if i == 0x201]
    stop = next(k for k, w in cw if w == cia402.QUICK_STOP)
    again = next(k for k, w in cw if k > stop and w == cia402.SHUTDOWN)
    words = [struct.unpack_from("<H", d)[0] for i, d in frames[stop:again] if i == 0x181]
    assert any(cia402.state_of(w) is cia402.State.SWITCH_ON_DISABLED and not w & 0x4000
               for w in words)


def test_the_same_program_gives_the_same_candump_log(tmp_path):
    a, b = tmp_path / "a.log", tmp_path / "b.log"
    run(PROGRAMS / "two_groups.al", candump=a)
    run(PROGRAMS / "two_groups.al", candump=b)
    assert a.read_bytes() == b.read_bytes() and len(a.read_bytes()) > 10_000
