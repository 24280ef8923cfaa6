"""The plain drive profile: a standard-only CiA 402 drive (configs/plain_drive.eds), as another
vendor would build it. Internal parameters off the bus, PP and CSP only, no bit 10 in CSP, no
bit 14, no warning tracks; per joint in the rack config (profile, initial_position)."""

from __future__ import annotations

import json
import logging
import math
import struct

import canopen
import numpy as np
import pytest

from firmware_model import FULL_PROFILE, PLAIN_EDS, PLAIN_PROFILE, DriveProfile, ServoNode
from firmware_model.cia402 import State
from firmware_model.drive_profile import profile_named
from sim_bridge.arm_demo import CspStreamer, quintic
from sim_bridge.config import ConfigError, load_rack_config
from sim_bridge.embedded import EmbeddedArm
from sim_bridge.rigid_joint import RigidJoint
from sim_bridge.virtual_link import VirtualLink
from tests import conftest
from tests.conftest import NODE_ID, Rig

ROOT = PLAIN_EDS.parent
PLAIN_ARM = ROOT / "stanford_arm_plain.yaml"
MIXED_ARM = ROOT / "stanford_arm_mixed.yaml"
CPU = 1e6  # counts per rad: the internal 0x2010:01 default
NOT_IN_OD = 0x06020000
SDO_RX = 0x600 + NODE_ID


def make_rig(profile: DriveProfile = PLAIN_PROFILE, **joint_kw) -> Rig:
    """conftest's rig, with a plain node by default."""
    return conftest.make_rig(profile=profile, **joint_kw)


@pytest.fixture
def plain() -> Rig:
    return make_rig()


def upload_abort(rig: Rig, index: int, sub: int) -> int:
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo.upload(index, sub)
    return err.value.code


def download_abort(rig: Rig, index: int, sub: int, data: bytes) -> int:
    with pytest.raises(canopen.SdoAbortedError) as err:
        rig.master.sdo.download(index, sub, data)
    return err.value.code


def last_reply(rig: Rig) -> bytes:
    return [d for _t, c, d in rig.link.frames if c == 0x580 + NODE_ID][-1]


def csp_cycle(rig: Rig, target: float) -> None:
    rig.master.sdo[0x607A].raw = round(target * CPU)
    rig.link.sync()
    rig.run(0.01)


# ---- the public object dictionary ----------------------------------------------------------------
def test_identity_is_the_plain_eds(plain):
    sdo = plain.master.sdo
    assert sdo[0x1000].raw == 0x00020192
    assert sdo[0x1018][1].raw == 0x00000ABC
    assert sdo[0x1018][2].raw == 0x00005020
    assert sdo[0x1018][4].raw == 0x50200000 + NODE_ID
    assert sdo[0x1008].raw == "plain CiA 402 drive"
    assert sdo[0x6502].raw == 0x00000081
    assert sdo[0x6060].raw == 0 and sdo[0x6061].raw == 0  # no mode at power-on
    full = make_rig(FULL_PROFILE)
    assert full.master.sdo[0x1018][2].raw == 0x00000402  # the full drive is another product


@pytest.mark.parametrize(("index", "sub"), [
    (0x2010, 1), (0x2100, 0), (0x60B2, 0), (0x2400, 1), (0x2600, 3), (0x2310, 0),
    (0x6071, 0), (0x2010, 7),
])
def test_internal_objects_do_not_exist_on_the_bus(index, sub):
    rig = make_rig()
    rig.enable(mode=8)
    csp_cycle(rig, 0.0)
    sw = rig.master.sdo[0x6041].raw
    assert sw & 0x6F == 0x27  # Operation enabled
    assert upload_abort(rig, index, sub) == NOT_IN_OD
    assert last_reply(rig)[:4] == bytes([0x80, index & 0xFF, index >> 8, sub])
    assert download_abort(rig, index, sub, b"\x00\x00\x80\x3f") == NOT_IN_OD
    assert download_abort(rig, index, sub, bytes(32)) == NOT_IN_OD  # segmented: at initiate
    # the node still answers and has kept its state
    assert rig.master.sdo[0x6041].raw == sw
    assert rig.drive.sm.state == State.OPERATION_ENABLED
    assert rig.drive.params.counts_per_unit == CPU
    csp_cycle(rig, 0.0)
    assert rig.master.sdo[0x6041].raw == sw


