"""GO tables of frames (hal_hil/frame_moves.py): each frame solved into a joint via nearest the
via before, the departure and approach points along the tool axis, an unreachable frame refused
by name before anything moves, and a moved frame moving the path."""

from __future__ import annotations

import numpy as np
import pytest

from hal_hil.frame_moves import TOOL_AXIS, FrameVia, go_table_of_frames, stanford_solver
from hal_hil.frames import Frame
from hal_hil.kinematics import ArmKinematics, KinematicsError, StanfordArmIK
from hal_hil.project import CONFIGS
from hal_hil.trajectory import location_tables

JOINTS = ["j1_waist", "j2_shoulder", "j3_boom", "j4_wrist_roll", "j5_wrist_pitch",
          "j6_tool_roll"]
KIN = ArmKinematics(CONFIGS / "stanford_arm.xml", JOINTS)
SOLVE = stanford_solver(StanfordArmIK(KIN))
START = (0.1, 0.0, 0.2, 0.0, 0.6, 0.0)
PICK = KIN.forward([0.4, 0.2, 0.3, 0.1, 0.8, -0.2])
PLACE = KIN.forward([-0.5, 0.1, 0.25, -0.2, 0.7, 0.3])


def plan(*vias: FrameVia, **kw):
    return go_table_of_frames(START, vias, SOLVE, KIN.forward, **kw)


def test_each_frame_becomes_a_joint_via_that_puts_the_tool_there():
    go = plan(FrameVia(PICK, "pick", 800, then_tag=1), FrameVia(PLACE, "place", 900))
    assert go.start == START
    assert [(v.duration_ms, v.then_tag) for v in go.vias] == [(800, 1), (900, 0)]
    for via, frame in zip(go.vias, (PICK, PLACE), strict=True):
        assert KIN.forward(via.positions).close_to(frame, 1e-9, 1e-9)
    tables = location_tables(go)  # a GO table the trajectory code takes as it is
    assert [t[-1].position(1.0) for t in tables] == pytest.approx(go.vias[-1].positions)


def test_departure_and_approach_back_off_along_the_tool_axis():
    go = plan(FrameVia(PLACE, "place", 900), departure=0.05, approach=0.08, approach_ms=400)
    dep, app, goal = (KIN.forward(v.positions) for v in go.vias)
    start = KIN.forward(START)
    assert np.allclose(dep.position, start.position - 0.05 * start.turn(TOOL_AXIS), atol=1e-9)
    assert np.allclose(app.position, PLACE.position - 0.08 * PLACE.turn(TOOL_AXIS), atol=1e-9)
    assert app.close_to(Frame(PLACE.rotation, app.position), 1e-12, 1e-9)  # same orientation
    assert goal.close_to(PLACE, 1e-9, 1e-9)
    assert go.vias[1].duration_ms == 400


def test_an_unreachable_frame_is_refused_by_name_before_anything_moves():
    far = PLACE.shifted([1.5, 0, 0])
    with pytest.raises(KinematicsError, match=r"^place: j3_boom would need"):
        plan(FrameVia(PICK, "pick", 800), FrameVia(far, "place", 900))
    with pytest.raises(KinematicsError, match=r"^approach of place: "):  # the goal fits,
        plan(FrameVia(PLACE, "place", 900), approach=1.5)  # its approach point does not


def test_a_frame_moved_after_the_move_was_written_moves_the_path():
    vias = [FrameVia(PICK, "pick", 800)]
    before = plan(*vias)
    moved = [FrameVia(PICK.shifted([0.0, 0.05, 0.0]), "pick", 800)]
    after = plan(*moved)
    assert KIN.forward(after.vias[0].positions).close_to(moved[0].frame, 1e-9, 1e-9)
    assert not np.allclose(before.vias[0].positions, after.vias[0].positions)


def test_bad_tables_are_refused():
    with pytest.raises(ValueError, match="at least one frame"):
        plan()
    with pytest.raises(ValueError, match="not negative"):
        plan(FrameVia(PICK, "pick", 800), approach=-0.1)
