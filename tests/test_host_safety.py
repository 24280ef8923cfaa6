"""The host never leaves a drive enabled, and drives a drive from what its EDS says
(embedded arm, virtual time; every stop asserted on the frames of the bus)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import can
import numpy as np
import pytest

from hal_hil import cia402
from hal_hil.cli import main
from hal_hil.drives import interpolation_period
from hal_hil.embedded import CONFIGS, EmbeddedRobot
from hal_hil.motion import ERROR, STARTED, TERMINATED, MotionRuntime, go_from_here
from hal_hil.trajectory import plan_at

OFFSETS = [[0.3, 0.2, 0.1, 0.4, -0.3, 0.5], [0.6, 0.4, 0.25, 0.8, -0.6, 1.0]]


class Wire:
    """Every frame on the channel, with the last controlword and statusword per node."""

    def __init__(self, robot: EmbeddedRobot) -> None:
        self.frames: list[can.Message] = []
        robot.arm.wire.monitors.append(self.frames.append)

    def last(self, can_id: int) -> bytes | None:
        for msg in reversed(self.frames):
            if msg.arbitration_id == can_id:
                return bytes(msg.data)
        return None

    def controlword(self, node: int) -> int | None:
        d = self.last(0x200 + node)
        return None if d is None else struct.unpack_from("<H", d)[0]

    def statusword(self, node: int) -> int:
        return struct.unpack_from("<H", self.last(0x180 + node))[0]


def copy_configs(tmp_path: Path, robot_text: str, eds_text: str | None = None) -> Path:
    p = tmp_path / "robot.yaml"
    p.write_text(robot_text)
    (tmp_path / "servo_drive.eds").write_text(eds_text or (CONFIGS / "servo_drive.eds")
                                              .read_text())
    (tmp_path / "stanford_arm.xml").write_text((CONFIGS / "stanford_arm.xml").read_text())
    return p


def assert_all_disabled(robot: EmbeddedRobot, wire: Wire, nodes=range(1, 7)) -> None:
    for n in nodes:
        assert wire.controlword(n) == cia402.DISABLE_VOLTAGE, n
        assert cia402.state_of(wire.statusword(n)) is cia402.State.SWITCH_ON_DISABLED, n
        assert robot.arm.nodes[n - 1].drive.brake.is_closed, n


@pytest.mark.parametrize("period_us", [5000, 10000, 20000])
def test_the_arm_moves_at_each_sync_period_with_the_default_settle(tmp_path, period_us):
    text = (CONFIGS / "robot.yaml").read_text().replace(
        "sync_period_us: 10000", f"sync_period_us: {period_us}")
    with EmbeddedRobot(copy_configs(tmp_path, text)) as robot:
        rt = MotionRuntime.running(robot.master)
        go = go_from_here(rt.positions(), OFFSETS, 600)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        rt.wait(device, 4.0)
        assert device.status() == {n: STARTED | TERMINATED for n in rt.names}
        rest = np.array(list(rt.terminate(device).values()))
        assert np.abs(rest - np.array(go.vias[-1].positions)).max() < 0.004
        for node in robot.arm.nodes:
            value, exponent = node.store.value(0x60C2, 1), node.store.value(0x60C2, 2)
            assert round(value * 10.0 ** exponent * 1e6) == period_us
            assert node.store.value(0x1006) == period_us


def test_interpolation_period_is_exact():
    assert interpolation_period(10000) == (1, -2)
    assert interpolation_period(7000) == (7, -3)
    assert interpolation_period(500) == (5, -4)
    assert interpolation_period(2550) == (255, -5)


def test_an_exception_in_a_program_leaves_every_drive_disabled():
    with EmbeddedRobot() as robot:
        wire = Wire(robot)
        with pytest.raises(ZeroDivisionError), MotionRuntime.running(robot.master) as rt:
            rt.start_move(rt.prepare_move(go_from_here(rt.positions(), OFFSETS, 800)),
                          0b111111)
            robot.clock.sleep(0.4)  # mid-move, brakes open
            assert not robot.arm.nodes[0].drive.brake.is_closed
            _ = 1 / 0
        robot.clock.sleep(0.05)
        assert_all_disabled(robot, wire)


def test_a_drive_that_reboots_and_refuses_its_configuration_ends_the_device(monkeypatch):
    from canopen.sdo import SdoAbortedError

    with EmbeddedRobot() as robot:
        wire = Wire(robot)
        rt = MotionRuntime.running(robot.master)
        device = rt.start_move(rt.prepare_move(go_from_here(rt.positions(), OFFSETS, 800)),
                               0b111111)
        robot.clock.sleep(0.3)
        node4 = robot.arm.nodes[3]

        mapping = node4.store._handlers[0x1A00]

        def refuse(sub, value):  # a drive that came back wrong: it refuses TPDO1's entry 1
            if sub == 1:
                raise SdoAbortedError(0x06040041)
            mapping(sub, value)

        monkeypatch.setitem(node4.store._handlers, 0x1A00, refuse)
        robot.master.nmt(0x81, 4)  # node 4 resets (a power glitch, say)
        rt.wait(device, 3.0)
        status = device.status()
        assert status["j4_wrist_roll"] & ERROR
        assert "0x1A00:01" in device.failures["j4_wrist_roll"]
        assert "06040041" in device.failures["j4_wrist_roll"]
        assert robot.master.joints[4].failed
        rt.shutdown()
        robot.clock.sleep(0.05)
        assert_all_disabled(robot, wire, nodes=[1, 2, 3, 5, 6])
        assert cia402.state_of(node4.drive.statusword) is cia402.State.SWITCH_ON_DISABLED


def test_a_drive_refusing_a_pdo_mapping_at_boot_is_one_line_and_exit_2(tmp_path, capsys):
    # the host's copy of the EDS claims 0x6076 is mappable; the drive says it is not
    eds = (CONFIGS / "servo_drive.eds").read_text()
    block = re.search(r"\[6076\]\n(.*?)\n\n", eds, re.S)
    assert block and "PDOMapping=0" in block.group(1)
    eds = eds.replace(block.group(0), block.group(0).replace("PDOMapping=0", "PDOMapping=1"))
    text = (CONFIGS / "robot.yaml").read_text().replace(
        "mode: csp, drive: *sim}\n  - {name: j2",
        "mode: csp,\n     drive: {pdo: {tpdo2: ['0x6076']}}}\n  - {name: j2", 1)
    cfg = copy_configs(tmp_path, text, eds)
    assert main(["--config", str(cfg), "--out", str(tmp_path / "run"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert re.search(r"node 1 \(j1_waist\) refused 0x1A01:01 = .*abort 0x06040041", err[0])


def test_a_profile_the_eds_cannot_honour_is_refused_before_any_frame(tmp_path, capsys):
    text = (CONFIGS / "robot.yaml").read_text().replace(
        "mode: csp, drive: *sim}\n  - {name: j2",
        "mode: csp,\n     drive: {pdo: {tpdo2: ['0x2101']}}}\n  - {name: j2", 1)
    assert main(["--config", str(copy_configs(tmp_path, text)), "--no-plots",
                 "--out", str(tmp_path / "run"), "--out", str(tmp_path / "run"),
                 "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hal-hil: joint j1_waist: tpdo2 maps 0x2101:00, which the drive's EDS "
                   "says is not PDO-mappable"]


def test_a_failed_move_stops_every_drive_and_exits_1(tmp_path, capsys):
    # a position window no joint can hold: the move never terminates and times out
    text = (CONFIGS / "robot.yaml").read_text().replace(
        "mode: csp, drive: *sim}\n  - {name: j2",
        "mode: csp,\n     drive: {position_window: 1.0e-9}}\n  - {name: j2", 1)
    log = tmp_path / "run.log"
    assert main(["--config", str(copy_configs(tmp_path, text)), "--no-plots",
                 "--out", str(tmp_path / "run"),
                 "--candump", str(log)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "j1_waist" in err[0], err
    frames = list(can.CanutilsLogReader(str(log)))
    for n in range(1, 7):
        cws = [struct.unpack_from("<H", bytes(f.data))[0] for f in frames
               if f.arbitration_id == 0x200 + n]
        sws = [struct.unpack_from("<H", bytes(f.data))[0] for f in frames
               if f.arbitration_id == 0x180 + n]
        assert cws[-1] == cia402.DISABLE_VOLTAGE
        assert cia402.state_of(sws[-1]) is cia402.State.SWITCH_ON_DISABLED


def track_worst(robot: EmbeddedRobot, device, move, lag: int = 2) -> np.ndarray:
    """Worst |measured - planned| per joint while the device runs (CSP latency ``lag``)."""
    period = robot.config.sync_period_us * 1e-6
    worst = np.zeros(len(move.location))
    while not device.finished:
        robot.clock.sleep(period)
        t = (robot.master.sync_count - device.start_sync - lag) * period
        if t >= 0:
            plan = np.array([plan_at(table, t)[0] for table in move.location])
            meas = np.array([lk.position for lk in robot.master.joints.values()])
            worst = np.maximum(worst, np.abs(meas - plan))
        assert robot.clock.now() < 15.0
    return worst


@pytest.mark.parametrize("kind", ["plain", "mixed"])
def test_the_host_moves_plain_and_mixed_racks(kind):
    robot_cfg, rack_cfg = CONFIGS / f"robot_{kind}.yaml", CONFIGS / f"stanford_arm_{kind}.yaml"
    with EmbeddedRobot(robot_cfg, rack_cfg) as robot:
        wire = Wire(robot)
        rt = MotionRuntime.running(robot.master)
        start = np.array(rt.positions())
        first_plain = 0 if kind == "plain" else 3
        assert np.abs(start[first_plain:]).min() > 0.1  # the plain drives start off zero
        go = go_from_here(start, OFFSETS, 800)
        move = rt.prepare_move(go)
        device = rt.start_move(move, 0b111111)
        worst = track_worst(robot, device, move)
        assert device.status() == {n: STARTED | TERMINATED for n in rt.names}
        rest = np.array(list(rt.terminate(device).values()))
        assert np.abs(rest - np.array(go.vias[-1].positions)).max() < 0.004
        # without feed-forward the drives' PID alone tracks: 0.06 rad / 10 mm
        assert worst[[0, 1, 3, 4, 5]].max() < 0.06, worst
        assert worst[2] < 0.01, worst
        plain = [n for n in range(1, 7) if robot.arm.nodes[n - 1].od[0x1018][1].default
                 == 0xABC]
        assert plain == ([1, 2, 3, 4, 5, 6] if kind == "plain" else [4, 5, 6])
        for n in plain:  # nothing manufacturer-specific, no torque offset went to them
            assert robot.master.joints[n].layout.feed_forward == "off"
        assert any("feed-forward off" in note for note in robot.master.notes)
    assert_all_disabled(robot, wire)


def test_segment_mode_on_a_plain_drive_is_refused_at_configuration(capsys):
    assert main(["--config", str(CONFIGS / "robot_plain.yaml"), "--rack",
                 str(CONFIGS / "stanford_arm_plain.yaml"), "--mode", "segments"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "hal-hil: joint j1_waist: the drive's EDS does not offer mode -1"), err
    assert "0x2100" in err[0]


def test_host_swing_time_deflects_streamed_targets_for_a_drive_without_tracks():
    with EmbeddedRobot(CONFIGS / "robot_plain.yaml", CONFIGS / "stanford_arm_plain.yaml") \
            as robot:
        rt = MotionRuntime.running(robot.master)
        boom = rt.drivers[2]
        l1, w1 = robot.config.joints[2].limits[0], robot.config.joints[2].tracks[0]
        assert boom.deflect(w1 + 0.01) == w1 + 0.01
        assert l1 < boom.deflect(l1 - 0.05) < w1  # never at or past the limit
        start = np.array(rt.positions())
        # the boom asked to 0.005 m, inside its track [0, 0.02]: the host deflects it
        go = go_from_here(start, [[0, 0, 0.005 - start[2], 0, 0, 0]], 800)
        device = rt.start_move(rt.prepare_move(go), 0b111111)
        rt.wait(device, 4.0)
        rest = rt.terminate(device)["j3_boom"]
        assert rest == pytest.approx(boom.deflect(0.005), abs=5e-4)
        assert rest > 0.005 + 0.002


def test_a_profile_can_map_more_feedback_and_the_host_decodes_it(tmp_path):
    text = (CONFIGS / "robot.yaml").read_text().replace(
        "mode: csp, drive: *sim}\n  - {name: j2",
        "mode: csp,\n     drive: {pdo: {tpdo2: ['0x606C', '0x6077']}}}\n  - {name: j2", 1)
    with EmbeddedRobot(copy_configs(tmp_path, text)) as robot:
        rt = MotionRuntime.running(robot.master)
        device = rt.start_move(rt.prepare_move(go_from_here(rt.positions(), OFFSETS, 600)),
                               0b111111)
        robot.clock.sleep(0.5)
        link = robot.master.joints[1]
        assert link.layout.tpdos["tpdo2"].cob_id == 0x281
        velocity = link.value(0x606C) / link.cfg.counts_per_unit
        assert velocity == pytest.approx(link.estimator.jcb.velocity, rel=0.2, abs=0.02)
        assert link.value(0x6077) != 0
        rt.wait(device, 4.0)