def test_the_full_drive_does_have_them():
    rig = make_rig(FULL_PROFILE)
    assert rig.master.sdo.upload(0x2010, 1) == struct.pack("<f", CPU)
    assert rig.master.sdo.upload(0x60B2, 0) == b"\0\0"


def test_internal_writes_are_refused_whole(plain):
    """A simulated fault (0x2700), a table (block download), the scaling: none takes effect."""
    assert download_abort(plain, 0x2700, 0, b"\x34\x12") == NOT_IN_OD
    assert not plain.drive.faulted and plain.drive.error_code == 0
    table = bytes(32)
    with pytest.raises(canopen.SdoAbortedError) as err, \
            plain.master.sdo.open(0x2100, 0, "wb", size=len(table), block_transfer=True) as f:
        f.write(table)
    assert err.value.code == NOT_IN_OD
    assert plain.drive.segments.location_table == ()
    plain.link.deliver(SDO_RX, bytes([0xA4, 0x00, 0x21, 0, 127, 0, 0, 0]))  # block upload
    assert struct.unpack_from("<I", last_reply(plain), 4)[0] == NOT_IN_OD
    assert download_abort(plain, 0x2010, 1, struct.pack("<f", 1.0)) == NOT_IN_OD
    assert plain.drive.params.counts_per_unit == CPU
    assert plain.master.sdo[0x6041].raw & 0x4F == 0x40


def test_commissioned_internal_parameters_survive_reset_node_and_stay_hidden():
    joint = RigidJoint()
    node = ServoNode(NODE_ID, joint, profile=PLAIN_PROFILE,
                     stored=[(0x2010, 1, 2e6), (0x2400, 1, 500.0)])
    link = VirtualLink([node], joint.step)
    master = link.add_master(NODE_ID, PLAIN_EDS)
    link.power_on()
    link.run(ticks=1)
    link.deliver(0x000, bytes([0x81, NODE_ID]))  # reset node
    link.run(ticks=1)
    assert node.drive.params.counts_per_unit == 2e6
    assert node.drive.servo.gains.kp == 500.0
    rig = Rig(node, joint, link, master)
    assert upload_abort(rig, 0x2010, 1) == NOT_IN_OD
    joint.q = 0.5
    link.run(ticks=2)
    assert master.sdo[0x6064].raw == 1_000_000  # 0.5 rad at 2e6 counts/rad


# ---- PDO mapping ---------------------------------------------------------------------------------
def test_mapping_an_internal_object_is_refused_and_the_old_mapping_kept(plain):
    sdo = plain.master.sdo
    assert sdo[0x1601][0].raw == 1 and sdo[0x1601][1].raw == 0x607A0020
    sdo[0x1401][1].raw = 0x80000000 | (0x300 + NODE_ID)  # RPDO2 invalid
    sdo[0x1601][0].raw = 0
    assert plain.abort_code(0x1601, 2, 0x60B20010) == NOT_IN_OD  # torque offset: not here
    assert plain.abort_code(0x1601, 2, 0x23000010) == NOT_IN_OD
    assert plain.abort_code(0x1601, 2, 0x65020020) == 0x06040041  # present, not mappable
    assert sdo[0x1601][2].raw == 0
    sdo[0x1601][0].raw = 1
    sdo[0x1401][1].raw = 0x300 + NODE_ID
    assert [sdo[0x1601][i].raw for i in (0, 1, 2)] == [1, 0x607A0020, 0]
    # TPDO3 is disabled and empty; a manufacturer entry cannot go in
    assert sdo[0x1802][1].raw & 0x80000000 and sdo[0x1A02][0].raw == 0
    assert plain.abort_code(0x1A02, 1, 0x23100008) == NOT_IN_OD
    # and the RPDO2 in use carries the target position alone (4 bytes)
    plain.link.deliver(0x000, bytes([0x01, NODE_ID]))
    plain.master.sdo[0x6060].raw = 8
    plain.link.deliver(0x300 + NODE_ID, struct.pack("<i", 12345))
    plain.link.sync()
    assert plain.drive.target_position * plain.drive.params.counts_per_unit == 12345


def test_the_full_drive_maps_the_torque_offset():
    rig = make_rig(FULL_PROFILE)
    sdo = rig.master.sdo
    sdo[0x1401][1].raw = 0x80000000 | (0x300 + NODE_ID)
    sdo[0x1601][0].raw = 0
    sdo[0x1601][2].raw = 0x60B20010
    assert sdo[0x1601][2].raw == 0x60B20010


