"""The rack on the MuJoCo arm, in virtual time on the in-process bus: six joints tracking in
CSP, brakes holding and letting go, SYNC lockstep and SYNC loss, byte-identical candump logs."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from firmware_model.cia402 import State
from sim_bridge.arm_demo import CspStreamer, quintic
from sim_bridge.config import ConfigError, load_rack_config
from sim_bridge.embedded import DEFAULT_CONFIG, EmbeddedArm
from sim_bridge.plant import JointSpec, MujocoPlant

SYNC_US = 10_000


class Host(CspStreamer):
    """The demo's small CSP master, at the tests' SYNC period."""

    def __init__(self, arm: EmbeddedArm) -> None:
        super().__init__(arm, SYNC_US)


@pytest.fixture
def arm():
    a = EmbeddedArm()
    yield a
    a.close()


def test_six_joints_track_a_trajectory_in_csp(arm):
    host = Host(arm)
    host.enable_csp()
    for _ in range(10):  # brakes open (40 ms), holding where they are
        host.cycle(list(arm.plant.qpos))
    q0 = arm.plant.qpos.copy()
    q1 = q0 + np.array([0.6, 0.4, 0.25, 0.8, -0.6, 1.0])
    duration = 1.5
    worst = np.zeros(6)
    n = int(duration / (SYNC_US * 1e-6)) + 50
    for k in range(n):
        t = k * SYNC_US * 1e-6
        target = [quintic(a, b, t / duration) for a, b in zip(q0, q1, strict=True)]
        host.cycle(target)
        # the target latched at this SYNC is reached over the next interpolation period
        err = np.abs(arm.plant.qpos - np.array(target))
        worst = np.maximum(worst, err)
    final = np.abs(arm.plant.qpos - q1)
    assert all(n.drive.sm.state == State.OPERATION_ENABLED for n in arm.nodes)
    # stated tracking error: 0.03 rad (revolute) / 10 mm (boom) along the whole move
    assert worst[[0, 1, 3, 4, 5]].max() < 0.03, worst
    assert worst[2] < 0.010, worst
    assert final.max() < 0.003, final


def test_closed_brakes_hold_the_unpowered_arm_and_open_brakes_let_it_fall():
    cfg = load_rack_config(DEFAULT_CONFIG)
    specs = [JointSpec(j.name, 1e6, j.brake.holding) for j in cfg.joints]
    plant = MujocoPlant(cfg.model, specs)
    plant.set_qpos([0.0, 0.3, 0.4, 0.0, 0.5, 0.0])
    q_start = plant.qpos.copy()
    for _ in range(2000):
        plant.step(0.001)
    assert np.abs(plant.qpos - q_start).max() < 2e-3  # held (friction-constraint creep only)
    for i in range(6):
        plant.set_brake(i, False)
    for _ in range(1000):
        plant.step(0.001)
    assert plant.qpos[1] > q_start[1] + 0.3  # the shoulder falls (boom tips down)


def test_a_brake_slips_when_the_load_exceeds_its_holding_torque():
    cfg = load_rack_config(DEFAULT_CONFIG)
    specs = [JointSpec(j.name, 1e6, 20.0 if j.name == "j2_shoulder" else j.brake.holding)
             for j in cfg.joints]
    plant = MujocoPlant(cfg.model, specs)
    plant.set_qpos([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])  # about 70 N m of gravity on the shoulder
    for _ in range(1000):
        plant.step(0.001)
    assert plant.qpos[1] > 0.2


def test_drives_in_switch_on_disabled_keep_the_arm_on_its_brakes(arm):
    arm.plant.set_qpos([0.0, 0.3, 0.4, 0.0, 0.5, 0.0])
    q = arm.plant.qpos.copy()
    arm.run_for(2.0)  # no SYNC: the rack free-runs; all brakes applied
    assert np.abs(arm.plant.qpos - q).max() < 2e-3
    assert all(n.drive.brake.is_closed for n in arm.nodes)


def test_lockstep_tpdo_carries_the_position_at_the_sync(arm):
    host = Host(arm)
    host.net.nmt.state = "OPERATIONAL"
    seen = []
    arm.host_bus.add_listener(lambda m: seen.append(m) if m.arbitration_id == 0x182 else None)
    arm.plant.set_qpos([0.0, 0.25, 0.0, 0.0, 0.0, 0.0])
    arm.run_for(0.003)  # free-running: the drives measure the new position at their ticks
    host.send(0x080, b"")
    assert len(seen) == 1  # TPDO1 of node 2 answered the SYNC at once
    sw, pos, _mode = struct.unpack("<HiB", bytes(seen[0].data))
    assert abs(pos - 0.25 * host.cpu[1]) < 1e-4 * host.cpu[1]  # (brake creep only)
    assert sw & 0x4F == 0x40 and sw & 0x200  # switch on disabled, remote


def test_sync_loss_faults_the_drives_and_closes_the_brakes(arm):
    host = Host(arm)
    host.enable_csp()
    for _ in range(20):
        host.cycle(list(arm.plant.qpos))
    assert all(n.drive.sm.state == State.OPERATION_ENABLED for n in arm.nodes)
    emcy = []
    arm.host_bus.add_listener(lambda m: emcy.append(m) if 0x81 <= m.arbitration_id <= 0x86
                              else None)
    arm.run_for(0.5)  # the master stops sending SYNC
    assert all(n.drive.sm.state == State.FAULT for n in arm.nodes)
    assert all(n.drive.brake.is_closed for n in arm.nodes)
    assert {struct.unpack_from("<H", bytes(m.data))[0] for m in emcy} == {0xFF10}


def test_remapped_rpdo_is_routed(arm):
    host = Host(arm)
    n = host.nodes[0]
    n.sdo[0x1400][1].raw = 0x80000000 | 0x201
    n.sdo[0x1400][1].raw = 0x250  # RPDO1 moved to another COB-ID
    host.net.nmt.state = "OPERATIONAL"
    host.send(0x250, struct.pack("<Hb", 0x06, 0))
    arm.run_for(0.01)
    assert arm.nodes[0].drive.sm.state == State.READY_TO_SWITCH_ON
    assert arm.nodes[1].drive.sm.state == State.SWITCH_ON_DISABLED


def _scripted_run(path) -> None:
    with EmbeddedArm(candump=path) as arm:
        host = Host(arm)
        host.enable_csp()
        q0 = arm.plant.qpos.copy()
        for k in range(60):
            host.cycle([q + 0.2 * math.sin(k * 0.05) for q in q0])


def test_the_same_run_twice_gives_byte_identical_candump_logs(tmp_path):
    a, b = tmp_path / "a.log", tmp_path / "b.log"
    _scripted_run(a)
    _scripted_run(b)
    assert a.read_bytes() == b.read_bytes()
    lines = a.read_text().splitlines()
    assert len(lines) > 800
    assert lines[0].startswith("(0000000000.") and " vcan0 701#00" in lines[0]


@pytest.mark.parametrize(("patch", "key"), [
    ("joints: 5", "joints"),
    ("model: nowhere.xml", "model"),
    ("bus: {sync_period_us: 1500}", "bus.sync_period_us"),
])
def test_config_errors_name_file_key_and_reason(tmp_path, patch, key):
    text = (DEFAULT_CONFIG.read_text() + "\n" + patch + "\n")
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    (tmp_path / "stanford_arm.xml").write_text((DEFAULT_CONFIG.parent / "stanford_arm.xml")
                                               .read_text())
    with pytest.raises(ConfigError) as err:
        load_rack_config(p)
    assert err.value.key == key and str(p) in str(err.value)


def test_duplicate_node_ids_are_refused(tmp_path):
    text = DEFAULT_CONFIG.read_text().replace("node_id: 2", "node_id: 1")
    p = tmp_path / "dup.yaml"
    p.write_text(text)
    (tmp_path / "stanford_arm.xml").write_text((DEFAULT_CONFIG.parent / "stanford_arm.xml")
                                               .read_text())
    with pytest.raises(ConfigError, match=r"joints\[1\]\.node_id: node id 1 is used twice"):
        load_rack_config(p)


def test_lost_master_heartbeat_faults_the_drives(arm):
    host = Host(arm)
    host.enable_csp()
    for _ in range(5):
        host.send(0x77F, b"\x05")  # the master's heartbeat (node 127, 0x1016 from the config)
        host.cycle(list(arm.plant.qpos))
    assert all(n.drive.sm.state == State.OPERATION_ENABLED for n in arm.nodes)
    codes = []
    arm.host_bus.add_listener(lambda m: codes.append(struct.unpack_from("<H", bytes(m.data))[0])
                              if 0x81 <= m.arbitration_id <= 0x86 else None)
    for _ in range(60):  # SYNC goes on, the heartbeat stops
        host.cycle(list(arm.plant.qpos))
    assert all(n.drive.sm.state == State.FAULT for n in arm.nodes)
    assert set(codes) == {0x8130}


# ---- real time: frames before physics (Rack.defer_ticks, what hal-sim on a real bus does) ----
def _enabled_host(arm: EmbeddedArm) -> Host:
    host = Host(arm)
    host.enable_csp()
    for _ in range(20):
        host.cycle(list(arm.plant.qpos))
    return host


def test_a_deferred_sync_answers_at_once_and_owes_its_servo_ticks(arm):
    host = _enabled_host(arm)
    rack = arm.rack
    rack.defer_ticks = True
    seen = []
    arm.host_bus.add_listener(lambda m: seen.append(m) if 0x181 <= m.arbitration_id <= 0x186
                              else None)
    before = [n.now_us for n in rack.nodes]
    rack_before = rack.time_us
    host.send(0x080, b"")
    assert len(seen) == 6  # the TPDOs went out with the SYNC
    sync_us = rack.last_sync_us  # the SYNC's bus time: the rack owes up to a period past it
    owed = rack.owed_ticks
    assert owed == (sync_us + SYNC_US - rack_before) // rack.servo_us and 9 <= owed <= 11
    assert [n.now_us for n in rack.nodes] == before  # no servo tick ran inside the SYNC
    assert rack.run_owed_ticks(4) == owed - 4
    assert [n.now_us for n in rack.nodes] == [t + 4000 for t in before]
    assert rack.run_owed_ticks(100) == 0
    assert [n.now_us for n in rack.nodes] == [t + owed * 1000 for t in before]
    assert sync_us + SYNC_US - rack.servo_us < rack.time_us <= sync_us + SYNC_US


def test_a_sync_first_runs_the_ticks_the_last_one_still_owes(arm):
    """A starved process (SYNCs come, no time to tick): each SYNC runs the previous period's
    ticks before it is served, so the drives never see two SYNCs more than a period apart in
    their own time (their SYNC monitoring stays quiet) and no tick is lost."""
    _enabled_host(arm)
    rack = arm.rack
    rack.defer_ticks = True
    host = Host(arm)
    host.send(0x080, b"")
    t0, dropped0 = rack.nodes[0].now_us + rack.owed_ticks * 1000, rack.dropped_ticks
    for _ in range(6):
        arm.wire.run_for(SYNC_US * 1e-6)  # bus time passes; the rack is given no time to tick
        host.send(0x080, b"")
        assert rack.owed_ticks in (10, 11)  # a period past the SYNC's bus time (frame times)
    # the ticks owed by the first five SYNCs ran before the next SYNC was served: no gap, none lost
    assert 5 * SYNC_US <= rack.nodes[0].now_us - t0 <= 5 * SYNC_US + 5 * rack.servo_us
    assert rack.dropped_ticks == dropped0
    assert all(n.drive.sm.state == State.OPERATION_ENABLED for n in rack.nodes)


# ---- issue 10's reproducers: a SYNC's work is bounded, plant time follows bus time ----------
def test_a_huge_sync_period_cannot_make_one_sync_cost_minutes(arm):
    """Reproducer: 601#23061000B4837F17 (0x1006 = 394 s), then SYNC: it used to run 394 s of
    physics at once. Now a SYNC runs at most Rack.MAX_LOCKSTEP_US ahead."""
    host = Host(arm)
    host.send(0x601, bytes.fromhex("23061000B4837F17"))
    arm.run_for(0.01)
    assert arm.nodes[0].sync_period_us == 0x177F83B4
    bus_us = arm.wire.now_ns // 1000
    host.send(0x080, b"")
    assert arm.rack.time_us - bus_us <= arm.rack.MAX_LOCKSTEP_US + arm.rack.servo_us


def test_a_reset_node_after_a_long_sync_period_is_back_at_once(arm):
    """Reproducer: 601#2306100040420F00 (0x1006 = 1 s), 080#, 000#8100: node 1 used to stay in
    Not ready to switch on, silent, for 1.1 s of bus time."""
    host = Host(arm)
    host.send(0x601, bytes.fromhex("2306100040420F00"))
    arm.run_for(0.01)
    host.send(0x080, b"")
    arm.run_for(0.001)
    host.send(0x000, bytes([0x81, 0]))
    arm.run_for(0.02)
    assert arm.nodes[0].drive.sm.state == State.SWITCH_ON_DISABLED
    assert abs(arm.rack.time_us - arm.wire.now_ns // 1000) <= arm.rack.MAX_LOCKSTEP_US


def test_plant_time_follows_bus_time_under_random_syncs(arm):
    """SYNCs at random instants (a fuzzer's, 3 % of its frames): the rack runs at most a period
    ahead of the bus and never falls behind it by a servo tick (issue 10: 12-41 s drift)."""
    import random

    rng = random.Random(10)
    host = Host(arm)
    rack = arm.rack
    for _ in range(300):
        arm.run_for(rng.choice([0.0002, 0.001, 0.003, 0.02, 0.05]))
        if rng.random() < 0.5:
            host.send(0x080, b"")
        bus_us = arm.wire.now_ns // 1000
        assert -rack.servo_us < rack.time_us - bus_us <= \
            rack.expected_sync_period_us() + rack.servo_us, (rack.time_us, bus_us)
