"""The host's side of the drives' hardware on-monitors (hal_hil/drive_monitors.py): armed from
SI values on the embedded arm, the drive stops its joint in the tick its condition holds, the
device is stopped naming the monitor, and every drive ends disabled with its brake closed."""

from __future__ import annotations

import pytest

from hal_hil import drive_monitors
from hal_hil.drive_sdo import MasterError
from hal_hil.embedded import EmbeddedRobot
from hal_hil.motion import MotionRuntime, go_from_here
from tests.test_host_safety import Wire, assert_all_disabled


def link_named(robot, name):
    return next(lk for lk in robot.master.joints.values() if lk.cfg.name == name)


def test_a_position_monitor_stops_the_move_naming_it_and_every_drive_ends_braked():
    with EmbeddedRobot() as robot:
        wire = Wire(robot)
        waist = link_named(robot, "j1_waist")
        with MotionRuntime.running(robot.master) as rt:
            start = rt.positions()
            limit = start[0] + 0.1
            drive_monitors.arm(waist, 0, "position", ">", limit, "quick_stop")
            assert robot.arm.nodes[0].store.value(0x2800, 3) == round(
                limit * waist.cfg.counts_per_unit)
            dev = rt.start_move(rt.prepare_move(go_from_here(start, [[0.3] + [0.0] * 5], 800)),
                                0b111111)
            rt.wait(dev, 5.0)
            assert dev.stopped_by == "hardware monitor 0 of j1_waist tripped (EMCY 0xFF20)"
            assert drive_monitors.tripped(waist) == 0b0001
            peak = robot.arm.nodes[0].drive.position
            assert limit < peak < limit + 0.05
            drive_monitors.disarm(waist, 0)
            assert drive_monitors.tripped(waist) == 0
        robot.clock.sleep(0.05)
        assert_all_disabled(robot, wire)


def test_a_torque_threshold_is_set_in_thousandths_of_the_rated_torque():
    with EmbeddedRobot() as robot:
        waist = link_named(robot, "j1_waist")
        drive_monitors.arm(waist, 2, "torque", "abs>", 0.5 * waist.rated_torque, "report")
        node = robot.arm.nodes[0]
        assert [node.store.value(0x2802, s) for s in (1, 2, 3, 4)] == [0x6077, 3, 500, 0]
        assert node.store.value(0x2810) == 0b0100
        drive_monitors.arm(waist, 2, "torque", ">", 0.25 * waist.rated_torque, "halt")
        assert node.store.value(0x2802, 3) == 250  # redefined: disabled, written, enabled
        assert node.store.value(0x2810) == 0b0100


def test_what_a_drive_does_not_have_or_a_word_it_does_not_know_is_refused():
    with EmbeddedRobot() as robot:
        waist = link_named(robot, "j1_waist")
        with pytest.raises(MasterError, match=r"has no hardware monitor 4 \(its EDS lists 4\)"
                                              r": monitor in software"):
            drive_monitors.arm(waist, 4, "position", ">", 0.1)
        with pytest.raises(MasterError, match="comparison '>=' is not one of >, <, abs>"):
            drive_monitors.arm(waist, 0, "position", ">=", 0.1)
        with pytest.raises(MasterError, match="quantity 'force' is not one of"):
            drive_monitors.arm(waist, 0, "force", ">", 0.1)
    assert drive_monitors.trip_number(0xFF23) == 3 and drive_monitors.trip_number(0x8611) is None


def test_a_plain_drive_has_none_and_the_host_is_told_to_monitor_in_software():
    from hal_hil.project import CONFIGS

    with EmbeddedRobot(CONFIGS / "robot_plain.yaml", rack=CONFIGS / "stanford_arm_plain.yaml"
                       ) as robot, pytest.raises(
            MasterError, match=r"has no hardware monitor 0 \(its EDS lists 0\)"):
        drive_monitors.arm(link_named(robot, "j1_waist"), 0, "position", ">", 0.1)