# ---- modes and statusword ------------------------------------------------------------------------
def test_segment_table_mode_is_refused(plain):
    assert plain.abort_code(0x6060, None, -1) == 0x06090030
    plain.run(ticks=2)
    assert plain.master.sdo[0x6060].raw == 0 and plain.drive.mode == 0
    assert plain.abort_code(0x6060, None, 3) == 0x06090030  # profile velocity: not either
    for mode in (1, 8, 0):
        plain.master.sdo[0x6060].raw = mode
        plain.run(ticks=1)
        assert plain.master.sdo[0x6061].raw == mode
    full = make_rig(FULL_PROFILE)
    full.master.sdo[0x6060].raw = -1  # the full drive has it
    full.run(ticks=1)
    assert full.master.sdo[0x6061].raw == -1


def test_profile_modes_match_the_supported_drive_modes_object():
    bits = {1: 0, 8: 7, 10: 9, -1: 16}  # CiA 402 6.3.3 (bit 16: manufacturer)
    for profile in (FULL_PROFILE, PLAIN_PROFILE):
        od = canopen.import_od(str(profile.eds), 1)
        mask = od[0x6502].default
        assert {m for m, b in bits.items() if mask >> b & 1} == profile.modes - {0}
    assert profile_named("plain") is PLAIN_PROFILE
    with pytest.raises(KeyError, match="unknown drive profile 'fancy'"):
        profile_named("fancy")


def _csp_move(rig: Rig) -> tuple[list[int], list[int]]:
    """Enable in CSP through the state machine, move 0.1 rad and settle; every statusword."""
    rig.master.sdo[0x6060].raw = 8
    words = []
    for cw in (0x06, 0x07, 0x0F):
        rig.cw(cw)
        words.append(rig.master.sdo[0x6041].raw)
    assert [w & 0x6F for w in words] == [0x21, 0x23, 0x27]
    before = []
    for _ in range(6):  # brake releasing: not yet following
        csp_cycle(rig, 0.0)
        before.append(rig.master.sdo[0x6041].raw)
    during = []
    for k in range(1, 81):
        csp_cycle(rig, quintic(0.0, 0.1, k / 50))
        during.append(rig.master.sdo[0x6041].raw)
    assert rig.joint.q == pytest.approx(0.1, abs=2e-3)
    return before, during


def test_csp_never_sets_target_reached_while_bit_12_follows(plain):
    before, during = _csp_move(plain)
    assert all(w & 0x1000 == 0 for w in before[:3])  # brake releasing (40 ms)
    assert all(w & 0x1000 for w in during)  # following the command value
    assert all(w & 0x0400 == 0 for w in before + during)  # never target reached
    assert all(w & 0x6F == 0x27 for w in during)
    assert all(w & 0x4000 == 0 for w in before + during)  # no manufacturer bit 14
    assert plain.drive.brake.is_open
    plain.cw(0x010F)  # halt in CSP: still no bit 10
    plain.run(0.2)
    assert plain.master.sdo[0x6041].raw & 0x0400 == 0


def test_the_full_drive_sets_target_reached_and_bit_14_in_csp():
    _before, during = _csp_move(make_rig(FULL_PROFILE))
    assert during[-1] & 0x0400 and during[-1] & 0x1000 and during[-1] & 0x4000


def test_profile_position_still_sets_target_reached(plain):
    plain.enable(mode=1)
    sw = plain.master.sdo[0x6041].raw
    assert sw & 0x6F == 0x27 and sw & 0x4000 == 0
    plain.master.sdo[0x607A].raw = round(0.2 * CPU)
    plain.cw(0x1F)  # new set point
    assert plain.master.sdo[0x6041].raw & 0x1400 == 0x1000  # acknowledged, not reached
    plain.cw(0x0F)
    plain.run(0.05)
    assert plain.master.sdo[0x6041].raw & 0x0400 == 0  # on the way
    plain.run(1.5)
    assert plain.joint.q == pytest.approx(0.2, abs=2e-3)
    assert plain.master.sdo[0x6041].raw & 0x0400


