"""The host on the embedded arm (in-process bus, virtual time): boot and configure six drives,
move all joints through a multi-segment trajectory in both drive modes, and survive a lost
heartbeat, an EMCY and a drive that reboots mid-run."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from hal_hil.config import ConfigError, load_robot_config
from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.master import MasterError
from hal_hil.motion import ERROR, STARTED, STOPPED, TERMINATED, MotionRuntime, go_from_here
from hal_hil.trajectory import GoTable, TrajectoryError, Via, plan_at

OFFSETS = [np.array([0.3, 0.2, 0.1, 0.4, -0.3, 0.5]), np.array([0.6, 0.4, 0.25, 0.8, -0.6, 1.0])]


def robot_yaml(tmp_path: Path, mode: str) -> Path:
    text = (CONFIGS / "robot.yaml").read_text().replace("mode: csp", f"mode: {mode}")
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    for name in ("servo_drive.eds", "stanford_arm.xml"):
        (tmp_path / name).write_text((CONFIGS / name).read_text())
    return p


def start(robot: EmbeddedRobot) -> tuple[MotionRuntime, GoTable]:
    rt = MotionRuntime.running(robot.master)
    return rt, go_from_here(rt.positions(), OFFSETS, 800)


def track(robot: EmbeddedRobot, rt: MotionRuntime, device, move) -> np.ndarray:
    """Worst |measured - planned| per joint while the device runs (sampled at SYNC)."""
    worst = np.zeros(6)
    period = robot.config.sync_period_us * 1e-6
    tracks = np.array([j.tracks for j in robot.config.joints])
    while not device.finished:
        robot.clock.sleep(period)
        # latency from plan to measurement: in CSP the target latched at SYNC k is reached
        # over the next interpolation period and seen in the TPDO after that (2 periods); in
        # segment mode the drive runs the table itself from the start SYNC (none)
        lag = 2 if device.drivers[0].mode == 8 else 0
        t = (robot.master.sync_count - device.start_sync - lag) * period
        if t < 0:
            continue
        plan = np.array([plan_at(table, t)[0] for table in move.location])
        meas = np.array([link.position for link in robot.master.joints.values()])
        # inside a warning track the drive deflects the set point on purpose (the seed's
        # swing-time formula): tracking is judged between the tracks
        inside = (plan > tracks[:, 0]) & (plan < tracks[:, 1])
        worst = np.maximum(worst, np.where(inside, np.abs(meas - plan), 0.0))
        assert robot.clock.now() < 10.0
    return worst


@pytest.mark.parametrize("mode", ["csp", "segments"])
def test_all_six_joints_through_a_multi_segment_move(tmp_path, mode):
    with EmbeddedRobot(robot_yaml(tmp_path, mode)) as robot:
        rt, go = start(robot)
        move = rt.prepare_move(go)
        device = rt.start_move(move, 0b111111)
        assert device.jcount == 6 and device.rcount == 6
        worst = track(robot, rt, device, move)
        assert device.status() == {n: STARTED | TERMINATED for n in rt.names}
        rest = rt.terminate(device)
        goal = np.array(go.vias[-1].positions)
        assert np.abs(np.array(list(rest.values())) - goal).max() < 0.004
        assert all(n.drive.brake.is_closed for n in robot.arm.nodes)
        # stated tracking error (TPDO positions against the plan, one SYNC of latency
        # allowed): 0.03 rad on the revolute joints, 10 mm on the boom
        assert worst[[0, 1, 3, 4, 5]].max() < 0.03, worst
        assert worst[2] < 0.01, worst


def test_csp_uses_only_standard_cia402_objects():
    sdo_indices: set[int] = set()
    with EmbeddedRobot() as robot:
        def spy(msg):
            if 0x601 <= msg.arbitration_id <= 0x67F and msg.data[0] & 0xE0 in (0x20, 0x40):
                sdo_indices.add(struct.unpack_from("<H", bytes(msg.data), 1)[0])
        robot.arm.wire.monitors.append(spy)
        rt, go = start(robot)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        rt.wait(device, 5.0)
        rt.terminate(device)
    # the one manufacturer object is the warning tracks, which this drive's EDS has (the host
    # writes robot.yaml's W1/W2/L1/L2 there instead of deflecting the targets itself)
    manufacturer = sorted(i for i in sdo_indices if 0x2000 <= i <= 0x5FFF)
    assert manufacturer == [0x2500], [hex(i) for i in manufacturer]
    assert {0x1018, 0x1400, 0x1600, 0x1800, 0x1A00, 0x1017, 0x1016, 0x1006, 0x60C2, 0x6076} \
        <= sdo_indices


def test_a_lost_heartbeat_stops_the_device():
    from sim_bridge.inproc_bus import FaultRule

    with EmbeddedRobot() as robot:
        rt, go = start(robot)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        robot.clock.sleep(0.3)
        robot.arm.wire.faults.append(FaultRule("drop", can_id=0x703, count=10**6))
        rt.wait(device, 3.0)
        status = device.status()
        assert status["j3_boom"] & ERROR
        assert all(status[n] & STOPPED for n in rt.names if n != "j3_boom")
        assert device.stopped_by == "j3_boom lost"


def test_an_emcy_turns_into_a_joint_error_with_its_code():
    with EmbeddedRobot() as robot:
        rt, go = start(robot)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        robot.clock.sleep(0.3)
        robot.master.write(robot.master.joints[2], 0x2700, 0, 0x4310)  # simulated fault
        rt.wait(device, 3.0)
        assert device.status()["j2_shoulder"] & ERROR
        assert device.errors == {"j2_shoulder": 0x4310}
        assert device.stopped_by == "EMCY 0x4310 from j2_shoulder"


def test_a_drive_that_reboots_mid_run_is_handled():
    with EmbeddedRobot() as robot:
        rt, go = start(robot)
        m = robot.master
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        robot.clock.sleep(0.3)
        m.send(0x000, bytes([0x81, 4]))  # node 4 resets (a power glitch, say)
        rt.wait(device, 3.0)
        assert device.status()["j4_wrist_roll"] & ERROR
        assert m.service() == []  # wait re-configured and started it already
        assert not device.failures
        robot.clock.sleep(0.3)
        link = m.joints[4]
        assert not link.lost and link.nmt_state == 0x05 and link.tpdo_count > 0
        assert robot.arm.nodes[3].store.value(0x1017) == robot.config.node_heartbeat_ms


def test_a_move_beyond_a_limit_is_refused_naming_joint_and_segment():
    with EmbeddedRobot() as robot:
        rt, go = start(robot)
        up = np.asarray(go.start) + np.array([0, 0, 0.7, 0, 0, 0])
        far = GoTable(go.start, (Via(tuple(up), 500),))
        with pytest.raises(TrajectoryError, match=r"joint j3_boom, segment 0: .* above L2"):
            rt.prepare_move(far)


def test_boot_names_the_missing_node(tmp_path):
    text = (CONFIGS / "robot.yaml").read_text().replace("node_id: 6,", "node_id: 9,")
    p = tmp_path / "robot.yaml"
    p.write_text(text)
    for name in ("servo_drive.eds", "stanford_arm.xml"):
        (tmp_path / name).write_text((CONFIGS / name).read_text())
    with EmbeddedRobot(p) as robot, pytest.raises(MasterError, match=r"node\(s\) \[9\]"):
        robot.master.boot(timeout_s=0.5)


@pytest.mark.parametrize(("old", "new", "key"), [
    ("mode: csp,", "mode: fast,", "joints[0].mode"),
    ("sync_period_us: 10000", "sync_period_us: 10", "bus.sync_period_us"),
    ("limits: [-2.9, 2.9], warning_margin: 0.1, mode: csp, drive: *sim}\n  - {name: j2",
     "limits: [2.9, -2.9], warning_margin: 0.1, mode: csp, drive: *sim}\n  - {name: j2",
     "joints[0].limits"),
    ("drive: *sim}\n  - {name: j2", "drive: {feed_forward: maybe}}\n  - {name: j2",
     "joints[0].drive.feed_forward"),
    ("drive: *sim}\n  - {name: j2", "drive: {pdo: {rpdo9: []}}}\n  - {name: j2",
     "joints[0].drive.pdo.rpdo9"),
    ("drive: *sim}\n  - {name: j2", "drive: {brake_open_bit: 10}}\n  - {name: j2",
     "joints[0].drive.brake_open_bit"),
    ("drive: *sim}\n  - {name: j2", "drive: {startup_sdo: [{index: zz, value: 1}]}}\n  - {name: j2",
     "joints[0].drive.startup_sdo[0].index"),
    ("drive: *sim}\n  - {name: j2", "drive: {brakes: 1}}\n  - {name: j2",
     "joints[0].drive.brakes"),
])
def test_config_errors_name_file_key_and_reason(tmp_path, old, new, key):
    p = robot_yaml(tmp_path, "csp")
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_robot_config(p)
    assert err.value.key == key and str(p) in str(err.value)


def test_segment_mode_starts_every_joint_on_the_same_sync(tmp_path):
    with EmbeddedRobot(robot_yaml(tmp_path, "segments")) as robot:
        rt, go = start(robot)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        robot.clock.sleep(0.5)
        elapsed = {n.drive.segments.follower.loc_elapsed_us for n in robot.arm.nodes}
        assert len(elapsed) == 1 and elapsed.pop() > 0
        rt.wait(device, 5.0)
        assert {link.then_tag for link in robot.master.joints.values()} == {2}


def test_joint_control_blocks_follow_the_move():
    with EmbeddedRobot() as robot:
        rt, go = start(robot)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        robot.clock.sleep(1.2)  # into the second segment
        jcb = robot.master.joints[2].estimator.jcb
        assert jcb.drive == "cyclic synchronous position" and jcb.traj == 1
        assert abs(jcb.torque) > 10.0  # the shoulder's feed-forward carries the boom
        assert jcb.velocity != 0.0 and jcb.theta == pytest.approx(
            robot.master.joints[2].position, abs=0.01)
        rt.wait(device, 5.0)
