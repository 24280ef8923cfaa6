"""Frames and the arm's kinematics (issue 12): forward against MuJoCo's tool site, the closed-form
inverse round trip in every configuration the limits allow, the nearest solution by default,
refusals naming the goal and the limit, the numeric solver, a model the closed form refuses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal_hil.frames import IDENTITY, Frame, FrameError, rot, rotation_angle
from hal_hil.kinematics import (
    ArmKinematics,
    Configuration,
    KinematicsError,
    StanfordArmIK,
    configuration,
    numeric_ik,
)
from hal_hil.project import CONFIGS

JOINTS = ["j1_waist", "j2_shoulder", "j3_boom", "j4_wrist_roll", "j5_wrist_pitch",
          "j6_tool_roll"]
MODEL = CONFIGS / "stanford_arm.xml"
KIN = ArmKinematics(MODEL, JOINTS)
IK = StanfordArmIK(KIN)


def joint_values(margin: float = 0.0):
    """Joint vectors inside the limits (``margin`` inside each)."""
    return st.tuples(*[st.floats(lim.low + margin, lim.high - margin) for lim in KIN.limits]
                     ).map(np.array)


# ---- frames ---------------------------------------------------------------------------------
angles = st.floats(-math.pi, math.pi)
vectors = st.tuples(*[st.floats(-2, 2)] * 3).map(np.array)
frames = st.builds(lambda ax, a, p: Frame(rot(ax, a), p), st.sampled_from("XYZ"), angles,
                   vectors)


@given(frames, frames, vectors)
def test_composition_is_applying_one_frame_after_the_other(a, b, v):
    assert np.allclose((a * b).apply(v), a.apply(b.apply(v)), atol=1e-12)


@given(frames, vectors)
def test_the_inverse_undoes_a_frame(f, v):
    assert np.allclose((~f).apply(f.apply(v)), v, atol=1e-12)
    assert (f * ~f).close_to(IDENTITY, 1e-12, 1e-12)


def test_rot_is_right_handed_and_refuses_what_is_no_rotation():
    assert np.allclose(rot("Z", math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    assert np.allclose(rot([0, 0, 2], math.pi / 2), rot("Z", math.pi / 2))
    assert rotation_angle(rot("X", 1e-10)) == pytest.approx(1e-10, rel=1e-6)
    with pytest.raises(FrameError, match="zero vector"):
        rot([0, 0, 0], 1.0)
    with pytest.raises(FrameError, match="proper 3x3 rotation"):
        Frame(np.diag([1.0, 1.0, -1.0]), [0, 0, 0])
    with pytest.raises(FrameError, match="3 components"):
        Frame.at([1, 2])


def test_along_moves_a_frame_along_its_own_axis():
    f = Frame(rot("Z", math.pi / 2), [1, 0, 0])
    assert np.allclose(f.along([1, 0, 0], 0.5).position, [1, 0.5, 0], atol=1e-15)


# ---- forward ----------------------------------------------------------------------------------
@settings(max_examples=300)
@given(joint_values())
def test_the_closed_form_forward_kinematics_is_mujocos_tool_site(q):
    site, closed = KIN.forward(q), IK.forward(q)
    assert np.allclose(site.position, closed.position, atol=1e-12)
    assert np.allclose(site.rotation, closed.rotation, atol=1e-12)


# ---- inverse ----------------------------------------------------------------------------------
@settings(max_examples=500)
@given(joint_values())
def test_forward_then_inverse_in_the_same_configuration_gives_the_same_pose(q):
    goal = KIN.forward(q)
    solved = IK.inverse(goal, config=configuration(q), name="g")
    assert configuration(solved) == configuration(q) or abs(q[4]) < 1e-9
    assert KIN.forward(solved).close_to(goal, 1e-9, 1e-9)


@settings(max_examples=300)
@given(joint_values(margin=1e-3).filter(lambda q: abs(q[4]) > 1e-3))
def test_by_default_the_solution_nearest_the_current_joints_is_taken(q):
    assert np.allclose(IK.inverse(KIN.forward(q), current=q), q, atol=1e-8)


def test_the_other_wrist_is_taken_when_it_is_nearer_or_asked_for():
    q = np.array([0.3, -0.2, 0.3, 0.4, 0.7, -0.5])
    goal = KIN.forward(q)
    flipped = IK.inverse(goal, config=Configuration(1, -1))
    assert flipped[4] == pytest.approx(-0.7) and KIN.forward(flipped).close_to(goal, 1e-9, 1e-9)
    assert np.allclose(IK.inverse(goal, current=flipped + 0.01), flipped, atol=1e-9)


def test_the_wrist_singularity_keeps_the_current_wrist_roll():
    q = np.array([0.2, 0.1, 0.2, 0.6, 0.0, -0.3])
    solved = IK.inverse(KIN.forward(q), current=[0.0, 0.0, 0.0, 0.6, 0.0, 0.0])
    assert np.allclose(solved, q, atol=1e-9)


def test_a_goal_out_of_reach_is_refused_naming_it_and_the_limit():
    with pytest.raises(KinematicsError, match=r"^far: j3_boom would need 2\.05\d* m, beyond "
                                              r"its limit 0\.6 m$"):
        IK.inverse(Frame.at([3, 0, 1]), name="far")
    with pytest.raises(KinematicsError, match=r"^bent: j5_wrist_pitch would need 150\.\d deg, "
                                              r"beyond its limit 103\.1 deg$"):
        IK.inverse(Frame(rot("Y", 2.5), [0.8, 0, 0.75]), name="bent")
    with pytest.raises(KinematicsError, match="in configuration"):  # the arm over the top
        IK.inverse(KIN.forward([0.1, 0.2, 0.3, 0, 0.5, 0]), config=Configuration(-1, 1),
                   name="over")


def test_the_numeric_solver_reaches_a_pose_from_nearby_and_refuses_one_out_of_reach():
    q = np.array([0.5, -0.3, 0.25, 0.2, 0.9, 0.1])
    goal = KIN.forward(q)
    solved = numeric_ik(KIN, goal, q + 0.1)
    assert KIN.forward(solved).close_to(goal, 1e-9, 1e-9)
    KIN.check(solved, "goal")
    with pytest.raises(KinematicsError, match=r"^far: out of reach within the joint limits"):
        numeric_ik(KIN, Frame.at([3, 0, 1]), q, name="far")


def test_a_model_of_another_geometry_is_left_to_the_numeric_solver(tmp_path: Path):
    text = MODEL.read_text().replace('name="j2_shoulder" type="hinge" axis="0 1 0"',
                                     'name="j2_shoulder" type="hinge" axis="1 0 0"')
    other = tmp_path / "other.xml"
    other.write_text(text)
    with pytest.raises(KinematicsError, match="not the Stanford arm's geometry"):
        StanfordArmIK(ArmKinematics(other, JOINTS))


def test_unknown_joints_and_sites_are_named():
    with pytest.raises(KinematicsError, match="no joint 'j9'"):
        ArmKinematics(MODEL, ["j9"])
    with pytest.raises(KinematicsError, match="no site 'tip'"):
        ArmKinematics(MODEL, JOINTS, site="tip")
