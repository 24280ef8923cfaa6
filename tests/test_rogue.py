"""Rogue traffic (issue 10, scope 5): two nodes with one node id, frames on the master's own
COB-IDs that it did not send, configs that would share a COB-ID, and programs that cannot run
Python or reach files."""

from __future__ import annotations

import logging

import can
import pytest

from hal_hil.config import ConfigError, load_robot_config
from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.language import CompileError, compile_program
from hal_hil.motion import ERROR, MotionRuntime, go_from_here
from hal_hil.rogue import DuplicateWatch, ForeignWatch
from sim_bridge.inproc_bus import InProcessBus

OFFSETS = [[0.3, 0.2, 0.1, 0.4, -0.3, 0.5]]


# ---- the rule, directly -----------------------------------------------------------------------

def feed(w: DuplicateWatch, beats) -> list[str]:
    return [why for t, state in beats if (why := w.heartbeat(3, state, t)) is not None]


def test_one_node_with_reboots_and_late_heartbeats_is_not_two():
    w = DuplicateWatch(0.1)
    beats = [(0.1 * i, 0x05) for i in range(10)] + [(1.15, 0x05), (1.2, 0x05)]  # one late one
    assert not feed(w, beats)
    assert not feed(w, [(1.3, 0x00), (1.4, 0x7F), (1.5, 0x7F)])  # a reboot: pre-operational
    w.commanded(3)
    assert not feed(w, [(1.6, 0x05), (1.7, 0x05)])


def test_heartbeats_that_flip_back_uncommanded_are_two_nodes():
    w = DuplicateWatch(0.1)
    (why,) = feed(w, [(0.0, 0x05), (0.1, 0x05), (0.15, 0x7F), (0.2, 0x05)])
    assert why == ("two nodes answer as node 3: heartbeats flip back uncommanded within 100 ms "
                   "(state 0x05, then 0x7F, then 0x05)")
    w = DuplicateWatch(0.1)  # A's beat at 0.1 s lost: found at the next flip back
    assert feed(w, [(0.0, 0x05), (0.06, 0x7F), (0.16, 0x7F), (0.2, 0x05), (0.26, 0x7F)])


def test_a_commanded_state_change_is_no_flip():
    w = DuplicateWatch(0.1)
    assert not feed(w, [(0.0, 0x7F), (0.1, 0x7F)])
    w.commanded(3)  # NMT start, then stop, then start again
    assert not feed(w, [(0.12, 0x05)])
    w.commanded(3)
    assert not feed(w, [(0.14, 0x04)])
    w.commanded(0)
    assert not feed(w, [(0.16, 0x05)])


def test_a_starved_node_catching_up_is_one_node():
    """hal-sim in a slow guest, catching up, sent heartbeats 13 ms apart (measured by the soak
    on vcan): same state, nothing to tell two nodes by."""
    w = DuplicateWatch(0.1)
    assert not feed(w, [(0.013 * i, 0x05) for i in range(20)])


def test_an_operational_heartbeat_right_after_a_boot_up_is_a_second_node():
    w = DuplicateWatch(0.1)
    (why,) = feed(w, [(0.0, 0x05), (0.1, 0x00), (0.2, 0x05)])
    assert "after a boot-up with no NMT command since" in why


def test_foreign_frames_are_said_once_per_cob_id():
    f = ForeignWatch(frozenset({0x000, 0x203}))
    assert [f.heard(c) for c in (0x203, 0x183, 0x203, 0x000)] == [True, False, False, True]
    assert f.counts == {0x203: 2, 0x000: 1}


# ---- on the embedded arm ------------------------------------------------------------------------

def test_a_second_node_with_a_drives_id_ends_the_move_naming_it(caplog):
    with EmbeddedRobot() as robot:
        rt = MotionRuntime.running(robot.master)
        device = rt.start_move(rt.prepare_move(go_from_here(rt.positions(), OFFSETS, 800)),
                               0b111111)
        robot.clock.sleep(0.25)
        other = InProcessBus(robot.arm.channel_name)  # a pre-operational node also called 3
        wire = robot.arm.wire
        cancel = wire.call_every(100_000_000, lambda: other.send(can.Message(
            arbitration_id=0x703, data=b"\x7f", is_extended_id=False)),
            start_ns=wire.now_ns + 50_000_000)
        with caplog.at_level(logging.ERROR, logger="hal_hil.master"):
            rt.wait(device, 3.0)
        cancel()
        status = device.status()
        assert status["j3_boom"] & ERROR
        assert device.stopped_by.startswith("two nodes answer as node 3: heartbeats flip back")
        assert "two nodes answer as node 3" in caplog.text
        rt.shutdown()  # node 3 is lost for good: its stop cannot be confirmed by the host
        robot.clock.sleep(0.3)
        assert all(n.drive.brake.is_closed for n in robot.arm.nodes)
        other.shutdown()


def test_frames_on_the_masters_cob_ids_from_elsewhere_are_logged_as_foreign(caplog):
    with EmbeddedRobot() as robot, caplog.at_level(logging.WARNING, logger="hal_hil.master"):
        MotionRuntime.running(robot.master)
        other = InProcessBus(robot.arm.channel_name)
        for cid, data in ((0x203, b"\x0f\x00\x08"), (0x203, b"\x0f\x00\x08"), (0x000, b"\x81\x00"),
                          (0x603, b"\x40\x41\x60\x00\x00\x00\x00\x00")):
            other.send(can.Message(arbitration_id=cid, data=data, is_extended_id=False))
        robot.clock.sleep(0.05)
        assert {c: n for c, n in robot.master.foreign.counts.items()} == {
            0x203: 2, 0x000: 1, 0x603: 1}
        assert caplog.text.count("did not send: 203#0F0008") == 1
        assert robot.master.foreign.counts.get(0x080) is None  # its own SYNC is not foreign
        other.shutdown()


def test_a_joint_with_the_masters_node_id_is_refused(tmp_path):
    text = (CONFIGS / "robot.yaml").read_text().replace("node_id: 6,", "node_id: 127,")
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    for name in ("servo_drive.eds", "stanford_arm.xml"):
        (tmp_path / name).write_text((CONFIGS / name).read_text())
    with pytest.raises(ConfigError, match=r"joints\[5\]\.node_id: node id 127 is the master's"):
        load_robot_config(p)


@pytest.mark.parametrize("text", [
    'PRINT __import__("os");', 'PRINT OPEN("/etc/passwd");', 'PRINT EVAL("1+1");',
    'import os;', 'PRINT "{0.__class__}";\nx = 1;', 'INCLUDE "other.al";',
])
def test_a_program_cannot_run_python_or_reach_files(text):
    joints = load_robot_config(CONFIGS / "robot.yaml").joints
    try:
        code = compile_program(text, "t.al", joints)
    except CompileError as exc:  # refused, with its place
        assert str(exc).startswith("t.al:")
        return
    # compiled: only the language's own instructions, strings stay strings
    assert {i.op for i in code.instructions} <= {"PRINT", "ASSIGN", "TERMINATE", "WAIT"}
    assert all(a == ("str", "{0.__class__}") for i in code.instructions if i.op == "PRINT"
               for a in i.args[0])
