"""The hand and the wrist sensor in programs (issue 12), on the MuJoCo scene with the hand
(configs/stanford_arm_hand.yaml): the example picks the block up and puts it where the program
said, held by contact and friction alone; a guarded move stopped by a force monitor; CENTER on
nothing and an opening beyond the hand's limits stop the program naming the statement; every
drive, the hand's too, ends disabled with its brake closed."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.language import CompileError, compile_file, compile_program, robot_parts
from hal_hil.motion import STARTED, STOPPED, TERMINATED, MotionRuntime
from hal_hil.runtime.expressions import ProgramError
from hal_hil.runtime.program import ProgramRuntime
from tests.test_host_safety import Wire, assert_all_disabled

ROBOT, RACK = CONFIGS / "robot_hand.yaml", CONFIGS / "stanford_arm_hand.yaml"
READY = "MOVE ARM TO (0 deg, 0 deg, 150 mm, 0 deg, 80 deg, 0 deg) WITH DURATION = 1.5 s;\n"


def run(program, timeout_s: float = 60.0):
    """Run a program (a path or text); returns (runtime, prints, block pose, wire)."""
    lines: list[str] = []
    with EmbeddedRobot(ROBOT, RACK) as r:
        wire = Wire(r)
        cfg = r.config
        with MotionRuntime.running(r.master) as rt:
            code = (compile_file(program, cfg.joints, **robot_parts(cfg))
                    if not isinstance(program, str) else
                    compile_program(program, "t.al", cfg.joints, **robot_parts(cfg)))
            pr = ProgramRuntime(code, rt, out=lines.append)
            try:
                pr.run(timeout_s)
            finally:
                pose = r.arm.plant.body_pose("block")
        r.clock.sleep(0.05)
        # every drive the program enabled, the hand's too, disabled with its brake closed
        assert_all_disabled(r, wire, nodes=[n for n in range(1, 8)
                                            if wire.controlword(n) is not None])
        assert all(n.drive.brake.is_closed for n in r.arm.nodes)
        model = r.arm.plant.model
    return pr, [x for x in lines if not x.startswith("[")], pose, model


def test_the_example_puts_the_block_where_the_program_said_held_by_friction_alone():
    pr, prints, (position, quat), model = run(CONFIGS / "programs" / "pick_and_place.al")
    # the program's own idea of where the block went (AFFIX block TO hand: the grip frame
    # carried by the tool frame) and the scene's agree within the tracking error
    assert prints[-1].startswith("placed at (0.9, 0.2, 0.425) and the block is at (")
    believed = np.array([float(x) for x in prints[-1].split("(")[2].rstrip(")").split(",")])
    assert np.abs(believed - (0.9, 0.2, 0.425)).max() < 0.001
    # where the program said: 200 mm to the left of where it was, standing on the table
    assert np.hypot(position[0] - 0.9, position[1] - 0.2) < 0.003, position
    assert position[2] == pytest.approx(0.42, abs=0.001)  # on the table top (0.40) + 0.02
    assert abs(quat[0]) > 0.9995  # upright, barely turned (< 3 deg)
    # CENTER held the block with the grip asked for, the fingers the block's width apart
    holding = next(p for p in prints if p.startswith("holding with")).split()
    assert float(holding[2]) == pytest.approx(20.0, rel=0.15)
    assert float(holding[6]) == pytest.approx(0.04, abs=0.002)
    # carried: the wrist felt the hand and the block hanging from it (0.62 kg)
    carried = next(p for p in prints if p.startswith("carrying"))
    assert float(carried.split()[4]) == pytest.approx(-0.62 * 9.81, abs=0.3)
    for r in pr.history:
        assert set(r.device.status().values()) == {STARTED | TERMINATED}
    # held by contact and friction alone: the block is a free body that no equality, weld
    # or joint coupling names (the one equality couples the two fingers)
    block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "block")
    jnt = int(model.body_jntadr[block])
    assert model.body_jntnum[block] == 1 and model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE
    for e in range(model.neq):
        assert model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
        assert jnt not in (model.eq_obj1id[e], model.eq_obj2id[e])


def test_a_guarded_move_down_onto_the_table_is_stopped_by_its_force_monitor():
    """AL's guarded move: the hand goes down towards the table (next to the block) and a
    force monitor stops it when the wrist feels the table push back; its conclusion runs."""
    pr, prints, _, _ = run(READY + """ROT down = ROT(Y, 90 deg);
    PRINT "free:", FORCE(X);
    MOVE ARM TO (FRAME(down, VECTOR(800, 300, 380) mm)) WITH DURATION = 2 s
      ON FORCE(X) > -1 N DO BEGIN STOP; PRINT "touched:", FORCE(X); END;
    PRINT "after the guarded move";""")
    _, guarded = pr.history
    assert set(guarded.device.status().values()) == {STARTED | STOPPED}
    assert guarded.device.stopped_by == "STOP ARM"
    free = float(prints[0].split()[1])
    assert free == pytest.approx(-0.42 * 9.81, abs=0.2)  # the hand's weight, pointing down
    assert float(prints[1].split()[1]) > -1.0  # the table pushing back
    assert prints[-1] == "after the guarded move"
    assert any("monitor on@5:7 fired: STOP ARM" in x for _, _, x in pr.log)


def test_center_on_nothing_stops_the_program_naming_the_statement():
    with pytest.raises(ProgramError, match=r"^t\.al:3:1: .*center"):
        run(READY + "OPEN hand;\nCENTER hand WITH FORCE = 10 N;\n")


def test_an_opening_beyond_the_hands_limits_is_refused_where_it_is_asked():
    with pytest.raises(ProgramError, match=r"^t\.al:1:1: hand hand \(node 7\): opening 0\.2 m "
                                           r"outside \[0\.005, 0\.095\] m"):
        run("OPEN hand TO 200 mm;")


def test_a_program_naming_a_hand_or_sensor_the_robot_lacks_is_refused_when_compiled():
    from hal_hil.config import load_robot_config
    joints = load_robot_config(CONFIGS / "robot.yaml").joints
    with pytest.raises(CompileError, match=r"t\.al:1:6: unknown hand 'hand' \(the robot config "
                                           r"has no hand:\)"):
        compile_program("OPEN hand;", "t.al", joints)
    with pytest.raises(CompileError, match=r"t\.al:1:7: FORCE\(\) reads the wrist force "
                                           r"sensor: the robot config has no force_sensor:"):
        compile_program("PRINT FORCE(Z);", "t.al", joints)


def test_a_hand_that_faults_while_the_arm_carries_the_block_ends_the_program_braked():
    """The hand's drive faults (an over-current, say) after CENTER, while the arm carries the
    block: the program ends with the hand's failure named, and every drive ends disabled with
    its brake closed (run()'s checks)."""
    program = (CONFIGS / "programs" / "pick_and_place.al").read_text().replace(
        'THEN PRINT "carrying: the wrist feels", FORCE(X), "N along the hand"',
        'THEN PRINT "carrying"')
    lines: list[str] = []
    with EmbeddedRobot(ROBOT, RACK) as r:
        wire = Wire(r)
        cfg = r.config
        def fault_when_carrying(text: str) -> None:
            lines.append(text)
            if text == "carrying":  # (the node's drive of now: the boot's reset made it anew)
                r.arm.nodes[6].drive.raise_fault(0x2310)  # continuous over-current
        with MotionRuntime.running(r.master) as rt:
            pr = ProgramRuntime(compile_program(program, "t.al", cfg.joints,
                                                **robot_parts(cfg)), rt,
                                out=fault_when_carrying)
            with pytest.raises(ProgramError, match=r"^t\.al: the hand failed: hand hand "
                                                   r"\(node 7\): no longer holding"):
                pr.run(60.0)
        r.clock.sleep(0.05)
        assert_all_disabled(r, wire, nodes=range(1, 7))
        assert all(n.drive.brake.is_closed for n in r.arm.nodes)
    assert not any(x.startswith("placed at") for x in lines)


def test_hal_hil_decode_reads_the_sensor_and_the_hand_with_the_robot_config(tmp_path):
    """The robot config names every node's EDS, the sensor's and the hand's included, so a
    run's log decodes with the objects' names."""
    from hal_hil.decode import Decoder, decode_file
    from hal_hil.decode.eds import eds_map
    log = tmp_path / "hand.log"
    with EmbeddedRobot(ROBOT, RACK, candump=log) as r, MotionRuntime.running(r.master) as rt:
        code = compile_program("OPEN hand TO 60 mm;", "t.al", r.config.joints,
                               **robot_parts(r.config))
        ProgramRuntime(code, rt, out=lambda s: None).run(30.0)
    nodes, default = eds_map(robot=ROBOT)
    assert nodes[8].name == "ft_sensor.eds" and nodes[7].name == "servo_drive.eds"
    assert eds_map(rack=RACK)[0][8].name == "ft_sensor.eds"
    texts = [e.text for e in decode_file(log, Decoder(eds=nodes, default_eds=default))]
    assert any(t.startswith("TPDO1 node 8: 0x7130:01 AI input PV") for t in texts)
    assert any(t.startswith("TPDO1 node 7: 0x6041 Statusword") and "(profile position)" in t
               for t in texts)


def test_frames_made_from_the_sensor_or_the_hand_are_left_to_prepare_move():
    """The check of constant frames before the run asks no sensor or hand (they have no
    value yet): such a frame is solved when its move runs."""
    text = """ROT down = ROT(Y, 90 deg);
    FRAME f = FRAME(down, VECTOR(900, 0, 450) mm + VECTOR(0, 0, 1) * OPENING(hand)),
          g = FRAME(down, VECTOR(900, 0, 450) mm + VECTOR(0, 0, 0.001) * FORCE(Z) / 1 N * 1 m);
    MOVE ARM TO f WITH DURATION = 1 s;
    MOVE ARM TO g WITH DURATION = 1 s;"""
    with EmbeddedRobot(ROBOT, RACK) as r, MotionRuntime.running(r.master) as rt:
        ProgramRuntime(compile_program(text, "t.al", r.config.joints, **robot_parts(r.config)),
                       rt)  # (made without asking either)