def test_no_warning_tracks_but_software_limits(plain):
    """Internally the tracks default to W2 = 2.8 < L2 = 3.0: the plain drive ignores them
    (the host keeps the joint off its limits), the full drive deflects."""
    full = make_rig(FULL_PROFILE)
    for rig in (plain, full):
        rig.enable(mode=8)
        for _ in range(6):
            csp_cycle(rig, 0.0)
        for k in range(1, 201):
            csp_cycle(rig, quintic(0.0, 2.95, k / 150))
    assert plain.drive.set_point == pytest.approx(2.95, abs=1e-9)
    assert plain.master.sdo[0x6041].raw & 0x0800 == 0
    assert plain.joint.q == pytest.approx(2.95, abs=3e-3)
    assert full.drive.set_point < 2.9 and full.master.sdo[0x6041].raw & 0x0800
    # 0x607D still clamps the plain drive's set point (bit 11)
    plain.master.sdo[0x607D][2].raw = round(2.9 * CPU)
    plain.run(ticks=1)
    csp_cycle(plain, 2.95)
    assert plain.drive.set_point == pytest.approx(2.9)
    assert plain.master.sdo[0x6041].raw & 0x0800


# ---- the rack ------------------------------------------------------------------------------------
INITIAL = np.array([0.2, -0.15, 0.2, 0.3, -0.25, 0.4])


def test_plain_rack_config():
    cfg = load_rack_config(PLAIN_ARM)
    assert [j.profile for j in cfg.joints] == ["plain"] * 6
    assert [j.encoder_counts for j in cfg.joints] == [1 << 20] * 6
    assert [j.node_id for j in cfg.joints] == [1, 2, 3, 4, 5, 6]
    assert np.array([j.initial_position for j in cfg.joints]) == pytest.approx(INITIAL)
    full = load_rack_config(ROOT / "stanford_arm.yaml")
    for a, b in zip(cfg.joints, full.joints, strict=True):
        assert (a.name, a.node_id, a.gear, a.lead, a.max_torque, a.brake, a.gains) == \
            (b.name, b.node_id, b.gear, b.lead, b.max_torque, b.brake, b.gains)
        assert b.profile == "full" and b.initial_position == 0.0
    mixed = load_rack_config(MIXED_ARM)
    assert [j.profile for j in mixed.joints] == ["full"] * 3 + ["plain"] * 3
    assert mixed.joints[:3] == full.joints[:3]
    assert [j.encoder_counts for j in mixed.joints[3:]] == [1 << 20] * 3
    assert all(j.initial_position != 0.0 for j in mixed.joints[3:])


def test_plain_arm_starts_at_its_initial_positions_and_the_brakes_hold_them():
    with EmbeddedArm(PLAIN_ARM) as arm:
        assert all(n.profile is PLAIN_PROFILE for n in arm.nodes)
        assert arm.plant.qpos == pytest.approx(INITIAL, abs=1e-5)
        host = CspStreamer(arm)
        cfg = arm.config
        for n, jc, q in zip(host.nodes, cfg.joints, INITIAL, strict=True):
            cpu = jc.counts_per_unit(jc.lead is not None)
            assert n.sdo[0x6064].raw == pytest.approx(q * cpu, abs=1e-5 * cpu)  # on the bus
            assert n.sdo[0x608F][1].raw == 1 << 20
            assert n.sdo[0x1018][2].raw == 0x00005020
        q0 = arm.plant.qpos.copy()
        arm.run_for(1.0)  # no SYNC, Switch on disabled: every brake applied
        assert all(n.drive.brake.is_closed for n in arm.nodes)
        assert all(n.drive.sm.state == State.SWITCH_ON_DISABLED for n in arm.nodes)
        # held: only the friction constraint's creep (as for the default arm)
        assert np.abs(arm.plant.qpos - q0).max() < 1e-3
        assert np.abs(arm.plant.qpos - INITIAL).max() < 1e-3


def test_mixed_arm_tracks_a_csp_move():
    with EmbeddedArm(MIXED_ARM) as arm:
        assert [n.profile.name for n in arm.nodes] == ["full"] * 3 + ["plain"] * 3
        host = CspStreamer(arm)
        assert arm.plant.qpos[3:] == pytest.approx(INITIAL[3:], abs=1e-5)
        host.enable_csp()
        for _ in range(10):  # brakes open, holding where they are
            host.cycle(list(arm.plant.qpos))
        q0 = arm.plant.qpos.copy()
        q1 = q0 + np.array([0.3, 0.2, 0.1, 0.4, -0.3, 0.5])
        worst = np.zeros(6)
        for k in range(120):
            target = [quintic(a, b, k / 100) for a, b in zip(q0, q1, strict=True)]
            host.cycle(target)
            worst = np.maximum(worst, np.abs(arm.plant.qpos - np.array(target)))
        assert worst.max() < 0.03, worst
        assert np.abs(arm.plant.qpos - q1).max() < 3e-3
        words = host.statuswords()
        assert all(w & 0x6F == 0x27 and w & 0x1000 for w in words)
        assert [bool(w & 0x4000) for w in words] == [True] * 3 + [False] * 3
        assert [bool(w & 0x0400) for w in words] == [True] * 3 + [False] * 3


def test_hal_sim_serves_the_plain_arm(monkeypatch, caplog, tmp_path):
    from sim_bridge import cli

    monkeypatch.setattr(cli.signal, "signal", lambda *args: None)  # keep pytest's handlers
    caplog.set_level(logging.INFO, logger="hal-sim")
    run = tmp_path / "run"
    assert cli.main(["--config", str(PLAIN_ARM), "--interface", "inproc", "--channel",
                     "plain-hal-sim", "--duration", "0.3", "--out", str(run),
                     "--no-plots"]) == 0
    text = caplog.text
    assert "node 6 (j6_tool_roll): plain profile, plain_drive.eds" in text
    assert "brakes applied on 6 drives" in text
    # its run folder: the boot-ups it sent, in virtual time, and how each drive ended
    log = (run / "candump.log").read_text().splitlines()
    assert log[0] == "(0000000000.000059) plain-hal-sim 701#00", log[:2]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["job"] == "hal-sim" and summary["syncs"] == 0
    assert {d["state"] for d in summary["drives"].values()} == {"SWITCH_ON_DISABLED"}
    assert {d["brake"] for d in summary["drives"].values()} == {"applied"}
    assert summary["bus"]["frames"] == len(log)


# ---- config errors -------------------------------------------------------------------------------
def _bad_config(tmp_path, old: str, new: str):
    text = PLAIN_ARM.read_text()
    assert old in text
    p = tmp_path / "bad.yaml"
    p.write_text(text.replace(old, new, 1))
    (tmp_path / "stanford_arm.xml").write_text((ROOT / "stanford_arm.xml").read_text())
    with pytest.raises(ConfigError) as err:
        load_rack_config(p)
    assert str(p) in str(err.value)
    return err.value


@pytest.mark.parametrize(("old", "new", "key", "reason"), [
    ("profile: plain", "profile: fancy", "joints[0].profile", "must be one of full, plain"),
    ("profile: plain", "profile: 3", "joints[0].profile", "must be str"),
    ("initial_position: 0.2", "initial_position: 3.0", "joints[0].initial_position",
     "range [-2.9, 2.9]"),
    ("initial_position: -0.15", "initial_position: -1.5", "joints[1].initial_position",
     "range [-1.4, 1.4]"),
    ("initial_position: 0.2\n    encoder_counts: 1048576    # 2^20 increments per motor "
     "revolution\n    lead", "initial_position: -0.01\n    encoder_counts: 1048576\n    lead",
     "joints[2].initial_position", "range [0.0, 0.6]"),
    ("initial_position: 0.3", "initial_position: .nan", "joints[3].initial_position",
     "finite"),
    ("initial_position: 0.3", "initial_position: up", "joints[3].initial_position",
     "must be int or float"),
    ("name: j4_wrist_roll", "name: j4_nowhere", "joints[3].name", "no joint 'j4_nowhere'"),
])
def test_bad_profile_or_initial_position_is_a_config_error(tmp_path, old, new, key, reason):
    err = _bad_config(tmp_path, old, new)
    assert err.key == key and reason in err.reason, err


def test_the_boom_may_start_on_its_lower_limit(tmp_path):
    text = PLAIN_ARM.read_text().replace("initial_position: 0.2\n    encoder_counts: 1048576"
                                         "    # 2^20 increments per motor revolution\n    lead",
                                         "initial_position: 0\n    encoder_counts: 1048576\n"
                                         "    lead", 1)
    p = tmp_path / "ok.yaml"
    p.write_text(text)
    (tmp_path / "stanford_arm.xml").write_text((ROOT / "stanford_arm.xml").read_text())
    assert load_rack_config(p).joints[2].initial_position == 0.0
    assert math.isclose(load_rack_config(p).joints[0].initial_position, 0.2)
